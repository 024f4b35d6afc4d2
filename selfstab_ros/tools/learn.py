"""``selfstab learn``: learn Omega and Psi from recorded logs, as the supervisor learns online.

    selfstab learn LOG... -o model.npz [--params-file supervisor.yaml] [-p NAME:=VALUE]
        [--model START.npz | --spec SPEC.yaml] [--state-topic odom] [--nominal-topic cmd_vel]
        [--workers N | --scheduler ADDRESS]

LOG: a ``.mcap`` (ours, or written by another tool), a split set, or a rosbag2 bag folder.
The parameters are the node's: its params file, else the supervisor config recorded in the
log, then the ``-p`` overrides; its adapters, timeouts and trigger decide what is learned (see
selfstab_ros/offline/from_logs.py). The model learned into is ``--model`` (e.g. from ``selfstab
model init``), an empty one from ``--spec``, or the parameters' ``model_path`` (the model the
recorded supervisor loaded). With ``--workers N`` (local processes) or ``--scheduler`` (an
existing Dask cluster) the logs fan out, one per task, and the partial models merge, in log
order, into the same model the serial run gives.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from selfstab_ros.core.coverage import Coverage, coverage
from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.offline.from_logs import LearnConfig, LearnReport, learn_logs


@dataclass(frozen=True)
class LearnResult:
    """What :func:`learn` wrote: the learned model, the learning report and the file.

    ``pushes``: transitions the model's learning step left out as pushes (a change no action
    explains); ``coverage``: where the learned dynamics know each action around Z (None for a
    model without transitions or a box L).
    """

    model: SafetyModel
    report: LearnReport
    path: Path
    model_from: str = ''
    pushes: int = 0
    coverage: Coverage | None = None

    def to_text(self) -> str:
        """The pushes left out and the coverage, for the command's output."""
        lines = [f'  left out {self.pushes} pushes (changes no action explains: shoves, '
                 'carries, resets) from Omega and the transitions']
        if self.coverage is not None:
            lines.append(self.coverage.to_text())
        return '\n'.join(lines)


def start_model(params_file: str | None, model: str | None = None, spec: str | None = None,
                logs: Sequence[str] = (), config: LearnConfig | None = None
                ) -> tuple[SafetyModel, str]:
    """Return the model to learn into and where it came from.

    ``model``, an empty one of ``spec``, or ``model_path``: of the params file, else of the
    supervisor config recorded in the first log (with ``config``'s overrides); a model file
    whose digest is not the one that supervisor loaded is refused.
    """
    if model and spec:
        raise ConfigError('give --model or --spec, not both')
    if model:
        return SafetyModel.load(model), model
    if spec:
        from selfstab_ros.core.spec import load_spec
        return load_spec(spec).build_model(), f'an empty model of {spec}'
    from selfstab_ros.offline.feed import open_log_checked
    from selfstab_ros.offline.setup import choose_config, recorded_configs
    from selfstab_ros.paramsfile import overrides_of
    from selfstab_ros.supervisor import params as supervisor_params
    from selfstab_ros.supervisor.prepare import resolve_model_path
    cfg = config or LearnConfig()
    recorded = None
    files = ([params_file] if params_file else []) + list(cfg.params_files)
    if files:
        values = {}
        for f in files:
            values.update(supervisor_params.read_params_file(f, cfg.node_name))
        source = ', '.join(map(str, files))
    elif logs:
        log = open_log_checked(logs[0], cfg.allow_damaged)
        docs = choose_config(recorded_configs(log), cfg.node_name, None)
        if not docs:
            raise ConfigError(f'{logs[0]} holds no supervisor config: give --params-file, '
                              '--model or --spec')
        recorded = docs[0][1]
        values, source = dict(recorded.parameters), f'the config recorded in {logs[0]}'
    else:
        raise ConfigError('no params file and no log to take model_path from')
    values.update(overrides_of(cfg.overrides, supervisor_params.kinds(), cfg.node_name))
    path = str(values.get('model_path', ''))
    if not path:
        raise ConfigError(f'{source}: model_path is empty; give --model or --spec')
    resolved = resolve_model_path(path)
    if recorded is not None:
        problem = recorded.model_check(resolved)
        if problem:
            raise ConfigError(f'{problem}; give the start model with --model')
    return SafetyModel.load(resolved), resolved


def _progress(total: int | None) -> Any:
    from selfstab_ros.extras import tqdm
    return tqdm(total=total, unit='msg', desc='learning', disable=None, leave=False,
                file=sys.stderr)


def _count_messages(logs: Sequence[str]) -> int | None:
    try:
        from selfstab_ros.offline.from_logs import open_log
        return sum(int(open_log(p).report.messages) for p in logs)
    except (SelfStabError, AttributeError, OSError):
        return None


def learn(logs: Sequence[str], params_file: str | None, output: str | os.PathLike[str], *,
          model: str | None = None, spec: str | None = None,
          config: LearnConfig | None = None, workers: int = 1, scheduler: str | None = None,
          progress: bool = False) -> LearnResult:
    """Learn from ``logs`` into the start model (:func:`start_model`) and save it to ``output``.

    ``params_file`` None: each log's recorded supervisor config. ``workers > 1`` or a
    ``scheduler`` address fans the logs out over Dask; ``progress`` shows a bar on stderr
    (serial runs). Raises ``SelfStabError`` or ``OSError`` for bad input.
    """
    config = config or LearnConfig()
    learned, model_from = start_model(params_file, model, spec, logs, config)
    pushes_before = learned.pushes
    if workers > 1 or scheduler:
        from selfstab_ros.offline.fanout import learn_distributed
        learned, report = learn_distributed(logs, params_file, learned, config,
                                            workers=workers, scheduler=scheduler)
    else:
        bar = _progress(_count_messages(logs)) if progress else None
        try:
            learned, report = learn_logs(logs, params_file, learned, config,
                                         bar.update if bar is not None else None)
        finally:
            if bar is not None:
                bar.close()
    learned.metadata['learned_from'] = [str(p) for p in logs]
    path = learned.save(output)
    return LearnResult(learned, report, path, model_from, learned.pushes - pushes_before,
                       coverage(learned) if learned.changes.multi_label else None)


__all__ = ['LearnResult', 'learn', 'start_model']
