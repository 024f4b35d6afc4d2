"""Command-line pieces the sim_bridge commands share (the demo, parity, the holonomic example)."""
from __future__ import annotations

import argparse

from selfstab_ros.ros.network import DomainError, check_domain


def domain_arg(text: str) -> int:
    """``argparse`` type of a ``--domain-id`` option: a domain in ``network.SAFE_DOMAINS``."""
    try:
        return check_domain(text, '--domain-id')
    except DomainError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
