"""The one rule for a damaged log, in every command that reads one: refused unless allowed.

A log the reader found damaged (a problem beyond a cut-off end: a corrupt record, a missing
file of the set, counts that disagree with ``metadata.yaml``) may hold wrong or missing data.
A command refuses it by default, with one line naming the file, the number of problems and the
first, and takes it with ``--allow-damaged`` (what is readable), saying so. The refusal is a
verdict on the input, not a usage error: the ``selfstab`` commands exit 1 on it
(:class:`DamagedLogError`). Pure.
"""
from __future__ import annotations

import os
from collections.abc import Sequence

from selfstab_ros.recording.errors import RecordingError

__all__ = ['DamagedLogError', 'allowed_line', 'check_damage', 'refusal']


class DamagedLogError(RecordingError):
    """A damaged log, refused because ``--allow-damaged`` was not given (exit 1)."""


def refusal(path: str | os.PathLike[str], problems: Sequence[str]) -> str:
    """The one line that refuses a damaged log."""
    first = problems[0] if problems else 'unknown'
    return (f'{path} is DAMAGED ({len(problems)} problem(s), the first: {first}); '
            '--allow-damaged uses what is readable')


def allowed_line(path: str | os.PathLike[str], problems: Sequence[str]) -> str:
    """The warning when a damaged log is used anyway."""
    return (f'{path} is DAMAGED ({len(problems)} problem(s)); reading what is readable '
            '(--allow-damaged)')


def check_damage(path: str | os.PathLike[str], problems: Sequence[str], allow: bool) -> None:
    """Raise :class:`DamagedLogError` when there are ``problems`` and they are not ``allow``ed."""
    if problems and not allow:
        raise DamagedLogError(refusal(path, problems))
