"""The SafetyModel: everything a robot learned in training that the supervisor needs.

It bundles the regions behind L and Z, the metric, the state-change set Sigma, the action-state
change table Omega, the visited states Psi and a bounded store of recorded transitions, and
saves to one ``.npz`` file without pickle (the format of ``core/npzfile.py``): a JSON header
(format name and version, actions, regions, metric, Sigma, Psi and store parameters, the
optional model spec, metadata) stored as a byte array beside plain numeric arrays.

Loading trusts nothing in the file: every ``.npy`` member's header (dtype, shape) is read and
checked against the JSON header and a size budget before a byte of data is allocated, and any
problem, whatever the file holds, is a :class:`ModelFormatError` naming the file (or the
``OSError`` of opening it). Format version 1 files (no transitions, no spec) still load.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics import DynamicsSpec
from selfstab_ros.core.errors import ConfigError, InvalidInputError, ModelFormatError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.npzfile import DEFAULT_MAX_BYTES, NpzReader, read_npz, short, write_npz
from selfstab_ros.core.omega import Omega
from selfstab_ros.core.pushes import LearningPushTest
from selfstab_ros.core.regions import Region, region_from_dict
from selfstab_ros.core.state_changes import StateChanges, state_changes_from_dict
from selfstab_ros.core.transitions import DEFAULT_CAPACITY, TransitionStore
from selfstab_ros.core.validation import action_index, as_state
from selfstab_ros.core.visited import VisitedStates

FloatArray = NDArray[np.float64]

FORMAT_NAME = 'selfstab-model'
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
_V1_ARRAYS = ('header', 'omega_counts', 'omega_transitions', 'omega_delta_sum', 'visited')
_V2_ARRAYS = _V1_ARRAYS + ('transition_states', 'transition_actions', 'transition_next')

#: Limits on what a model file may declare; checked before anything is allocated.
MAX_DIM = 1024
MAX_OMEGA_CELLS = 10**7
#: Psi's default capacity for continuous Sigma in :meth:`SafetyModel.empty` (64 MB at 8-D).
DEFAULT_VISITED_CAPACITY = 10**6


class LearnStep(NamedTuple):
    """What one transition taught a model.

    Attributes:
        labels: the state-change classes it was counted under in Omega.
        new_states: the safe states it added to Psi (each already validated).
        push: the change was a push (no action explains it): left out of Omega and the
            transition store (Psi still takes the states, where the robot really was).

    """

    labels: tuple[int, ...]
    new_states: tuple[FloatArray, ...]
    push: bool = False


@dataclass
class SafetyModel:
    """A robot's learned safety knowledge.

    Attributes:
        actions: action names, in index order.
        legitimate: region of legitimate states (L).
        safe: region of safe states (Z), a subset of ``legitimate``.
        metric: distance between states.
        omega: the action-state change table.
        visited: Psi, the states visited in training. Only safe visited states serve as
            stabilization targets (paper: S_F is a subset of S_Z).
        state_names: a name per state attribute.
        metadata: free-form JSON-serialisable facts (how it was trained, seeds, ...).
        transitions: a bounded, seeded reservoir of recorded (s, a, s'); an empty store of
            the default capacity when not given.
        spec: the model spec the model was made from (JSON-ready mapping), if any. Its
            ``dynamics:`` key (:class:`~selfstab_ros.core.dynamics.DynamicsSpec`) names the
            angle attributes (their changes are wrapped) and turns on the learning step's
            push test.
        pushes: transitions the learning step left out as pushes.

    """

    actions: tuple[str, ...]
    legitimate: Region
    safe: Region
    metric: Metric
    omega: Omega
    visited: VisitedStates
    state_names: tuple[str, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)
    transitions: TransitionStore = None  # type: ignore[assignment]
    spec: dict[str, Any] | None = None
    pushes: int = 0
    _last_next: FloatArray | None = field(default=None, init=False, repr=False, compare=False)
    _dynamics: DynamicsSpec = field(init=False, repr=False, compare=False)
    _push_test: LearningPushTest | None = field(default=None, init=False, repr=False,
                                                compare=False)
    _angles: NDArray[np.bool_] | None = field(default=None, init=False, repr=False,
                                              compare=False)

    def __post_init__(self) -> None:
        dim = self.legitimate.dim
        if self.safe.dim != dim or self.omega.changes.dim != dim or self.visited.dim != dim:
            raise ConfigError(
                f'dimensions disagree: L {self.legitimate.dim}, Z {self.safe.dim}, '
                f'Sigma {self.omega.changes.dim}, Psi {self.visited.dim}')
        if tuple(self.omega.actions) != tuple(self.actions):
            raise ConfigError('omega and the model name different actions')
        if not self.state_names:
            self.state_names = tuple(f'x{i}' for i in range(dim))
        if len(self.state_names) != dim:
            raise ConfigError(f'{len(self.state_names)} state names for dimension {dim}')
        if self.transitions is None:
            self.transitions = TransitionStore(dim, len(self.actions))
        if self.transitions.dim != dim or self.transitions.n_actions != len(self.actions):
            raise ConfigError(
                f'the transition store has dimension {self.transitions.dim} and '
                f'{self.transitions.n_actions} actions; the model {dim} and {len(self.actions)}')
        if self.spec is not None and not isinstance(self.spec, dict):
            raise ConfigError(f'the model spec must be a mapping, got {type(self.spec).__name__}')
        self._derive_dynamics()

    def _derive_dynamics(self) -> None:
        """Read the spec's ``dynamics:``: the angles and whether learning tests for pushes."""
        self._dynamics = DynamicsSpec.of_model(self)
        angles = self._dynamics.angle_mask
        self._angles = angles if angles.any() else None
        step = getattr(self.changes, 'step', None)
        self._push_test = (LearningPushTest(len(self.actions), self._dynamics,
                                            None if step is None else np.asarray(step))
                           if self._dynamics.declared and self.changes.multi_label else None)

    @property
    def dynamics(self) -> DynamicsSpec:
        """What the model spec says the dynamics depend on (every attribute without it)."""
        return self._dynamics

    @property
    def angle_mask(self) -> NDArray[np.bool_]:
        """Per attribute: whether it is an angle (``dynamics.angles``: changes wrap)."""
        return self._dynamics.angle_mask

    def change(self, state: Any, next_state: Any) -> FloatArray:
        """Return ``next_state - state``, angle attributes wrapped to [-pi, pi)."""
        d = np.asarray(next_state, dtype=np.float64) - np.asarray(state, dtype=np.float64)
        if self._angles is not None:
            d[..., self._angles] = (d[..., self._angles] + np.pi) % (2 * np.pi) - np.pi
        return d

    @classmethod
    def empty(cls, actions: Sequence[str], legitimate: Region, safe: Region, metric: Metric,
              changes: StateChanges, *, state_names: Sequence[str] = (),
              deduplicate: bool | None = None,
              visited_cell_size: float | Sequence[float] | None = None,
              visited_capacity: int | None = None, visited_seed: int = 0,
              transition_capacity: int = DEFAULT_CAPACITY, transition_seed: int = 0,
              spec: dict[str, Any] | None = None) -> SafetyModel:
        """Create a model with an empty Omega, Psi and transition store, ready to learn.

        ``deduplicate`` defaults to exact de-duplication of Psi for grid Sigma. For
        continuous states bound Psi with ``visited_cell_size`` and ``visited_capacity``; the
        capacity defaults to :data:`DEFAULT_VISITED_CAPACITY` for continuous Sigma and to no
        limit for grids (their cells bound Psi already).
        """
        grid = changes.to_dict().get('type') == 'grid'
        if deduplicate is None:
            deduplicate = grid
        if visited_capacity is None:
            visited_capacity = 0 if grid else DEFAULT_VISITED_CAPACITY
        dim = legitimate.dim
        return cls(tuple(actions), legitimate, safe, metric, Omega(actions, changes),
                   VisitedStates(dim, metric, deduplicate=deduplicate,
                                 cell_size=visited_cell_size, capacity=visited_capacity,
                                 seed=visited_seed),
                   tuple(state_names),
                   transitions=TransitionStore(dim, len(tuple(actions)),
                                               capacity=transition_capacity,
                                               seed=transition_seed),
                   spec=spec)

    @property
    def dim(self) -> int:
        """State dimension."""
        return self.legitimate.dim

    @property
    def changes(self) -> StateChanges:
        """The state-change set Sigma."""
        return self.omega.changes

    def is_legitimate(self, state: Any) -> bool:
        """L(state)."""
        return self.legitimate.contains(as_state(state, self.dim))

    def is_safe(self, state: Any) -> bool:
        """Z(state)."""
        return self.safe.contains(as_state(state, self.dim))

    def distance_to_safety(self, state: Any) -> float:
        """d_Z(state), paper eq. (1): the distance to the nearest safe state (0 when safe)."""
        return self.safe.distance(as_state(state, self.dim), self.metric)

    def observe(self, state: Any, action: int | str, next_state: Any) -> tuple[int, ...]:
        """Learn from one transition (see :meth:`learn_step`); return its Omega classes."""
        return self.learn_step(state, action, next_state).labels

    def learn_step(self, state: Any, action: int | str, next_state: Any) -> LearnStep:
        """Learn from one transition: Omega, the transition store and Psi.

        Psi receives the next state s' when it is safe and differs from s, and s too when it
        is safe and does not continue the previous transition (s is not the previous s'): a
        stream of transitions adds each state once, not twice, and an idle robot (s' == s)
        adds nothing more. Psi's own rules (de-duplication, cell, capacity) decide what is
        kept. The change is wrapped for angle attributes; when the model spec declares its
        ``dynamics:``, a change no action explains (:class:`LearningPushTest`) is a push: it
        is counted in :attr:`pushes` and left out of Omega and the transition store.
        """
        s = as_state(state, self.dim)
        s2 = as_state(next_state, self.dim, what='next state')
        a = action_index(action, self.actions)
        delta = self.change(s, s2)
        push = self._push_test is not None and self._push_test.is_push(
            s, delta, self.transitions)
        if push:
            self.pushes += 1
            labels: tuple[int, ...] = ()
        else:
            labels = self.omega.record(a, delta)
            self.transitions.add(s, a, s2)
        chain = self._last_next is not None and np.array_equal(self._last_next, s)
        new: list[FloatArray] = []
        offered: list[FloatArray] = [] if chain else [s]
        if not np.array_equal(s2, s):  # an idle step adds nothing: s is in already
            offered.append(s2)
        for x in offered:
            if self.safe.contains(x) and self.visited.add(x):
                new.append(x.copy())
        self._last_next = s2.copy()
        return LearnStep(labels, tuple(new), push)

    def safe_visited(self) -> VisitedStates:
        """Return the visited states that satisfy Z (the stabilization targets)."""
        states = self.visited.states
        if len(states) == 0:
            return self.visited.empty_like()
        return self.visited.subset(self.safe.contains_many(states))

    def with_regions(self, *, legitimate: Region | None = None, safe: Region | None = None,
                     metric: Metric | None = None) -> SafetyModel:
        """Return a model sharing Omega, Psi and transitions under other regions or metric."""
        m = metric or self.metric
        visited = self.visited if m == self.metric else self.visited.with_metric(m)
        return SafetyModel(self.actions, legitimate or self.legitimate, safe or self.safe, m,
                           self.omega, visited, self.state_names, dict(self.metadata),
                           transitions=self.transitions, spec=self.spec, pushes=self.pushes)

    def merge(self, other: SafetyModel) -> SafetyModel:
        """Fold a partial model learned from another stream into this one, in place.

        Omega counts add up, ``other``'s Psi states are offered after ours and the transition
        stores merge. Whenever no capacity is reached the result equals learning this model's
        stream and then ``other``'s in one model (Omega's float sums up to rounding). Returns
        ``self``, so partial models reduce with ``functools.reduce``.

        Raises:
            ConfigError: when the models differ in actions, regions, metric, Sigma or spec.

        """
        for what, mine, theirs in (
                ('actions', list(self.actions), list(other.actions)),
                ('legitimate region', self.legitimate.to_dict(), other.legitimate.to_dict()),
                ('safe region', self.safe.to_dict(), other.safe.to_dict()),
                ('metric', self.metric.to_dict(), other.metric.to_dict()),
                ('state changes (Sigma)', self.changes.to_dict(), other.changes.to_dict())):
            if mine != theirs:
                raise ConfigError(f'cannot merge models with different {what}: '
                                  f'{short(mine)} and {short(theirs)}')
        if self.spec is not None and other.spec is not None and self.spec != other.spec:
            raise ConfigError('cannot merge models made from different model specs')
        self.omega.absorb(other.omega)
        self.visited.merge(other.visited)
        try:
            self.transitions.merge(other.transitions)
        except InvalidInputError as exc:
            raise ConfigError(f'cannot merge the transition stores: {exc}') from None
        if self.spec is None:
            self.spec = other.spec
            self._derive_dynamics()
        self.pushes += other.pushes
        if other._last_next is not None:
            self._last_next = other._last_next.copy()
        return self

    # --- persistence -----------------------------------------------------------------------

    def header(self) -> dict[str, Any]:
        """Return the JSON header written to the model file."""
        visited = self.visited.params()
        visited['seen'] = self.visited.seen
        return {
            'format': FORMAT_NAME, 'version': FORMAT_VERSION, 'dim': self.dim,
            'actions': list(self.actions), 'state_names': list(self.state_names),
            'legitimate': self.legitimate.to_dict(), 'safe': self.safe.to_dict(),
            'metric': self.metric.to_dict(), 'changes': self.changes.to_dict(),
            'omega_unclassified': self.omega.unclassified,
            'visited': visited, 'transitions': self.transitions.header(),
            'spec': self.spec, 'metadata': self.metadata, 'pushes': self.pushes,
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model to ``path`` (``.npz``), atomically; return the path written.

        Raises:
            ConfigError: ``path`` names no file (empty, ``/``, ``.``, ending in a separator),
                or the metadata or spec is not plain JSON.
            OSError: ``path`` is a directory, or cannot be written; the message names it.

        """
        arrays: dict[str, NDArray[Any]] = {
            'omega_counts': self.omega.counts, 'omega_transitions': self.omega.transitions,
            'omega_delta_sum': self.omega.delta_sum,
            'visited': np.ascontiguousarray(self.visited.states),
        }
        arrays.update(self.transitions.to_arrays())
        return write_npz(path, self.header(), arrays, what='model')

    @classmethod
    def load(cls, path: str | os.PathLike[str], *,
             max_bytes: int = DEFAULT_MAX_BYTES) -> SafetyModel:
        """Read a model written by :meth:`save` (format version 1 or 2).

        ``max_bytes`` bounds the memory all arrays of the file may take; sizes are read from
        the members' headers and checked before anything is allocated.

        Raises:
            ModelFormatError: the file is missing, not a model, corrupt, truncated, too large,
                or of another format version; the one-line message names the file.
            OSError: the file exists but cannot be opened (e.g. permission denied).

        """
        return read_npz(path, 'model', lambda reader: _Loader(reader).load(),
                        max_bytes=max_bytes)


def _int(header: dict[str, Any], key: str, default: int | None, low: int, high: int) -> int:
    value = header.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ModelFormatError(f'header key {key!r} must be an integer in {low}..{high}, '
                               f'got {short(value, 60)}')
    return value


class _Loader:
    """Builds one SafetyModel from an open file, every size checked by the reader."""

    def __init__(self, reader: NpzReader) -> None:
        self.reader = reader
        self.fail = reader.fail
        self.read = reader.read

    def load(self) -> SafetyModel:
        if self.reader.names:
            self.reader.require(_V1_ARRAYS)
        header = self.reader.header(FORMAT_NAME, READABLE_VERSIONS)
        return self.build(header)

    def build(self, header: dict[str, Any]) -> SafetyModel:
        version = header['version']
        dim = _int(header, 'dim', None, 1, MAX_DIM)
        try:
            actions = tuple(str(a) for a in _list(header, 'actions'))
            changes = state_changes_from_dict(header['changes'])
            metric = Metric.from_dict(header['metric'])
            legitimate = region_from_dict(header['legitimate'])
            safe = region_from_dict(header['safe'])
        except (ConfigError, InvalidInputError, KeyError, TypeError, ValueError) as exc:
            raise self.fail(f'inconsistent model contents: {short(exc)}') from None
        if metric.weights is not None and len(metric.weights) != dim:
            raise self.fail(f'the metric has {len(metric.weights)} weights for dimension {dim}')
        if changes.dim != dim or legitimate.dim != dim or safe.dim != dim:
            raise self.fail(f'header dim {dim} disagrees with Sigma ({changes.dim}), L '
                            f'({legitimate.dim}) or Z ({safe.dim})')
        n_a, n_s = len(actions), len(changes.labels)
        if n_a == 0 or n_a * n_s > MAX_OMEGA_CELLS:
            raise self.fail(f'{n_a} actions x {n_s} state changes is outside 1..'
                            f'{MAX_OMEGA_CELLS} Omega cells')
        try:
            omega = Omega(actions, changes)
        except ConfigError as exc:
            raise self.fail(f'inconsistent model contents: {short(exc)}') from None

        def exactly(expected: tuple[int, ...]) -> Any:
            return lambda shape: '' if tuple(shape) == expected else (
                f'Omega arrays do not match the header (expected {expected})')

        counts = self.read('omega_counts', 'iu', exactly((n_a, n_s))).astype(np.int64)
        transitions = self.read('omega_transitions', 'iu', exactly((n_a,))).astype(np.int64)
        delta_sum = self.read('omega_delta_sum', 'fiu',
                              exactly((n_a, dim))).astype(np.float64)
        if np.any(counts < 0) or np.any(transitions < 0) or not np.all(np.isfinite(delta_sum)):
            raise self.fail('Omega holds negative or non-finite values')
        omega.counts, omega.transitions, omega.delta_sum = counts, transitions, delta_sum
        omega.unclassified = _int(header, 'omega_unclassified', 0, 0, 2**62)

        if version == 1:
            vparams: dict[str, Any] = {'deduplicate': bool(header.get('visited_deduplicate'))}
            vseen = None
        else:
            raw_params = header.get('visited')
            if not isinstance(raw_params, dict):
                raise self.fail('header key "visited" must be a mapping')
            vparams = raw_params
            vseen = _int(vparams, 'seen', 0, 0, 2**62)
            _int(vparams, 'capacity', 0, 0, 2**40)
            _int(vparams, 'seed', 0, 0, 2**63 - 1)
        vcap = int(vparams.get('capacity', 0))

        def rows(limit: int) -> Any:
            def check(shape: tuple[int, ...]) -> str:
                if len(shape) != 2 or shape[1] != dim:
                    return f'expected (n, {dim})'
                return f'more than capacity {limit} rows' if limit and shape[0] > limit else ''
            return check

        states = self.read('visited', 'fiu', rows(vcap)).astype(np.float64)
        try:
            visited = VisitedStates.restore(dim, metric, vparams, states,
                                            len(states) if vseen is None else vseen)
        except (ConfigError, InvalidInputError) as exc:
            raise self.fail(f'bad visited states: {short(exc)}') from None

        store = self.read_store(header, version, dim, n_a, rows)
        spec = header.get('spec')
        if spec is not None and not isinstance(spec, dict):
            raise self.fail('header key "spec" must be a mapping or null')
        metadata = header.get('metadata') or {}
        if not isinstance(metadata, dict):
            raise self.fail('header key "metadata" must be a mapping')
        try:
            return SafetyModel(actions, legitimate, safe, metric, omega, visited,
                               tuple(str(n) for n in _list(header, 'state_names', [])),
                               dict(metadata), transitions=store, spec=spec,
                               pushes=_int(header, 'pushes', 0, 0, 2**62))
        except (ConfigError, InvalidInputError) as exc:
            raise self.fail(f'inconsistent model contents: {short(exc)}') from None

    def read_store(self, header: dict[str, Any], version: int, dim: int, n_a: int,
                   rows: Any) -> TransitionStore:
        if version == 1:
            return TransitionStore(dim, n_a)
        theader = header.get('transitions')
        if not isinstance(theader, dict):
            raise self.fail('header key "transitions" must be a mapping')
        capacity = _int(theader, 'capacity', DEFAULT_CAPACITY, 0, 2**40)
        _int(theader, 'seen', 0, 0, 2**62)
        _int(theader, 'seed', 0, 0, 2**63 - 1)
        self.reader.require(_V2_ARRAYS)
        arrays = {
            'transition_states': self.read('transition_states', 'fiu', rows(capacity)),
            'transition_next': self.read('transition_next', 'fiu', rows(capacity)),
            'transition_actions': self.read('transition_actions', 'iu', lambda shape: (
                'expected a vector' if len(shape) != 1 else
                f'more than capacity {capacity}' if shape[0] > capacity else '')),
        }
        try:
            return TransitionStore.from_arrays(dim, n_a, theader, arrays)
        except (ConfigError, InvalidInputError) as exc:
            raise self.fail(f'bad transition store: {short(exc)}') from None


def _list(header: dict[str, Any], key: str, default: Any = None) -> list[Any]:
    value = header.get(key, default)
    if not isinstance(value, list):
        raise ModelFormatError(f'header key {key!r} must be a list, got {short(value, 60)}')
    return value
