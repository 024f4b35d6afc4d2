"""Validation at the core's boundary: states, actions and small YAML files.

States and actions are rejected, never propagated as NaN; a YAML file that cannot be read or
parsed is a one-line error naming the file, the line and the column.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import InvalidInputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def as_state(value: Any, dim: int, *, what: str = 'state') -> FloatArray:
    """Return ``value`` as a finite float64 vector of length ``dim``.

    Raises:
        InvalidInputError: when the value is not numeric, has another length, or holds NaN/inf.

    """
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (dim,):
        # Fast path for the control loop: already a float vector of the right size.
        if not np.isfinite(value).all():
            raise InvalidInputError(f'{what} {value.tolist()} holds a NaN or infinite value')
        return value
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{what} {value!r} is not numeric') from None
    if arr.ndim != 1 or arr.shape[0] != dim:
        raise InvalidInputError(
            f'{what} has shape {arr.shape}, expected a vector of {dim} values') from None
    if not np.isfinite(arr).all():
        raise InvalidInputError(f'{what} {arr.tolist()} holds a NaN or infinite value')
    return arr


def as_states(value: Any, dim: int, *, what: str = 'states') -> FloatArray:
    """Return ``value`` as a finite float64 array of shape (n, dim) (n may be 0)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{what} are not numeric') from None
    if arr.ndim == 1 and arr.shape[0] == 0:
        arr = arr.reshape(0, dim)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InvalidInputError(f'{what} have shape {arr.shape}, expected (n, {dim})')
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f'{what} hold a NaN or infinite value')
    return arr


def action_index(action: int | str | np.integer[Any], names: Sequence[str]) -> int:
    """Resolve an action given by index or by name to its index in ``names``.

    Raises:
        InvalidInputError: for an unknown name or an index out of range.

    """
    if isinstance(action, str):
        try:
            return list(names).index(action)
        except ValueError:
            raise InvalidInputError(
                f'unknown action {action!r}; known actions: {list(names)}') from None
    if isinstance(action, bool) or not isinstance(action, (int, np.integer)):
        raise InvalidInputError(f'action {action!r} is neither an index nor a name')
    index = int(action)
    if not 0 <= index < len(names):
        raise InvalidInputError(
            f'unknown action index {index}; valid indices are 0..{len(names) - 1}')
    return index


def as_action_rows(actions: Any, n: int, count: int, *, extra: str = '') -> IntArray:
    """Return ``actions`` as ``n`` int64 indices in ``0..count - 1`` (a scalar: repeated).

    ``extra`` names what index ``count - 1`` stands for when it is not an action of the model
    (the learned dynamics' recorded behaviour), for the error message.

    Raises:
        InvalidInputError: not ``n`` integers, or an index out of range.

    """
    a = np.asarray(actions)
    if a.ndim == 0:
        a = np.full(n, int(a))
    if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer):
        raise InvalidInputError(f'actions must be {n} integers, got shape {a.shape}')
    if n and (a.min() < 0 or a.max() >= count):
        top = count - 1 if not extra else count - 2
        raise InvalidInputError(f'action indices outside 0..{top}'
                                + (f' (and {count - 1}: {extra})' if extra else ''))
    out: IntArray = a.astype(np.int64)
    return out


def read_yaml(path: str | os.PathLike[str], what: str, *,
              unreadable: Callable[[str], Exception],
              invalid: Callable[[str], Exception] | None = None) -> Any:
    """Return the data of the YAML file at ``path`` (``yaml.safe_load``; None when empty).

    ``what`` names the file's role in the messages; ``unreadable`` makes the error for a file
    that cannot be read, ``invalid`` (default: ``unreadable``) the one for text that is not
    YAML. Both messages are one line: ``<path>: cannot read the <what>: <reason>`` and
    ``<path>: line L, column C: not valid YAML: <problem>``.
    """
    import yaml

    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise unreadable(f'{p}: cannot read the {what}: {exc}') from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise (invalid or unreadable)(f'{p}: {where}not valid YAML: {problem}') from None
