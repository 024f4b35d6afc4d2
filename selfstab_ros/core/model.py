"""The SafetyModel: everything a robot learned in training that the supervisor needs.

It bundles the regions behind L and Z, the metric, the state-change set Sigma, the action-state
change table Omega and the visited states Psi, and saves to one ``.npz`` file without pickle:
a JSON header (format name and version, actions, regions, metric, Sigma, metadata) stored as a
byte array beside plain numeric arrays, read back with ``allow_pickle=False``.
"""
from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, InvalidInputError, ModelFormatError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.omega import Omega
from selfstab_ros.core.regions import Region, region_from_dict
from selfstab_ros.core.state_changes import StateChanges, state_changes_from_dict
from selfstab_ros.core.validation import action_index, as_state
from selfstab_ros.core.visited import VisitedStates

FloatArray = NDArray[np.float64]

FORMAT_NAME = 'selfstab-model'
FORMAT_VERSION = 1
_ARRAYS = ('header', 'omega_counts', 'omega_transitions', 'omega_delta_sum', 'visited')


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

    """

    actions: tuple[str, ...]
    legitimate: Region
    safe: Region
    metric: Metric
    omega: Omega
    visited: VisitedStates
    state_names: tuple[str, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)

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

    @classmethod
    def empty(cls, actions: Sequence[str], legitimate: Region, safe: Region, metric: Metric,
              changes: StateChanges, *, state_names: Sequence[str] = (),
              deduplicate: bool | None = None) -> SafetyModel:
        """Create a model with an empty Omega and Psi, ready to learn."""
        if deduplicate is None:
            deduplicate = changes.to_dict().get('type') == 'grid'
        return cls(tuple(actions), legitimate, safe, metric, Omega(actions, changes),
                   VisitedStates(legitimate.dim, metric, deduplicate=deduplicate),
                   tuple(state_names))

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
        """Learn from one transition: count it in Omega and add safe states to Psi.

        Returns the state-change classes the transition was counted under.
        """
        s = as_state(state, self.dim)
        s2 = as_state(next_state, self.dim, what='next state')
        labels = self.omega.record(action_index(action, self.actions), s2 - s)
        for x in (s, s2):
            if self.safe.contains(x):
                self.visited.add(x)
        return labels

    def safe_visited(self) -> VisitedStates:
        """Return the visited states that satisfy Z (the stabilization targets)."""
        states = self.visited.states
        if len(states) == 0:
            return VisitedStates(self.dim, self.metric, deduplicate=self.visited.deduplicate)
        return self.visited.subset(self.safe.contains_many(states))

    def with_regions(self, *, legitimate: Region | None = None, safe: Region | None = None,
                     metric: Metric | None = None) -> SafetyModel:
        """Return a model sharing Omega and Psi under other regions or metric (lambda sweeps)."""
        m = metric or self.metric
        visited = self.visited if m == self.metric else self.visited.with_metric(m)
        return SafetyModel(self.actions, legitimate or self.legitimate, safe or self.safe, m,
                           self.omega, visited, self.state_names, dict(self.metadata))

    # --- persistence -----------------------------------------------------------------------

    def header(self) -> dict[str, Any]:
        """Return the JSON header written to the model file."""
        return {
            'format': FORMAT_NAME, 'version': FORMAT_VERSION, 'dim': self.dim,
            'actions': list(self.actions), 'state_names': list(self.state_names),
            'legitimate': self.legitimate.to_dict(), 'safe': self.safe.to_dict(),
            'metric': self.metric.to_dict(), 'changes': self.changes.to_dict(),
            'omega_unclassified': self.omega.unclassified,
            'visited_deduplicate': self.visited.deduplicate, 'metadata': self.metadata,
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model to ``path`` (``.npz``), atomically; return the path written."""
        target = Path(path)
        header = json.dumps(self.header(), sort_keys=True).encode('utf-8')
        tmp = target.with_name(target.name + '.tmp')
        with open(tmp, 'wb') as fh:
            np.savez_compressed(
                fh, header=np.frombuffer(header, dtype=np.uint8),
                omega_counts=self.omega.counts, omega_transitions=self.omega.transitions,
                omega_delta_sum=self.omega.delta_sum,
                visited=np.ascontiguousarray(self.visited.states))
        os.replace(tmp, target)
        return target

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SafetyModel:
        """Read a model written by :meth:`save`.

        Raises:
            ModelFormatError: the file is missing, not a model, corrupt, truncated, or of another
                format version; the message names the file and the problem.

        """
        p = Path(path)
        if not p.is_file():
            raise ModelFormatError(f'model file {p} does not exist')
        try:
            with np.load(p, allow_pickle=False) as data:
                missing = [k for k in _ARRAYS if k not in data.files]
                if missing:
                    raise ModelFormatError(f'model file {p} lacks arrays {missing}')
                arrays = {k: data[k] for k in _ARRAYS}
        except ModelFormatError:
            raise
        except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError) as exc:
            raise ModelFormatError(f'model file {p} is corrupt or truncated: {exc}') from None
        try:
            header = json.loads(arrays['header'].astype(np.uint8).tobytes().decode('utf-8'))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ModelFormatError(f'model file {p} has an unreadable header: {exc}') from None
        return cls._from_parts(p, header, arrays)

    @classmethod
    def _from_parts(cls, p: Path, header: Any, arrays: dict[str, Any]) -> SafetyModel:
        if not isinstance(header, dict) or header.get('format') != FORMAT_NAME:
            raise ModelFormatError(f'{p} is not a {FORMAT_NAME} file')
        if header.get('version') != FORMAT_VERSION:
            raise ModelFormatError(
                f'{p} has format version {header.get("version")!r}; this build reads version '
                f'{FORMAT_VERSION}')
        try:
            actions = tuple(str(a) for a in header['actions'])
            changes = state_changes_from_dict(header['changes'])
            metric = Metric.from_dict(header['metric'])
            omega = Omega(actions, changes)
            counts = np.asarray(arrays['omega_counts'], dtype=np.int64)
            transitions = np.asarray(arrays['omega_transitions'], dtype=np.int64)
            delta_sum = np.asarray(arrays['omega_delta_sum'], dtype=np.float64)
            if (counts.shape != omega.counts.shape or transitions.shape != omega.transitions.shape
                    or delta_sum.shape != omega.delta_sum.shape):
                raise ModelFormatError(f'{p}: Omega arrays do not match the header')
            if np.any(counts < 0) or np.any(transitions < 0) or not np.all(np.isfinite(delta_sum)):
                raise ModelFormatError(f'{p}: Omega holds negative or non-finite values')
            omega.counts, omega.transitions, omega.delta_sum = counts, transitions, delta_sum
            omega.unclassified = int(header.get('omega_unclassified', 0))
            visited = VisitedStates(int(header['dim']), metric,
                                    deduplicate=bool(header.get('visited_deduplicate', False)))
            visited.add_many(arrays['visited'])
            return cls(actions, region_from_dict(header['legitimate']),
                       region_from_dict(header['safe']), metric, omega, visited,
                       tuple(str(n) for n in header.get('state_names', ())),
                       dict(header.get('metadata') or {}))
        except ModelFormatError:
            raise
        except (ConfigError, InvalidInputError, KeyError, TypeError, ValueError) as exc:
            raise ModelFormatError(f'{p}: inconsistent model contents: {exc}') from None
