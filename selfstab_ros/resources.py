"""One way to find a data file (a layout, a model, a parameter file), in a checkout or installed.

:func:`find` looks, in this order, at

1. the explicit path, when one is given (a command-line option, a parameter): only there;
2. ``$SELFSTAB_DATA/<relative>`` (``os.pathsep``-separated roots, each laid out like the share);
3. the checkout: ``<source tree>/<relative>`` when this module runs from a source tree (the
   directory holding ``package.xml`` and ``selfstab_ros/``);
4. the ament share: ``<prefix>/share/selfstab_ros/<relative>`` for every prefix on
   ``AMENT_PREFIX_PATH`` that holds the ament index marker
   ``share/ament_index/resource_index/packages/selfstab_ros``, then the prefix this package is
   installed under.

and raises :class:`ResourceNotFoundError` listing every place it looked. Pure: no rclpy, no
ament_index_python (the index is a directory of marker files; reading it is a stat), so the
pure worlds and the experiments use it as the nodes do.
"""
from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from pathlib import Path

from selfstab_ros.core.errors import ConfigError

PACKAGE = 'selfstab_ros'
#: The environment variable naming extra data roots (laid out like the package share).
ENV = 'SELFSTAB_DATA'
_HERE = Path(__file__).resolve()

__all__ = ['ENV', 'PACKAGE', 'ResourceNotFoundError', 'checkout_root', 'find', 'search_path',
           'share_dirs']


class ResourceNotFoundError(ConfigError):
    """A data file is in none of the places :func:`find` looks (the message lists them)."""


def checkout_root() -> Path | None:
    """Return the source tree this module runs from, or None when it runs installed."""
    root = _HERE.parents[1]  # selfstab_ros/resources.py -> the tree holding selfstab_ros/
    if (root / 'package.xml').is_file() and (root / PACKAGE).is_dir():
        return root
    return None


def _own_prefix() -> Path | None:
    # <prefix>/lib/pythonX.Y/site-packages/selfstab_ros/resources.py
    parts = _HERE.parts
    if len(parts) > 5 and parts[-3] in ('site-packages', 'dist-packages'):
        return _HERE.parents[4]
    return None


def share_dirs() -> Iterator[Path]:
    """Yield ``<prefix>/share/selfstab_ros`` of every prefix that has the package installed."""
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    own = _own_prefix()
    if own is not None:
        prefixes.append(own)
    seen: set[Path] = set()
    for prefix in prefixes:
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
        if prefix in seen or not marker.is_file():
            continue
        seen.add(prefix)
        yield prefix / 'share' / PACKAGE


def search_path(relative: str | os.PathLike[str]) -> list[Path]:
    """Return the candidates for ``relative`` in lookup order (environment, checkout, share)."""
    rel = Path(relative)
    if rel.is_absolute():
        return [rel]
    out = [Path(root) / rel for root in os.environ.get(ENV, '').split(os.pathsep) if root]
    root = checkout_root()
    if root is not None:
        out.append(root / rel)
    out.extend(share / rel for share in share_dirs())
    return out


def find(relative: str | os.PathLike[str], explicit: str | os.PathLike[str] | None = None, *,
         cwd: bool = False) -> Path:
    """Return the file or directory ``relative`` names (see the module docstring for where).

    ``explicit``: a path the user gave; when set (non-empty) it is the only candidate.
    ``cwd``: ``relative`` is itself a user's path: try it from the working directory first.

    Raises:
        ResourceNotFoundError: nothing exists at any candidate; the message lists them all.

    """
    if explicit is not None and str(explicit):
        candidates = [Path(explicit)]
    else:
        candidates = search_path(relative)
        if cwd and not Path(relative).is_absolute():
            candidates.insert(0, Path(relative))
    for candidate in candidates:
        if candidate.exists():
            return candidate
    looked = ', '.join(str(c) for c in candidates) or 'nowhere'
    searched = not explicit and not Path(relative).is_absolute()
    hint = f' (or set {ENV} to a root holding it)' if searched else ''
    raise ResourceNotFoundError(f'cannot find {relative}: looked in {looked}{hint}')


@functools.cache
def models_dir() -> Path:
    """The shipped models' folder (``config/models``), looked up by :func:`find` on first use.

    The one lookup every command's default model path starts from; importing a module never
    needs the data.

    Raises:
        ResourceNotFoundError: it is nowhere; the message lists where it looked.

    """
    return find('config/models')
