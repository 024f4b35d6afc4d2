"""The optional extras: what beyond the runtime each part needs, and the import of those packages.

The runtime (the supervisor, fleet, recorder and player nodes; ``selfstab model``, ``learn``,
``check``, ``whatif``, ``replay``, ``reindex`` and ``call``) needs rclpy, the message packages,
numpy, scipy, mcap and PyYAML (``requirements-base.txt``). Everything else is an extra, a
``requirements-<extra>.txt`` beside it and an ``extras_require`` entry of ``setup.py``:

===============  =============================  ===============================================
extra            packages                       for
===============  =============================  ===============================================
``sim``          pybullet, gymnasium            the PyBullet worlds, Gymnasium envs, bridge and
                                                policy nodes, the demo
``plots``        matplotlib, tqdm               figures (PNG) and progress bars
``dask``         dask, distributed              ``--workers`` / ``--scheduler``: many logs
``experiments``  sim + plots, Box2D, pygame-ce  the paper's experiments, training, benchmarks
===============  =============================  ===============================================

A module that uses one of them imports it where it is used, through this module:
``from selfstab_ros.extras import gymnasium`` is ``import gymnasium`` that, when the package is
missing, raises :class:`MissingExtra` (a ``SelfStabError``, so commands print it as their one
line) naming the extra. ``from selfstab_ros.extras import tqdm`` gives tqdm's bar, or
:class:`QuietBar` (no bar) when tqdm is missing: a progress bar is never what a command is for.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Iterable, Iterator
from types import ModuleType
from typing import Any

from selfstab_ros.core.errors import SelfStabError

#: extra -> what it is for (``requirements-<extra>.txt`` lists its packages)
EXTRAS: dict[str, str] = {
    'sim': 'the PyBullet worlds, Gymnasium envs, bridge and policy nodes, the demo',
    'plots': 'figures (PNG) and progress bars',
    'dask': 'learning and what-if over many logs on Dask (--workers, --scheduler)',
    'experiments': "the paper's experiments, training and benchmarks (sim and plots too)",
}

#: importable top-level name -> the extra that installs it
PROVIDED_BY: dict[str, str] = {
    'pybullet': 'sim', 'pybullet_utils': 'sim', 'pybullet_data': 'sim', 'gymnasium': 'sim',
    'matplotlib': 'plots', 'tqdm': 'plots',
    'dask': 'dask', 'distributed': 'dask',
}

#: the names ``from selfstab_ros.extras import NAME`` gives: a module, or tqdm's bar class
LAZY = ('pybullet', 'gymnasium', 'matplotlib', 'dask', 'distributed', 'tqdm')


class MissingExtra(SelfStabError, ModuleNotFoundError):
    """An optional package is not installed; the message names the extra that installs it."""

    def __init__(self, module: str, purpose: str = '') -> None:
        """Name ``module`` (a key of :data:`PROVIDED_BY`) and what needed it, if given."""
        self.extra = PROVIDED_BY[module]
        need = f'{purpose} needs {module}, which is' if purpose else f'{module} is'
        super().__init__(f"{need} not installed (the '{self.extra}' extra: pip install -r "
                         f'requirements-{self.extra}.txt)', name=module)


def require(module: str, purpose: str = '') -> ModuleType:
    """Import ``module`` (``pkg`` or ``pkg.sub``) of an extra and return it.

    Raises:
        MissingExtra: the extra's package is not installed. A package that is there but
            lacks something of its own raises that ``ModuleNotFoundError`` unchanged.

    """
    top = module.partition('.')[0]
    if top not in PROVIDED_BY:
        raise ValueError(f'{top} is not a package of an extra: {sorted(PROVIDED_BY)}')
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != top:
            raise
        raise MissingExtra(top, purpose) from None


def available(module: str) -> bool:
    """Return whether the extra's package ``module`` can be found (without importing it)."""
    try:
        return importlib.util.find_spec(module.partition('.')[0]) is not None
    except (ImportError, ValueError):
        return False


def output_or_skip(path: str | None, module: str, what: str) -> str | None:
    """Return ``path`` of an output written by default when ``module`` is installed, else None.

    Without it the output is skipped with one line on stderr (e.g. the what-if's timeline PNG
    without matplotlib); an output the user asked for by name goes to :func:`require` instead,
    which refuses it naming the extra.
    """
    if path is None or available(module):
        return path
    print(f'{what} skipped: {MissingExtra(module)}', file=sys.stderr)
    return None


class QuietBar:
    """tqdm's interface without output: the progress bar when tqdm is not installed."""

    def __init__(self, iterable: Iterable[Any] | None = None, *args: Any, **kwargs: Any) -> None:
        """Take what tqdm takes; keep the iterable and count updates."""
        self.iterable = iterable
        self.total = kwargs.get('total')
        self.n: float = 0

    def __iter__(self) -> Iterator[Any]:
        """Iterate the iterable, as tqdm does."""
        for item in self.iterable if self.iterable is not None else ():
            self.n += 1
            yield item

    def __enter__(self) -> QuietBar:
        """Return the bar."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the bar."""
        self.close()

    def update(self, n: float = 1) -> None:
        """Count ``n`` more done."""
        self.n += n

    def close(self) -> None:
        """Nothing to close."""

    def set_postfix(self, *args: Any, **kwargs: Any) -> None:
        """Nothing to show."""

    def set_postfix_str(self, *args: Any, **kwargs: Any) -> None:
        """Nothing to show."""

    def set_description(self, *args: Any, **kwargs: Any) -> None:
        """Nothing to show."""


def __getattr__(name: str) -> Any:
    """``from selfstab_ros.extras import NAME``: the extra's module, or tqdm's bar class."""
    if name == 'tqdm':
        try:
            return require('tqdm').tqdm
        except MissingExtra:
            return QuietBar
    if name in LAZY:
        return require(name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


__all__ = ['EXTRAS', 'LAZY', 'PROVIDED_BY', 'MissingExtra', 'QuietBar', 'available',
           'output_or_skip', 'require']
