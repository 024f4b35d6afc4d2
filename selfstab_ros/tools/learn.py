"""``selfstab learn``: learn Omega and Psi from recorded logs, as the supervisor learns online.

    selfstab learn LOG... --params-file supervisor.yaml -o model.npz
        [--model START.npz | --spec SPEC.yaml] [--state-topic odom] [--nominal-topic cmd_vel]
        [--workers N | --scheduler ADDRESS]

LOG: a ``.mcap`` (ours, or written by another tool), a split set, or a rosbag2 bag folder.
The params file is the node's: its adapters, timeouts and trigger decide what is learned (see
selfstab_ros/learning/from_logs.py). The model learned into is ``--model`` (e.g. from ``selfstab
model init``), an empty one from ``--spec``, or the params file's ``model_path``. With
``--workers N`` (local processes) or ``--scheduler`` (an existing Dask cluster) the logs fan
out, one per task, and the partial models merge, in log order, into the same model the serial
run gives. Exit 0 when something was learned, 1 when nothing was, 2 for bad input.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.learning.from_logs import LearnConfig, LearnReport, learn_logs


def start_model(args: Any) -> SafetyModel:
    """Return the model to learn into, from ``--model``, ``--spec`` or the params file."""
    if args.model and args.spec:
        raise ConfigError('give --model or --spec, not both')
    if args.model:
        return SafetyModel.load(args.model)
    if args.spec:
        from selfstab_ros.core.spec import load_spec
        return load_spec(args.spec).build_model()
    from selfstab_ros.supervisor.prepare import resolve_model_path
    from selfstab_ros.tools.paramsfile import read_params
    path = read_params(args.params_file, 'supervisor').get('model_path', '')
    if not path:
        raise ConfigError(f'{args.params_file}: model_path is empty; give --model or --spec')
    return SafetyModel.load(resolve_model_path(str(path)))


def _progress(total: int | None) -> Any:
    from tqdm import tqdm
    return tqdm(total=total, unit='msg', desc='learning', disable=None, leave=False,
                file=sys.stderr)


def _count_messages(logs: Sequence[str]) -> int | None:
    try:
        from selfstab_ros.learning.from_logs import open_log
        return sum(int(open_log(p).report.messages) for p in logs)
    except (SelfStabError, AttributeError, OSError):
        return None


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``selfstab learn``."""
    parser = argparse.ArgumentParser(prog='selfstab learn', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('logs', nargs='+', help='logs: .mcap files or rosbag2 bag folders')
    parser.add_argument('--params-file', required=True, help="the supervisor's params file")
    parser.add_argument('-o', '--output', required=True, help='model file to write (.npz)')
    parser.add_argument('--model', help='model to learn into (default: model_path)')
    parser.add_argument('--spec', help='learn into an empty model of this spec')
    parser.add_argument('--state-topic', default='state',
                        help='recorded state topic (default state; e.g. odom)')
    parser.add_argument('--nominal-topic', default='nominal_cmd',
                        help='recorded command the robot executed (default nominal_cmd; e.g. '
                             'cmd_vel, or cmd when a supervisor drove)')
    parser.add_argument('--node-name', default='supervisor',
                        help='params file section (besides /**) to read')
    parser.add_argument('--as-deployed', action='store_true',
                        help="keep the params file's enabled (supervision on while learning); "
                             'default: off, the recorded command passes through')
    parser.add_argument('--workers', type=int, default=1,
                        help='fan out over this many local Dask worker processes')
    parser.add_argument('--scheduler', help='address of an existing Dask scheduler')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    config = LearnConfig(args.state_topic, args.nominal_topic, args.node_name, args.as_deployed)
    try:
        model = start_model(args)
        if args.workers > 1 or args.scheduler:
            from selfstab_ros.distributed.fanout import learn_distributed
            model, report = learn_distributed(args.logs, args.params_file, model, config,
                                              workers=args.workers, scheduler=args.scheduler)
        else:
            bar = None if args.no_progress else _progress(_count_messages(args.logs))
            try:
                model, report = learn_logs(args.logs, args.params_file, model, config,
                                           bar.update if bar is not None else None)
            finally:
                if bar is not None:
                    bar.close()
        model.metadata['learned_from'] = [str(p) for p in args.logs]
        written = model.save(args.output)
    except SelfStabError as exc:
        print(f'selfstab learn: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'selfstab learn: {exc}', file=sys.stderr)
        return 2
    print(report.to_text())
    print(f'wrote {written}: {int(model.omega.transitions.sum())} transitions in Omega, '
          f'|Psi| {len(model.visited)} ({len(model.safe_visited())} safe)')
    return 0 if report.learned else 1


__all__ = ['LearnReport', 'main', 'start_model']

if __name__ == '__main__':
    sys.exit(main())
