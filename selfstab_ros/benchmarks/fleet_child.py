"""A child process of ``bench fleet``: ``python -m selfstab_ros.benchmarks.fleet_child JSON``.

The benchmark starts its load shards, the relays and the bare fleet this way; it is not a
command. The JSON names the child and its arguments.
"""
from __future__ import annotations

import json
import sys
from typing import Any

from selfstab_ros.benchmarks.fleet_load import shard_main
from selfstab_ros.benchmarks.fleet_processes import bare_fleet_main, relay_fleet_main


def child(spec: dict[str, Any]) -> int:
    """Run the child process ``spec`` names: a load shard, the relays or the bare fleet."""
    if spec['child'] == 'shard':
        return shard_main(spec['robots'], spec['first_index'], spec['rate'], spec['seconds'],
                          spec['phase'], bool(spec.get('cmd_best_effort', False)))
    if spec['child'] == 'fleet_bare':
        return bare_fleet_main(spec['params'])
    return relay_fleet_main(spec['robots'], bool(spec.get('raw', False)))


if __name__ == '__main__':  # the children of start_targets and measure_point, not a command
    sys.exit(child(json.loads(sys.argv[1])))
