"""``selfstab fuzz``: the command line of :mod:`selfstab_ros.recording.fuzz`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Run the campaign; 0 when no copy crashed or passed as complete."""
    from selfstab_ros.cli.replay import main as replay_main
    from selfstab_ros.recording import fuzz as tool
    p = argparse.ArgumentParser(prog='selfstab fuzz', description=tool.__doc__.split('\n')[0])
    p.add_argument('--count', type=int, default=1000, help='copies per compression')
    p.add_argument('--seed', type=int, default=1)
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    result = tool.campaign(a.count, a.seed, replay_main)
    print(result.to_text())
    return 1 if result.failures else 0
