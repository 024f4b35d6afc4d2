"""Model spec files: a robot's state space, actions and regions, written in YAML, no Python.

A spec says everything an empty :class:`SafetyModel` needs (state names, actions, L and Z, the
metric, Sigma) plus what learning needs to agree on (the quantization the supervisor applies,
the bounds of Psi). ``selfstab model init SPEC.yaml -o model.npz`` turns it into a model file;
docs/onboarding.md documents every key. Validation is strict: an unknown key, a wrong type, a
dimension that does not fit, or a Z outside L is a :class:`SpecError` whose one-line message
names the file and the key (``spec.yaml: safe.box.low: ...``).

Regions (``legitimate`` = L, ``safe`` = Z) are one of::

    box: {low: [-2, -2], high: [2, 2]}      # bounds may be -.inf / .inf (or '-inf', 'inf')
    cells: [[1, 1], [1, 2]]                  # a finite set of grid cells
    layout: grid.txt                         # a character grid (see parse_layout)

Sigma (``changes``) is ``sign: {dead_band: ..., step: ...}`` for continuous states, or
``grid: unit_moves`` / ``grid: [[1, 0], [-1, 0], ...]`` for grids.

``dynamics`` (optional) says what an action's effect depends on, for the learned dynamics
(:mod:`selfstab_ros.core.dynamics`)::

    dynamics:
      depends_on: [v, w]          # not where the robot is: data inside Z informs outside it
      angles: [yaw]               # wrapped to [-pi, pi)
      body_frame: {position: [x, y], heading: yaw}
      scale: {v: 0.1, w: 0.3}     # feature units
      neighbors: 16
      radius: 0.5
      min_support: 4
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core.dynamics import DYNAMICS_KEYS, DynamicsSpec
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, CellSet, Region
from selfstab_ros.core.state_changes import GridStateChanges, SignStateChanges, StateChanges
from selfstab_ros.core.transitions import DEFAULT_CAPACITY
from selfstab_ros.core.validation import read_yaml

SPEC_VERSION = 1
_TOP_KEYS = ('version', 'name', 'description', 'state', 'actions', 'legitimate', 'safe',
             'metric', 'changes', 'quantization', 'visited', 'transitions', 'dynamics',
             'metadata')
_REQUIRED = ('state', 'actions', 'legitimate', 'safe', 'changes')
#: layout characters: outside L, legitimate but unsafe, safe (in Z and L)
LAYOUT_OUTSIDE = '#'
LAYOUT_LEGITIMATE = '.'
LAYOUT_SAFE = 'o'


class SpecError(ConfigError):
    """A model spec is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class Quantization:
    """The supervisor's state quantization (``state_cell_size``, ``state_origin``)."""

    cell_size: tuple[float, ...]
    origin: tuple[float, ...]


@dataclass(frozen=True)
class ModelSpec:
    """A validated model spec (see the module docstring).

    Attributes:
        source: where it was read from (named in errors).
        state_names, actions: names, in index order.
        legitimate, safe: L and Z.
        metric: the distance.
        changes: Sigma.
        quantization: the quantization the supervisor's params must use, or None.
        visited_capacity: the most states Psi may hold (0: unbounded; past it a seeded
            reservoir sample; None: the core's default, bounded for continuous Sigma).
        visited_deduplicate: drop repeated states from Psi.
        visited_cell_size: keep one state of Psi per cell of this size (None: off).
        visited_seed: seed of Psi's reservoir.
        transition_capacity, transition_seed: the bounded store of recorded transitions
            (s, a, s') that the planner and the continuous check's ``nearest`` model use.
        data: the spec as a plain JSON-ready mapping (stored in the model's metadata).

    """

    source: str
    state_names: tuple[str, ...]
    actions: tuple[str, ...]
    legitimate: Region
    safe: Region
    metric: Metric
    changes: StateChanges
    quantization: Quantization | None = None
    visited_capacity: int | None = None
    visited_deduplicate: bool = False
    visited_cell_size: tuple[float, ...] | None = None
    visited_seed: int = 0
    transition_capacity: int = DEFAULT_CAPACITY
    transition_seed: int = 0
    name: str = ''
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """State dimension."""
        return len(self.state_names)

    def build_model(self) -> SafetyModel:
        """Return an empty SafetyModel (Omega and Psi empty) ready to learn into."""
        model = SafetyModel.empty(self.actions, self.legitimate, self.safe, self.metric,
                                  self.changes, state_names=self.state_names,
                                  deduplicate=self.visited_deduplicate,
                                  visited_cell_size=self.visited_cell_size,
                                  visited_capacity=self.visited_capacity,
                                  visited_seed=self.visited_seed,
                                  transition_capacity=self.transition_capacity,
                                  transition_seed=self.transition_seed, spec=dict(self.data))
        if self.name:
            model.metadata['robot'] = self.name
        return model


class _Ctx:
    """Error reporting: every message starts with the file and the dotted key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, text: str) -> SpecError:
        return SpecError(f'{self.source}: {key}: {text}')

    def mapping(self, value: Any, key: str, allowed: Sequence[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(key, f'must be a mapping, got {_show(value)}')
        for k in value:
            if not isinstance(k, str) or k not in allowed:
                raise self.fail(f'{key}.{k}' if key else str(k),
                                f'unknown key; allowed: {", ".join(allowed)}')
        return value

    def names(self, value: Any, key: str) -> tuple[str, ...]:
        if not isinstance(value, list) or not value:
            raise self.fail(key, f'must be a non-empty list of names, got {_show(value)}')
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool):
                raise self.fail(f'{key}[{i}]', f'{v} is a boolean: YAML reads unquoted '
                                'yes/no/on/off/true/false as booleans; quote the name')
            if not isinstance(v, (str, int)) or isinstance(v, float) or str(v) == '':
                raise self.fail(f'{key}[{i}]', f'must be a name, got {_show(v)}')
            out.append(str(v))
        if len(set(out)) != len(out):
            raise self.fail(key, f'names repeat: {out}')
        return tuple(out)

    def number(self, value: Any, key: str, *, allow_inf: bool = False) -> float:
        if isinstance(value, str) and allow_inf and value.strip().lower() in (
                'inf', '+inf', '-inf', '.inf', '+.inf', '-.inf'):
            return -math.inf if value.strip().startswith('-') else math.inf
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f'must be a number, got {_show(value)}')
        x = float(value)
        if math.isnan(x) or (math.isinf(x) and not allow_inf):
            raise self.fail(key, f'must be a finite number, got {value!r}')
        return x

    def vector(self, value: Any, key: str, dim: int, *, allow_inf: bool = False,
               broadcast: bool = False) -> tuple[float, ...]:
        if broadcast and not isinstance(value, list):
            return (self.number(value, key, allow_inf=allow_inf),) * dim
        if not isinstance(value, list):
            raise self.fail(key, f'must be a list of {dim} numbers, got {_show(value)}')
        if len(value) != dim and not (broadcast and len(value) == 1):
            raise self.fail(key, f'has {len(value)} values; the state has {dim} '
                            f'(one per state name)' + (' or give one value' if broadcast
                                                      else ''))
        out = tuple(self.number(v, f'{key}[{i}]', allow_inf=allow_inf)
                    for i, v in enumerate(value))
        return out * dim if len(out) == 1 and dim > 1 else out

    def positive_vector(self, value: Any, key: str, dim: int) -> tuple[float, ...]:
        out = self.vector(value, key, dim, broadcast=True)
        if any(x <= 0 for x in out):
            raise self.fail(key, f'must be > 0, got {list(out)}')
        return out

    def integer_vectors(self, values: list[Any], key: str, dim: int,
                        what: str) -> list[tuple[int, ...]]:
        out = []
        for i, c in enumerate(values):
            vec = self.vector(c, f'{key}[{i}]', dim)
            if any(v != round(v) for v in vec):
                raise self.fail(f'{key}[{i}]', f'{what} are integers, got {list(vec)}')
            out.append(tuple(int(v) for v in vec))
        return out


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def parse_layout(text: str, source: str = '<layout>') -> tuple[CellSet, CellSet]:
    """Parse a character grid into (L, Z) cell sets.

    Each non-empty line that does not start with ``;`` is a row (row 1 first); each character a
    column (column 1 first): ``#`` (or a space) outside L, ``.`` legitimate but unsafe, ``o``
    safe. Cells are (row, column).

    Raises:
        SpecError: for another character, or a grid without a legitimate or a safe cell.

    """
    legit: list[tuple[int, int]] = []
    safe: list[tuple[int, int]] = []
    row = 0
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith(';'):
            continue
        row += 1
        for col, ch in enumerate(line.rstrip('\n'), start=1):
            if ch in (LAYOUT_OUTSIDE, ' '):
                continue
            if ch not in (LAYOUT_LEGITIMATE, LAYOUT_SAFE):
                raise SpecError(f'{source}: line {lineno}, column {col}: character {ch!r}; '
                                f"use '#' outside L, '.' in L, 'o' in Z")
            legit.append((row, col))
            if ch == LAYOUT_SAFE:
                safe.append((row, col))
    if not safe:
        raise SpecError(f"{source}: no safe cell ('o') in the layout")
    return CellSet.from_cells(legit), CellSet.from_cells(safe)


def _region(ctx: _Ctx, value: Any, key: str, dim: int, base: Path | None,
            which: int) -> Region:
    spec = ctx.mapping(value, key, ('box', 'cells', 'layout'))
    if len(spec) != 1:
        raise ctx.fail(key, 'give exactly one of box, cells, layout')
    kind, body = next(iter(spec.items()))
    where = f'{key}.{kind}'
    if kind == 'box':
        box = ctx.mapping(body, where, ('low', 'high'))
        for k in ('low', 'high'):
            if k not in box:
                raise ctx.fail(f'{where}.{k}', 'missing')
        low = ctx.vector(box['low'], f'{where}.low', dim, allow_inf=True)
        high = ctx.vector(box['high'], f'{where}.high', dim, allow_inf=True)
        for i, (lo, hi) in enumerate(zip(low, high)):
            if lo > hi:
                raise ctx.fail(f'{where}', f'low[{i}] = {lo:g} is above high[{i}] = {hi:g}')
        return Box(low, high)
    if kind == 'cells':
        if not isinstance(body, list) or not body:
            raise ctx.fail(where, f'must be a non-empty list of cells, got {_show(body)}')
        return CellSet.from_cells(ctx.integer_vectors(body, where, dim, 'cells'))
    if not isinstance(body, str) or not body:
        raise ctx.fail(where, f'must be a file name, got {_show(body)}')
    if dim != 2:
        raise ctx.fail(where, f'a layout gives 2-D cells (row, column); the state has {dim}')
    path = Path(body)
    if not path.is_absolute() and base is not None:
        path = base / path
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ctx.fail(where, f'cannot read layout {path}: {exc}') from None
    return parse_layout(text, str(path))[which]


def _metric(ctx: _Ctx, value: Any, dim: int) -> Metric:
    if value is None:
        return Metric.named('manhattan')
    if isinstance(value, str):
        body: dict[str, Any] = {'name': value}
    else:
        body = ctx.mapping(value, 'metric', ('name', 'weights'))
    name = body.get('name', 'manhattan')
    if not isinstance(name, str):
        raise ctx.fail('metric.name', f'must be a name, got {_show(name)}')
    weights = None
    if body.get('weights') is not None:
        weights = ctx.vector(body['weights'], 'metric.weights', dim, broadcast=True)
        if any(w < 0 for w in weights):
            raise ctx.fail('metric.weights', f'must be >= 0, got {list(weights)}')
    try:
        return Metric.named(name, weights)
    except ConfigError as exc:
        raise ctx.fail('metric.name', str(exc)) from None


def _changes(ctx: _Ctx, value: Any, names: tuple[str, ...]) -> StateChanges:
    spec = ctx.mapping(value, 'changes', ('sign', 'grid'))
    if len(spec) != 1:
        raise ctx.fail('changes', 'give exactly one of sign, grid')
    kind, body = next(iter(spec.items()))
    dim = len(names)
    if kind == 'sign':
        body = ctx.mapping(body if body is not None else {}, 'changes.sign',
                           ('dead_band', 'step'))
        band = ctx.vector(body.get('dead_band', 0.0), 'changes.sign.dead_band', dim,
                          broadcast=True)
        if any(b < 0 for b in band):
            raise ctx.fail('changes.sign.dead_band', f'must be >= 0, got {list(band)}')
        step = (None if body.get('step') is None
                else ctx.positive_vector(body['step'], 'changes.sign.step', dim))
        return SignStateChanges(names, band, step)
    if body == 'unit_moves':
        return GridStateChanges.unit_moves(dim)
    if not isinstance(body, list) or not body:
        raise ctx.fail('changes.grid', "must be 'unit_moves' or a list of integer change "
                       f'vectors, got {_show(body)}')
    rows = ctx.integer_vectors(body, 'changes.grid', dim, 'grid changes')
    if len(set(rows)) != len(rows):
        raise ctx.fail('changes.grid', 'a change vector repeats')
    return GridStateChanges(tuple(rows))


def _inside(inner: Region, outer: Region) -> bool:
    """Whether region ``inner`` lies within ``outer`` (boxes and cell sets)."""
    if isinstance(inner, CellSet):
        return bool(np.all(outer.contains_many(inner.array)))
    if isinstance(inner, Box) and isinstance(outer, Box):
        return all(ol <= il and ih <= oh for il, ih, ol, oh in
                   zip(inner.low, inner.high, outer.low, outer.high))
    if isinstance(inner, Box) and isinstance(outer, CellSet):
        return inner.bounded and bool(np.all(outer.contains_many(
            np.asarray(_box_cells(inner), dtype=np.float64))))
    return True  # other region kinds: not checkable here


def _box_cells(box: Box) -> list[tuple[int, ...]]:
    ranges = [range(math.ceil(lo), math.floor(hi) + 1) for lo, hi in zip(box.low, box.high)]
    grid = np.stack(np.meshgrid(*ranges, indexing='ij'), axis=-1).reshape(-1, box.dim)
    return [tuple(int(v) for v in row) for row in grid]


def _json_ready(value: Any) -> Any:
    """Return the parsed YAML with infinities as strings, so it fits the model's JSON header."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return 'inf' if value > 0 else ('-inf' if value < 0 else 'nan')
    return value


def spec_from_dict(data: Any, source: str = '<spec>',
                   base: str | os.PathLike[str] | None = None) -> ModelSpec:
    """Validate a parsed spec mapping; ``base`` is the folder relative layout paths start from.

    Raises:
        SpecError: naming ``source`` and the key at fault.

    """
    ctx = _Ctx(source)
    if not isinstance(data, dict):
        raise SpecError(f'{source}: the spec must be a YAML mapping (key: value lines), got '
                        f'{_show(data)}')
    ctx.mapping(data, '', _TOP_KEYS)
    for key in _REQUIRED:
        if key not in data:
            raise ctx.fail(key, 'missing (required keys: ' + ', '.join(_REQUIRED) + ')')
    version = data.get('version', SPEC_VERSION)
    if version != SPEC_VERSION:
        raise ctx.fail('version', f'{version!r}; this build reads spec version {SPEC_VERSION}')
    name = data.get('name', '')
    if not isinstance(name, str):
        raise ctx.fail('name', f'must be text, got {_show(name)}')
    state = data['state']
    if isinstance(state, dict):
        state = ctx.mapping(state, 'state', ('names',)).get('names')
        names = ctx.names(state, 'state.names')
    else:
        names = ctx.names(state, 'state')
    actions = ctx.names(data['actions'], 'actions')
    dim = len(names)
    folder = Path(base) if base is not None else None
    legitimate = _region(ctx, data['legitimate'], 'legitimate', dim, folder, 0)
    safe = _region(ctx, data['safe'], 'safe', dim, folder, 1)
    if not _inside(safe, legitimate):
        raise ctx.fail('safe', 'Z must lie inside L (legitimate): some safe states are not '
                       'legitimate')
    metric = _metric(ctx, data.get('metric'), dim)
    changes = _changes(ctx, data['changes'], names)
    quantization = None
    if data.get('quantization') is not None:
        q = ctx.mapping(data['quantization'], 'quantization', ('cell_size', 'origin'))
        if 'cell_size' not in q:
            raise ctx.fail('quantization.cell_size', 'missing')
        size = ctx.positive_vector(q['cell_size'], 'quantization.cell_size', dim)
        origin = ctx.vector(q.get('origin', 0.0), 'quantization.origin', dim, broadcast=True)
        quantization = Quantization(size, origin)
    capacity: int | None = None
    dedup = isinstance(changes, GridStateChanges)
    cell_size: tuple[float, ...] | None = None
    seed = 0
    if data.get('visited') is not None:
        v = ctx.mapping(data['visited'], 'visited', ('capacity', 'deduplicate', 'cell_size',
                                                     'seed'))
        if v.get('capacity') is not None:
            capacity = _count(ctx, v['capacity'], 'visited.capacity')
        seed = _count(ctx, v.get('seed', 0), 'visited.seed')
        d = v.get('deduplicate', dedup)
        if not isinstance(d, bool):
            raise ctx.fail('visited.deduplicate', f'must be true or false, got {_show(d)}')
        dedup = d
        if v.get('cell_size') is not None:
            cell_size = ctx.positive_vector(v['cell_size'], 'visited.cell_size', dim)
    t_capacity, t_seed = DEFAULT_CAPACITY, 0
    if data.get('transitions') is not None:
        t = ctx.mapping(data['transitions'], 'transitions', ('capacity', 'seed'))
        t_capacity = _count(ctx, t.get('capacity', DEFAULT_CAPACITY), 'transitions.capacity')
        t_seed = _count(ctx, t.get('seed', 0), 'transitions.seed')
    if data.get('dynamics') is not None:
        _dynamics(ctx, data['dynamics'], names)
    if data.get('metadata') is not None and not isinstance(data['metadata'], dict):
        raise ctx.fail('metadata', f'must be a mapping, got {_show(data["metadata"])}')
    return ModelSpec(source, names, actions, legitimate, safe, metric, changes, quantization,
                     capacity, dedup, cell_size, seed, t_capacity, t_seed, name,
                     _json_ready(data))


def _dynamics(ctx: _Ctx, value: Any, names: tuple[str, ...]) -> DynamicsSpec:
    """Validate the ``dynamics:`` mapping, each problem naming its key."""
    body = ctx.mapping(value, 'dynamics', DYNAMICS_KEYS)
    for key in ('depends_on', 'angles'):
        items = body.get(key, [])
        if not isinstance(items, list):
            raise ctx.fail(f'dynamics.{key}', f'must be a list of state names, got '
                           f'{_show(items)}')
        for i, item in enumerate(items):
            if str(item) not in names or isinstance(item, bool):
                raise ctx.fail(f'dynamics.{key}[{i}]', f'{_show(item)} is not a state name '
                               f'(one of {", ".join(names)})')
    frame = body.get('body_frame')
    if frame is not None:
        frame = ctx.mapping(frame, 'dynamics.body_frame', ('position', 'heading'))
        position = frame.get('position')
        if not isinstance(position, list) or len(position) != 2 or 'heading' not in frame:
            raise ctx.fail('dynamics.body_frame', 'must be {position: [x, y], heading: yaw} '
                           'with two position names and a heading name')
        for key, item in (('position[0]', position[0]), ('position[1]', position[1]),
                          ('heading', frame['heading'])):
            if str(item) not in names:
                raise ctx.fail(f'dynamics.body_frame.{key}', f'{_show(item)} is not a state '
                               f'name (one of {", ".join(names)})')
    if body.get('scale') is not None:
        scale = ctx.mapping(body['scale'], 'dynamics.scale', names)
        for key, unit in scale.items():
            if ctx.number(unit, f'dynamics.scale.{key}') <= 0:
                raise ctx.fail(f'dynamics.scale.{key}', f'must be > 0, got {unit!r}')
    for key in ('neighbors', 'min_support'):
        if key in body and (isinstance(body[key], bool) or not isinstance(body[key], int)
                            or body[key] < 1):
            raise ctx.fail(f'dynamics.{key}', f'must be an integer >= 1, got '
                           f'{_show(body[key])}')
    if 'radius' in body and ctx.number(body['radius'], 'dynamics.radius') <= 0:
        raise ctx.fail('dynamics.radius', f'must be > 0, got {body["radius"]!r}')
    try:
        return DynamicsSpec.from_mapping(body, names)
    except ConfigError as exc:
        raise ctx.fail('dynamics', str(exc).removeprefix('dynamics: ')) from None


def _count(ctx: _Ctx, value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ctx.fail(key, f'must be an integer >= 0, got {_show(value)}')
    return value


def load_spec(path: str | os.PathLike[str]) -> ModelSpec:
    """Read and validate a spec file (YAML).

    Raises:
        SpecError: for an unreadable file, bad YAML or an invalid spec (one line, with the file
            and key).

    """
    p = Path(path)
    data = read_yaml(p, 'spec', unreadable=SpecError)
    return spec_from_dict(data, str(p), p.parent)
