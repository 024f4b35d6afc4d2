"""The worked onboarding example of docs/onboarding.md, end to end, on the simulated stack.

    selfstab example holonomic [--dir DIR] [--drive-steps 600] [--deploy-steps 1200]

spec -> ``selfstab model init`` -> a recorded drive of normal driving (the supervisor in the
stack, shadowing: ``enabled: false``) -> ``selfstab learn`` -> ``selfstab check continuous``
-> deploy with shoves, supervised and (same seed) unsupervised, both recorded -> what-if on the
supervised deploy log. Each step calls the same function its command runs; the figures printed
are counted from the recorded logs (``shove_outcomes``). Every node is in this process on one
executor; DDS stays on loopback, in the domain of ``--domain-id``, else the user's
``ROS_DOMAIN_ID``, else one from the process id.
"""
from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from selfstab_ros import resources
from selfstab_ros.commandline import Parser, positive
from sim_bridge import base_example

SPEC = str(resources.find('config/holonomic_spec.yaml'))
PARAMS = str(resources.find('config/supervisor_holonomic.yaml'))
SHOVES = {'shove_every': 60, 'shove_low': 2.0, 'shove_high': 3.0}


@dataclass(frozen=True)
class ShoveOutcomes:
    """What the shoves of a recorded deploy did.

    Attributes:
        shoves: shoves recorded.
        out_of_z: shoves after which the robot left Z (|x|, |y| <= 1) before the next shove.
        recovered: of those, how many came back into Z before the next shove or the log's end.
        left_yard: episodes ended by leaving the yard (L).

    """

    shoves: int
    out_of_z: int
    recovered: int
    left_yard: int


def shove_outcomes(log: str | Path, safe_half: float = 1.0) -> ShoveOutcomes:
    """Count, from a recorded deploy, the shoves that left Z and those that came back."""
    from selfstab_ros.offline.from_logs import open_log

    rec = open_log(log)
    decode = {t: rec.decoder(t) for t in ('/odom', '/perturbations', '/episodes')
              if t in rec.topics}
    positions: list[tuple[int, float, float]] = []
    shoves: list[int] = []
    episodes = 0
    for m in rec.messages(list(decode)):
        msg = decode[m.topic](m.data)  # type: ignore[misc]
        if m.topic == '/odom':
            positions.append((m.log_time, msg.pose.pose.position.x, msg.pose.pose.position.y))
        elif m.topic == '/perturbations':
            shoves.append(m.log_time)
        else:
            episodes += 1
    out, back = 0, 0
    for i, start in enumerate(shoves):
        end = shoves[i + 1] if i + 1 < len(shoves) else None
        window = [(x, y) for t, x, y in positions if t > start and (end is None or t < end)]
        inside = [max(abs(x), abs(y)) <= safe_half for x, y in window]
        if False in inside:
            out += 1
            first_out = inside.index(False)
            back += int(True in inside[first_out:])
    return ShoveOutcomes(len(shoves), out, back, episodes)


def _run(steps: int, params: str, record: Path | None, supervisor: dict[str, Any],
         base: dict[str, Any], seed: int) -> dict[str, Any]:
    from sim_bridge.holonomic_node import holonomic_stack

    return base_example.run_stack(holonomic_stack, steps, params, record, supervisor, base,
                                  seed, timeout=max(60.0, steps / 20))


def run_example(workdir: str | Path, *, drive_steps: int = 600, deploy_steps: int = 1200,
                params: str = PARAMS, spec: str = SPEC, seed: int = 1,
                out: Any = None) -> dict[str, Any]:
    """Run every step of the worked example in ``workdir``; return (and print) the figures."""
    from selfstab_ros.offline.from_logs import LearnConfig
    from selfstab_ros.tools.check_continuous import run as check
    from selfstab_ros.tools.learn import learn
    from selfstab_ros.tools.model import init_model

    say = (lambda text: print(text, file=out)) if out is not None else (lambda text: None)
    d = Path(workdir)
    d.mkdir(parents=True, exist_ok=True)
    empty, learned = d / 'empty.npz', d / 'holonomic_model.npz'
    drive, deploy, unsupervised = d / 'drive.mcap', d / 'deploy.mcap', d / 'unsupervised.mcap'
    figures: dict[str, Any] = {}
    say(f'$ selfstab model init {spec} -o {empty}')
    init_model(spec, empty)
    say(f'-- recording {drive_steps} steps of normal driving to {drive}')
    figures['drive'] = _run(drive_steps, params, drive,
                            {'model_path': str(empty), 'enabled': False}, {}, seed)
    say(f'$ selfstab learn {drive} --params-file {params} --model {empty} -o {learned} '
        '--state-topic odom --nominal-topic cmd_vel_policy')
    result = learn([str(drive)], params, learned, model=str(empty),
                   config=LearnConfig(state_topic='odom', nominal_topic='cmd_vel_policy'))
    say(result.report.to_text())
    figures['learn_exit'] = 0 if result.report.learned else 1
    say(f'$ selfstab check continuous {learned} --params-file {params}')
    report = check(str(learned), params_file=params, samples=300, seed=seed)
    say(report.to_text())
    figures['check'] = {'share': report.share, 'holds': report.holds,
                        'mean_steps': report.mean_steps, 'max_steps': report.max_steps}
    for name, path, enabled in (('supervised', deploy, True),
                                ('unsupervised', unsupervised, False)):
        say(f'-- deploying {deploy_steps} steps with shoves {SHOVES}, supervisor '
            f'{"enabled" if enabled else "disabled"}, recorded to {path}')
        run = _run(deploy_steps, params, path, {'model_path': str(learned),
                                                'enabled': enabled}, SHOVES, seed + 1)
        run['shoves'] = shove_outcomes(path).__dict__
        figures[name] = run
        say(json.dumps(run))
    figures['whatif'] = base_example.what_if_on_deploy(deploy, learned, params, say)
    return figures


def parser() -> Parser:
    """The options of ``selfstab example holonomic``."""
    p = base_example.example_parser('selfstab example holonomic', __doc__)
    p.add_argument('--drive-steps', type=positive, default=600,
                   help='steps of the recorded normal driving the model is learned from')
    p.add_argument('--deploy-steps', type=positive, default=1200,
                   help='steps of each deploy run (supervised, unsupervised)')
    return base_example.add_run_options(p)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the example and print each step's output."""
    args = parser().parse_args(argv)

    def run(workdir: str) -> None:
        run_example(workdir, drive_steps=args.drive_steps, deploy_steps=args.deploy_steps,
                    seed=args.seed, out=sys.stdout)
    return base_example.run_confined('selfstab example holonomic', args.domain_id, args.dir,
                                     'selfstab_onboarding_', run)


if __name__ == '__main__':
    sys.exit(main())
