"""What the two mobile-base examples (``selfstab example holonomic|diffdrive``) share.

Their common options, a confined run of the whole example, a run of a stack for some steps and
the what-if on the deploy log. Importing it loads no rclpy (``--help`` stays quick): the
nodes come in when a stack runs.
"""
from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from selfstab_ros.commandline import Parser
from selfstab_ros.ros.network import GRAPH_DOMAIN_ENV, confine
from sim_bridge.args import domain_arg


def example_parser(command: str, doc: str | None) -> Parser:
    """An example's parser, starting with ``--dir``; ``add_run_options`` ends it."""
    p = Parser(command, doc)
    p.add_argument('--dir', help='working folder (default: a temporary one)')
    return p


def add_run_options(p: Parser) -> Parser:
    """Add an example's last options, ``--seed`` and ``--domain-id``; return ``p``."""
    p.add_argument('--seed', type=int, default=1, help='seed of the drive; the deploys use +1')
    p.add_argument('--domain-id', type=domain_arg,
                   help='ROS domain, 0..101 (default: ROS_DOMAIN_ID, else one from the pid)')
    return p


def run_confined(command: str, domain_id: int | None, workdir: str | None, prefix: str,
                 run: Callable[[str], Any]) -> int:
    """Run ``run`` in ``workdir`` (else a temporary folder named ``prefix``...), DDS confined.

    A simulation: its DDS traffic stays on this machine, in ``domain_id``, else the user's
    ``ROS_DOMAIN_ID``, else one from the process id; the first line printed says which.
    """
    domain = confine(domain_id, env=GRAPH_DOMAIN_ENV)
    print(f'{command}: loopback only, ROS_DOMAIN_ID={domain}', flush=True)
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        run(workdir or tmp)
    return 0


def run_stack(stack: Callable[..., dict[str, Any]], steps: int, params: str,
              record: Path | None, supervisor: dict[str, Any], base: dict[str, Any], seed: int,
              *, timeout: float) -> dict[str, Any]:
    """Run ``stack`` (``holonomic_stack``, ``diffdrive_stack``) for ``steps`` base steps.

    On a fresh harness; returns the base's steps, the supervisor's recoveries and nudges, and
    with ``record`` the messages the recorder dropped.
    """
    from selfstab_ros.testing import RosHarness
    from sim_bridge.base_stack import run_until_finished

    ros = RosHarness()
    try:
        nodes = stack(ros, params, record=str(record) if record else None,
                      supervisor=supervisor, base={**base, 'max_steps': steps}, seed=seed)
        run_until_finished(ros, nodes['base'], timeout=timeout)
        arbiter = nodes['supervisor'].arbiter
        result = {'steps': nodes['base'].steps, 'recoveries': dict(arbiter.recoveries),
                  'nudges': arbiter.nudges}
        if record:
            result['dropped'] = nodes['recorder'].close().dropped
        return result
    finally:
        ros.close()


def what_if_on_deploy(deploy: Path, learned: Path, params: str,
                      say: Callable[[str], None]) -> dict[str, Any]:
    """``selfstab whatif`` on an example's deploy log; say the command and its output."""
    from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if

    say(f'$ selfstab whatif {deploy} --model {learned} --params-file {params} '
        '--state-topic odom --nominal-topic cmd_vel_policy --cmd-topic cmd_vel')
    whatif = run_what_if(deploy, learned, WhatIfConfig(
        state_topic='odom', nominal_topic='cmd_vel_policy', cmd_topic='cmd_vel',
        params_file=params))
    say(whatif.to_text())
    return whatif.to_dict()
