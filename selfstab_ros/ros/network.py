"""Keeping this package's own DDS traffic on loopback, in a known domain: one rule.

Every command that starts a graph (the demo, the onboarding example, the parity check, the
benchmarks) sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID`` before
anything touches DDS (the nodes themselves take the user's environment as it is). The domain is
chosen here, the same way for all of them:

* an explicit domain (a ``--domain-id`` option) wins;
* then the first of the named environment variables that is set: ``ROS_DOMAIN_ID`` for the
  demo and the example (:data:`GRAPH_DOMAIN_ENV`), so ``ros2 topic echo`` in another terminal
  of the same domain sees their topics; for a benchmark ``SELFSTAB_BENCH_DOMAIN_ID`` first, then
  ``SELFSTAB_TEST_DOMAIN_ID`` (a benchmark run by the tests stays in the tester's domain),
  then ``ROS_DOMAIN_ID`` (:data:`BENCH_DOMAIN_ENV`);
* else one derived from the process id, in ``10..99``.

Domains above 101 are refused with the reason rather than used: on Linux their DDS ports
(7400 + 250 x domain + ...) fall in the ephemeral port range (32768-60999), where any outgoing
connection on the machine may take a participant's discovery port, and discovery between two
processes then fails now and then (a recorder that heard nothing from its supervisor in a run
moved to domain 197 was the sign of it).
"""
from __future__ import annotations

import os
from collections.abc import Sequence

from selfstab_ros.core.errors import ConfigError

#: Domains whose ports stay below Linux's ephemeral range (the ROS 2 documentation's advice).
SAFE_DOMAINS = range(0, 102)
#: The demo's and the example's domain: the user's, so their topics are seen from a terminal.
GRAPH_DOMAIN_ENV = ('ROS_DOMAIN_ID',)
#: A benchmark's domain: its own variable, else the test run's (a benchmark run by the tests),
#: else the user's.
BENCH_DOMAIN_ENV = ('SELFSTAB_BENCH_DOMAIN_ID', 'SELFSTAB_TEST_DOMAIN_ID', 'ROS_DOMAIN_ID')
#: Where a domain derived from the process id falls.
PID_DOMAINS = range(10, 100)


class DomainError(ConfigError):
    """A ROS domain id that is not an integer in :data:`SAFE_DOMAINS` (the message says why).

    Every ``selfstab`` command answers it with one line on stderr and exit code 2.
    """


def check_domain(value: int | str, source: str = 'ROS_DOMAIN_ID') -> int:
    """Return ``value`` as a domain id; raise :class:`DomainError` naming ``source`` otherwise."""
    try:
        domain = int(str(value).strip())
    except ValueError:
        raise DomainError(f'{source}={value!r} is not an integer domain id') from None
    if domain not in SAFE_DOMAINS:
        raise DomainError(
            f'{source}={domain} is outside {SAFE_DOMAINS.start}..{SAFE_DOMAINS.stop - 1}: on '
            'Linux its DDS ports fall in the ephemeral port range, where discovery fails now '
            'and then')
    return domain


def pid_domain(pid: int | None = None) -> int:
    """Return the domain derived from a process id (this one's by default), in ``10..99``."""
    pid = os.getpid() if pid is None else pid
    return PID_DOMAINS.start + pid % len(PID_DOMAINS)


def confine(domain: int | str | None = None, env: Sequence[str] = ()) -> int:
    """Set loopback discovery and this run's domain in ``os.environ``; return the domain.

    ``domain``: an explicit choice (wins); ``env``: environment variables to take it from, in
    order; else :func:`pid_domain`. Raises :class:`DomainError` for a domain outside
    :data:`SAFE_DOMAINS`, before changing the environment.
    """
    if domain is not None:
        chosen = check_domain(domain, 'domain id')
    else:
        name = next((n for n in env if os.environ.get(n, '').strip()), None)
        chosen = check_domain(os.environ[name], name) if name else pid_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(chosen)
    return chosen

