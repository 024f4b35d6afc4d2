"""The second worked onboarding example of docs/onboarding.md: a differential-drive base.

    selfstab example diffdrive [--dir DIR] [--drive-steps 6000] [--shoves 20]

spec -> ``selfstab model init`` -> a recorded drive with the supervisor in the stack,
shadowing (``enabled: false``), the base shoved every ``--drive-shove-every`` steps (so the
log holds driving outside Z too, at the turn rates shoves leave) -> ``selfstab learn`` (the
shoves are found and left out) -> ``selfstab check`` -> deploy with ``--shoves`` shoves,
supervised and (the same landings) unsupervised, both recorded -> what-if on the supervised
deploy log. Each step calls the same function its command runs; the figures printed are
counted from the recorded logs (``shove_outcomes``). Every node is in this process on one
executor; DDS stays on loopback, in the domain of ``--domain-id``, else the user's
``ROS_DOMAIN_ID``, else one from the process id.
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from selfstab_ros import resources
from selfstab_ros.commandline import Parser, positive
from selfstab_ros.ros.network import GRAPH_DOMAIN_ENV, confine
from sim_bridge.args import domain_arg

SPEC = str(resources.find('config/diffdrive_spec.yaml'))
PARAMS = str(resources.find('config/supervisor_diffdrive.yaml'))
#: control steps between shoves (20 s at 10 Hz): the window a shove is judged in
SHOVE_EVERY = 200
#: control steps between shoves of the recorded drive (the shadow run that covers Z's
#: surroundings: driving at random outside Z, at kicked turn rates)
DRIVE_SHOVE_EVERY = 100


@dataclass(frozen=True)
class ShoveOutcomes:
    """What the shoves of a recorded run did.

    Attributes:
        shoves: shoves recorded.
        back: shoves after which the base was back inside Z (|x|, |y| <= 1) within the
            window (the next shove, at most ``window`` odometry messages).
        left_yard: shoves after which the base left the yard (L) before the next one.
        bad_commands: executed commands (``cmd_vel``) that were no configured command.
        mean_steps_back: odometry messages until back, over the shoves that came back.

    """

    shoves: int
    back: int
    left_yard: int
    bad_commands: int
    mean_steps_back: float


def shove_outcomes(log: str | Path, *, window: int = SHOVE_EVERY, safe_half: float = 1.0,
                   allowed: Sequence[tuple[float, float]] = ()) -> ShoveOutcomes:
    """Count, from a recorded run, the shoves the base came back from and those that left L.

    ``allowed``: the configured (linear.x, angular.z) commands; a ``cmd_vel`` that is none of
    them (or not finite) is a bad command.
    """
    from selfstab_ros.offline.from_logs import open_log

    rec = open_log(log)
    topics = [t for t in ('/odom', '/perturbations', '/episodes', '/cmd_vel')
              if t in rec.topics]
    decode = {t: rec.decoder(t) for t in topics}
    positions: list[tuple[int, float, float]] = []
    shoves: list[int] = []
    episodes: list[int] = []
    bad = 0
    for m in rec.messages(topics):
        msg = decode[m.topic](m.data)  # type: ignore[misc]
        if m.topic == '/odom':
            positions.append((m.log_time, msg.pose.pose.position.x, msg.pose.pose.position.y))
        elif m.topic == '/perturbations':
            shoves.append(m.log_time)
        elif m.topic == '/episodes':
            episodes.append(m.log_time)
        elif allowed:
            value = (float(msg.linear.x), float(msg.angular.z))
            if not (all(math.isfinite(v) for v in value) and any(
                    abs(value[0] - a) < 1e-9 and abs(value[1] - b) < 1e-9 for a, b in allowed)):
                bad += 1
    back = left = 0
    steps: list[int] = []
    for i, start in enumerate(shoves):
        end = shoves[i + 1] if i + 1 < len(shoves) else None
        after = [(x, y) for t, x, y in positions if t >= start and (end is None or t < end)]
        inside = [max(abs(x), abs(y)) <= safe_half for x, y in after[:window + 1]]
        if True in inside:
            back += 1
            steps.append(inside.index(True))
        left += int(any(t >= start and (end is None or t < end) for t in episodes))
    return ShoveOutcomes(len(shoves), back, left, bad,
                         sum(steps) / len(steps) if steps else math.nan)


def _run(steps: int, params: str, record: Path | None, supervisor: dict[str, Any],
         base: dict[str, Any], seed: int) -> dict[str, Any]:
    from selfstab_ros.testing import RosHarness
    from sim_bridge.diffdrive_node import diffdrive_stack
    from sim_bridge.holonomic_node import run_until_finished

    ros = RosHarness()
    try:
        nodes = diffdrive_stack(ros, params, record=str(record) if record else None,
                                supervisor=supervisor, base={**base, 'max_steps': steps},
                                seed=seed)
        run_until_finished(ros, nodes['base'], timeout=max(120.0, steps / 10))
        arbiter = nodes['supervisor'].arbiter
        result = {'steps': nodes['base'].steps, 'recoveries': dict(arbiter.recoveries),
                  'nudges': arbiter.nudges}
        if record:
            result['dropped'] = nodes['recorder'].close().dropped
        return result
    finally:
        ros.close()


def allowed_commands(params: str) -> list[tuple[float, float]]:
    """The (linear.x, angular.z) of every configured command of a params file."""
    from selfstab_ros.supervisor import params as supervisor_params
    p, flat = supervisor_params.load_params_file(params)
    commands = supervisor_params.file_commands(flat, p.actions, p.cmd_type)
    return [(float(v[0]), float(v[5])) for v in commands.values()]


def run_example(workdir: str | Path, *, drive_steps: int = 6000, shoves: int = 20,
                shove_every: int = SHOVE_EVERY, drive_shove_every: int = DRIVE_SHOVE_EVERY,
                check_samples: int = 200,
                params: str = PARAMS, spec: str = SPEC, seed: int = 1,
                out: Any = None) -> dict[str, Any]:
    """Run every step of the worked example in ``workdir``; return (and print) the figures."""
    from selfstab_ros.offline.from_logs import LearnConfig
    from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if
    from selfstab_ros.tools.check_continuous import run as check
    from selfstab_ros.tools.learn import learn
    from selfstab_ros.tools.model import init_model

    say = (lambda text: print(text, file=out, flush=True)) if out is not None else (
        lambda text: None)
    d = Path(workdir)
    d.mkdir(parents=True, exist_ok=True)
    empty, learned = d / 'empty.npz', d / 'diffdrive_model.npz'
    drive, deploy, unsupervised = d / 'drive.mcap', d / 'deploy.mcap', d / 'unsupervised.mcap'
    topics = LearnConfig(state_topic='odom', nominal_topic='cmd_vel_policy')
    figures: dict[str, Any] = {}
    say(f'$ selfstab model init {spec} -o {empty}')
    init_model(spec, empty)
    say(f'-- recording {drive_steps} steps of driving to {drive}, the supervisor shadowing '
        f'(enabled: false), a shove every {drive_shove_every} steps')
    figures['drive'] = _run(drive_steps, params, drive,
                            {'model_path': str(empty), 'enabled': False},
                            {'shove_every': drive_shove_every}, seed)
    figures['drive']['shoves'] = shove_outcomes(drive).__dict__
    say(f'$ selfstab learn {drive} --params-file {params} --model {empty} -o {learned} '
        '--state-topic odom --nominal-topic cmd_vel_policy')
    result = learn([str(drive)], params, learned, model=str(empty), config=topics)
    say(result.report.to_text())
    say(result.to_text())
    figures['learn'] = {'learned': result.report.learned, 'pushes': result.pushes,
                        'coverage': result.coverage.every_action if result.coverage else None}
    say(f'$ selfstab check {learned} --params-file {params}')
    report = check(str(learned), params_file=params, samples=check_samples, seed=seed)
    say(report.to_text())
    figures['check'] = {'share': report.share, 'holds': report.holds,
                        'samples': report.samples, 'missing': dict(report.missing)}
    allowed = allowed_commands(params)
    deploy_steps = (shoves + 1) * shove_every - 1  # the last shove gets its whole window
    for name, path, enabled in (('supervised', deploy, True),
                                ('unsupervised', unsupervised, False)):
        say(f'-- deploying {deploy_steps} steps, a shove every {shove_every}, supervisor '
            f'{"enabled" if enabled else "disabled"}, recorded to {path}')
        run = _run(deploy_steps, params, path, {'model_path': str(learned), 'enabled': enabled},
                   {'shove_every': shove_every}, seed + 1)
        run['shoves'] = shove_outcomes(path, window=shove_every, allowed=allowed).__dict__
        figures[name] = run
        say(json.dumps(run))
    say(f'$ selfstab whatif {deploy} --model {learned} --params-file {params} '
        '--state-topic odom --nominal-topic cmd_vel_policy --cmd-topic cmd_vel')
    whatif = run_what_if(deploy, learned, WhatIfConfig(
        state_topic='odom', nominal_topic='cmd_vel_policy', cmd_topic='cmd_vel',
        params_file=params))
    say(whatif.to_text())
    figures['whatif'] = whatif.to_dict()
    return figures


def parser() -> Parser:
    """The options of ``selfstab example diffdrive``."""
    p = Parser('selfstab example diffdrive', __doc__)
    p.add_argument('--dir', help='working folder (default: a temporary one)')
    p.add_argument('--drive-steps', type=positive, default=6000,
                   help='steps of the recorded drive the model is learned from')
    p.add_argument('--shoves', type=positive, default=20, help='shoves of each deploy run')
    p.add_argument('--shove-every', type=positive, default=SHOVE_EVERY,
                   help='steps between shoves of the deploy runs (the window each is judged in)')
    p.add_argument('--drive-shove-every', type=positive, default=DRIVE_SHOVE_EVERY,
                   help='steps between shoves of the recorded drive')
    p.add_argument('--check-samples', type=positive, default=200,
                   help="the check's legitimate unsafe starts")
    p.add_argument('--seed', type=int, default=1, help='seed of the drive; the deploys use +1')
    p.add_argument('--domain-id', type=domain_arg,
                   help='ROS domain, 0..101 (default: ROS_DOMAIN_ID, else one from the pid)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the example and print each step's output."""
    args = parser().parse_args(argv)
    domain = confine(args.domain_id, env=GRAPH_DOMAIN_ENV)
    print(f'selfstab example diffdrive: loopback only, ROS_DOMAIN_ID={domain}', flush=True)
    with tempfile.TemporaryDirectory(prefix='selfstab_diffdrive_') as tmp:
        run_example(args.dir or tmp, drive_steps=args.drive_steps, shoves=args.shoves,
                    shove_every=args.shove_every, drive_shove_every=args.drive_shove_every,
                    check_samples=args.check_samples,
                    seed=args.seed, out=sys.stdout)
    return 0


if __name__ == '__main__':
    sys.exit(main())
