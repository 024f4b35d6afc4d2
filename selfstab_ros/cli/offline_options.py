"""The options the offline tools share (whatif, learn): where the supervisor's setup comes from.

One option set, the node's own arguments: ``--params-file`` (one or more, later files win) and
``-p NAME:=VALUE`` overrides typed as rcl types them; with neither, the supervisor config
recorded in the log. The commands build on :class:`selfstab_ros.commandline.Parser`.
"""
from __future__ import annotations

import argparse


def add_setup_options(parser: argparse.ArgumentParser) -> None:
    """Add the options that say what the supervisor ran (module docstring)."""
    g = parser.add_argument_group('what the supervisor ran (default: as recorded in the log)')
    g.add_argument('--params-file', nargs='+', action='extend', default=[], metavar='FILE',
                   help="the supervisor's params files, as the node's --ros-args take them "
                   '(later files win; default: the supervisor config recorded in the log)')
    g.add_argument('-p', dest='overrides', nargs='+', action='extend', default=[],
                   metavar='NAME:=VALUE',
                   help='parameter overrides, typed as the node types -p values '
                   '(e.g. -p strategy:=field trigger:=state; default: none)')
    g.add_argument('--node-name', default='supervisor',
                   help='the params file section to read, and the recorded supervisor to use '
                   'when the log holds several (a name, or its full name /r0/supervisor)')
    g.add_argument('--state-topic',
                   help='recorded state topic (default: the one the recorded config names, '
                   "else 'state'); a name finds /name or a unique .../name")
    g.add_argument('--nominal-topic',
                   help="recorded policy command (default: as recorded, else 'nominal_cmd')")
    g.add_argument('--allow-damaged', action='store_true',
                   help='use a log the reader reports damaged (what is readable); default: '
                   'refuse it')
