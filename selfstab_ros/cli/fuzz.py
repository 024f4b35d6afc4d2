"""``selfstab fuzz``: the command line of :mod:`selfstab_ros.recording.fuzz`."""
from __future__ import annotations

from collections.abc import Sequence

from selfstab_ros.commandline import FAILED, Parser, positive

PROG = 'selfstab fuzz'


def parser() -> Parser:
    """The options of ``selfstab fuzz``."""
    from selfstab_ros.recording import fuzz as tool
    p = Parser(PROG, tool.__doc__, paragraphs=1)
    p.add_argument('--count', type=positive, default=1000, help='copies per compression')
    p.add_argument('--seed', type=int, default=1, help='seed of the mutations')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the campaign; 0 when no copy crashed or passed as complete, else 1."""
    from selfstab_ros.cli.replay import main as replay_main
    from selfstab_ros.recording import fuzz as tool
    a = parser().parse_args(argv)
    result = tool.campaign(a.count, a.seed, replay_main)
    print(result.to_text())
    return FAILED if result.failures else 0
