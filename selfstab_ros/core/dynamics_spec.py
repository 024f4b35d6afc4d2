"""What a model's learned dynamics depend on: the model spec's ``dynamics:`` key.

:class:`DynamicsSpec` names the attributes an action's effect depends on (``depends_on``), the
attributes that are angles (``angles``: wrapped to [-pi, pi)), an optional body frame
(``body_frame``: position changes in the robot's frame), the feature units (``scale``) and the
support rule (``neighbors``, ``radius``, ``min_support``) of
:class:`~selfstab_ros.core.dynamics.LearnedDynamics`. Without the key, the dynamics depend on
every attribute and nothing wraps.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the keys of a model spec's ``dynamics:`` mapping
DYNAMICS_KEYS = ('depends_on', 'angles', 'body_frame', 'scale', 'neighbors', 'radius',
                 'min_support')
#: defaults of a declared ``dynamics:`` key (without the key, the planner's settings apply)
DEFAULT_NEIGHBORS = 16
DEFAULT_RADIUS = 0.5
DEFAULT_MIN_SUPPORT = 4
_TWO_PI = 2.0 * math.pi


def wrap(values: Any) -> FloatArray:
    """Return angles wrapped to [-pi, pi)."""
    out: FloatArray = (np.asarray(values, dtype=np.float64) + math.pi) % _TWO_PI - math.pi
    return out


@dataclass(frozen=True)
class DynamicsSpec:
    """What the dynamics depend on, which attributes are angles, and the support rule.

    Attributes:
        state_names: the model's attribute names, in state order.
        depends_on: the attributes the change depends on, in state order.
        angles: the attributes that are angles, in state order.
        body_frame: (x, y, heading) names: position changes are learned in the heading's
            frame (empty: in the state's frame).
        scale: (name, unit) pairs: a difference of ``unit`` in that attribute is one feature
            unit (others: the recorded spread; angles 1).
        neighbors, radius, min_support: of :class:`LearnedDynamics` (None: the caller's).
        declared: whether the model spec has a ``dynamics:`` key.

    """

    state_names: tuple[str, ...]
    depends_on: tuple[str, ...]
    angles: tuple[str, ...] = ()
    body_frame: tuple[str, ...] = ()
    scale: tuple[tuple[str, float], ...] = ()
    neighbors: int | None = None
    radius: float | None = None
    min_support: int | None = None
    declared: bool = False

    def __post_init__(self) -> None:
        names = list(self.state_names)
        for key in ('depends_on', 'angles', 'body_frame'):
            for name in getattr(self, key):
                if name not in names:
                    raise ConfigError(f'dynamics.{key}: {name!r} is not a state attribute '
                                      f'(one of {names})')
        if self.body_frame:
            if len(self.body_frame) != 3 or len(set(self.body_frame)) != 3:
                raise ConfigError('dynamics.body_frame needs two position attributes and a '
                                  f'heading, got {list(self.body_frame)}')
            if self.body_frame[2] not in self.angles:
                raise ConfigError(f'dynamics.body_frame: the heading {self.body_frame[2]!r} '
                                  'must be one of dynamics.angles')
        for name, unit in self.scale:
            if name not in names or not (math.isfinite(unit) and unit > 0):
                raise ConfigError(f'dynamics.scale.{name}: needs a state attribute and a '
                                  f'finite unit > 0, got {unit!r}')
        if self.neighbors is not None and self.neighbors < 1:
            raise ConfigError(f'dynamics.neighbors must be >= 1, got {self.neighbors}')
        if self.min_support is not None and not (
                1 <= self.min_support <= (self.neighbors or self.min_support)):
            raise ConfigError(f'dynamics.min_support must be in 1..neighbors, got '
                              f'{self.min_support}')
        if self.radius is not None and not self.radius > 0:
            raise ConfigError(f'dynamics.radius must be > 0, got {self.radius}')
        object.__setattr__(self, 'depends_on', tuple(n for n in names if n in self.depends_on))
        object.__setattr__(self, 'angles', tuple(n for n in names if n in self.angles))

    @classmethod
    def everything(cls, state_names: Sequence[str]) -> DynamicsSpec:
        """The spec of a model without a ``dynamics:`` key: depends on every attribute."""
        names = tuple(str(n) for n in state_names)
        return cls(names, names)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None,
                     state_names: Sequence[str]) -> DynamicsSpec:
        """Build from a spec's ``dynamics:`` mapping (None: :meth:`everything`).

        Raises:
            ConfigError: an unknown key, a name that is no attribute, or a bad value.

        """
        names = tuple(str(n) for n in state_names)
        if data is None:
            return cls.everything(names)
        if not isinstance(data, Mapping):
            raise ConfigError(f'dynamics must be a mapping, got {data!r}')
        unknown = sorted(set(data) - set(DYNAMICS_KEYS))
        if unknown:
            raise ConfigError(f'dynamics: unknown keys {unknown}; allowed: '
                              f'{", ".join(DYNAMICS_KEYS)}')
        frame = data.get('body_frame') or {}
        if frame and (not isinstance(frame, Mapping) or set(frame) != {'position', 'heading'}
                      or len(list(frame['position'])) != 2):
            raise ConfigError('dynamics.body_frame must be {position: [x, y], heading: yaw}')
        frame_names = (*[str(n) for n in frame['position']], str(frame['heading'])) \
            if frame else ()
        try:
            scale = tuple((str(k), float(v)) for k, v in (data.get('scale') or {}).items())
            return cls(names, tuple(str(n) for n in data.get('depends_on', names)),
                       tuple(str(n) for n in data.get('angles', ()) or ()), frame_names,
                       scale, _opt_int(data.get('neighbors', DEFAULT_NEIGHBORS)),
                       _opt_float(data.get('radius', DEFAULT_RADIUS)),
                       _opt_int(data.get('min_support', DEFAULT_MIN_SUPPORT)), declared=True)
        except (TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(f'dynamics: {exc}') from None

    @classmethod
    def of_model(cls, model: Any) -> DynamicsSpec:
        """The dynamics spec a model's stored spec declares (:meth:`everything` without one)."""
        spec = getattr(model, 'spec', None)
        body = spec.get('dynamics') if isinstance(spec, dict) else None
        return cls.from_mapping(body, model.state_names)

    @property
    def dim(self) -> int:
        """State dimension."""
        return len(self.state_names)

    @property
    def angle_mask(self) -> BoolArray:
        """Per attribute: whether it is an angle."""
        return np.array([n in self.angles for n in self.state_names], dtype=np.bool_)

    @property
    def depends_mask(self) -> BoolArray:
        """Per attribute: whether the change depends on it."""
        return np.array([n in self.depends_on for n in self.state_names], dtype=np.bool_)

    @property
    def prediction_mask(self) -> BoolArray:
        """Per attribute: whether a prediction depends on it (depends_on, or the heading)."""
        heading = self.body_frame[2:]
        return np.array([n in self.depends_on or n in heading for n in self.state_names],
                        dtype=np.bool_)

    @property
    def state_dependent(self) -> bool:
        """Whether a declared spec says an action's effect depends on the state."""
        return self.declared and bool(self.depends_on or self.body_frame)

    def unit(self, name: str) -> float | None:
        """The declared feature unit of an attribute, or None."""
        return next((u for n, u in self.scale if n == name), None)

    def frame_columns(self) -> tuple[int, int, int] | None:
        """Column indices (x, y, heading) of the body frame, or None."""
        if not self.body_frame:
            return None
        x, y, h = (self.state_names.index(n) for n in self.body_frame)
        return x, y, h

    def normalize(self, states: Any) -> FloatArray:
        """Return states with the angle attributes wrapped to [-pi, pi)."""
        out = np.array(states, dtype=np.float64)
        mask = self.angle_mask
        if mask.any():
            out[..., mask] = wrap(out[..., mask])
        return out

    def difference(self, after: Any, before: Any) -> FloatArray:
        """Return ``after - before``, angle differences wrapped to [-pi, pi)."""
        d = np.asarray(after, dtype=np.float64) - np.asarray(before, dtype=np.float64)
        mask = self.angle_mask
        if mask.any():
            d[..., mask] = wrap(d[..., mask])
        return d

    def to_body(self, deltas: FloatArray, states: FloatArray) -> FloatArray:
        """Rotate the position part of changes into the frame of ``states``' heading."""
        return self._rotate(deltas, states, -1.0)

    def to_world(self, deltas: FloatArray, states: FloatArray) -> FloatArray:
        """Rotate body-frame position changes back into the state's frame."""
        return self._rotate(deltas, states, 1.0)

    def _rotate(self, deltas: FloatArray, states: FloatArray, sign: float) -> FloatArray:
        out = np.array(deltas, dtype=np.float64)
        cols = self.frame_columns()
        if cols is None:
            return out
        x, y, h = cols
        c, s = np.cos(states[..., h]), sign * np.sin(states[..., h])
        dx, dy = out[..., x].copy(), out[..., y].copy()
        out[..., x] = c * dx - s * dy
        out[..., y] = s * dx + c * dy
        return out

    def to_dict(self) -> dict[str, Any]:
        """The spec's ``dynamics:`` mapping (what a model spec would say)."""
        out: dict[str, Any] = {'depends_on': list(self.depends_on),
                               'angles': list(self.angles)}
        if self.body_frame:
            out['body_frame'] = {'position': list(self.body_frame[:2]),
                                 'heading': self.body_frame[2]}
        if self.scale:
            out['scale'] = dict(self.scale)
        for key in ('neighbors', 'radius', 'min_support'):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


def _opt_int(value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not float(value).is_integer():
        raise ValueError(f'expected an integer, got {value!r}')
    return int(value)


def _opt_float(value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool):
        raise ValueError(f'expected a number, got {value!r}')
    return float(value)
