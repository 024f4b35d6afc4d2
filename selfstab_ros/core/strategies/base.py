"""What every recovery strategy shares: the nudge it returns and the protocols it meets."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.faults import FaultEvent

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Nudge:
    """A stabilizing nudge: the action to take and why.

    Attributes:
        action: action index.
        sigma: the state-change class it aims for.
        probability: P(sigma | action) from Omega.
        confidence: 95% Wilson lower bound of that probability.
        keeps_nominal: the strategy judged the nominal command (``action``) as good as any
            nudge, so the decision passes the nominal instead of overriding it (minimal
            intervention; only a :class:`NominalAwareStrategy` sets it).

    """

    action: int
    sigma: int
    probability: float
    confidence: float
    keeps_nominal: bool = False


class RecoveryStrategy(Protocol):
    """Chooses nudges during one recovery; may learn from their outcomes."""

    name: str

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Start a recovery from ``state`` towards the target safe state eta."""
        ...

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the next nudge, or None when no known action can make progress."""
        ...

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """Learn from the outcome of a nudge taken at ``state``."""
        ...

    def refresh(self) -> None:
        """Drop what was derived from the model, after Omega or Psi learned more."""
        ...


@runtime_checkable
class NominalAwareStrategy(Protocol):
    """A strategy that can leave a good nominal command in place (minimal intervention).

    The stabilizer calls ``choose_with_nominal`` instead of ``choose`` when it knows the
    nominal's action; a returned nudge with ``keeps_nominal`` set is no override.
    """

    def choose_with_nominal(self, state: FloatArray, target: FloatArray,
                            nominal: int) -> Nudge | None:
        """Return the next nudge, the nominal kept (``keeps_nominal``), or None."""
        ...


@runtime_checkable
class NominalRecorder(Protocol):
    """A strategy that learns the nominal policy from the (state, nominal action) it is shown.

    The stabilizer calls ``record_nominal`` at every step it is given the nominal (inside Z
    too) when ``records_nominal`` is true.
    """

    @property
    def records_nominal(self) -> bool:
        """Whether recording is on (the stabilizer skips the call otherwise)."""
        ...

    def record_nominal(self, state: FloatArray, nominal: int) -> None:
        """Record the nominal's action at ``state``."""
        ...



@runtime_checkable
class TransitionWitness(Protocol):
    """A strategy shown every applied transition (s, a, s'), inside Z too: a fault detector.

    The supervisor's arbiter calls ``witness`` through the stabilizer at each fresh state
    when every command since the previous one was the same action (the action the robot
    executed, nudge or nominal); ``broken`` says which actions it holds broken now.
    """

    @property
    def broken(self) -> frozenset[int]:
        """The actions that stopped working (their observed effect no longer matches)."""
        ...

    def witness(self, state: FloatArray, action: int, next_state: FloatArray
                ) -> tuple[FaultEvent, ...]:
        """Judge one applied transition; return the verdicts it changed."""
        ...

    def reset(self) -> None:
        """A new episode or activation: forget the running plan and the verdicts."""
        ...
