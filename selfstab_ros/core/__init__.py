"""The pure self-stabilization core: no ROS, no PyBullet, only numpy and scipy.

Paper vocabulary: legitimacy L and safety Z (regions), distance to safety d_Z, the state-change
set Sigma, the action-state change table Omega, the visited states Psi, stabilizing nudges.
"""
from selfstab_ros.core.errors import (
    ConfigError,
    InvalidInputError,
    ModelFormatError,
    SelfStabError,
)
from selfstab_ros.core.metrics import EUCLIDEAN, MANHATTAN, Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import ActionChoice, Omega
from selfstab_ros.core.regions import Box, CellSet, Region, region_from_dict
from selfstab_ros.core.stabilizer import (
    Decision,
    Mode,
    RecoveryEvent,
    Stabilizer,
    StabilizerConfig,
)
from selfstab_ros.core.state_changes import (
    GridStateChanges,
    SignStateChanges,
    StateChanges,
    state_changes_from_dict,
)
from selfstab_ros.core.strategies import (
    STRATEGIES,
    FieldStrategy,
    GreedyStrategy,
    LookaheadStrategy,
    Nudge,
    RecoveryStrategy,
    make_strategy,
    strategies_for,
    strategy_problem,
)
from selfstab_ros.core.visited import VisitedStates

__all__ = [
    'EUCLIDEAN', 'MANHATTAN', 'STRATEGIES', 'ActionChoice', 'Box', 'CellSet', 'ConfigError',
    'Decision', 'FieldStrategy', 'GreedyStrategy', 'GridStateChanges', 'InvalidInputError',
    'LookaheadStrategy', 'Metric', 'Mode', 'ModelFormatError', 'Nudge', 'Omega',
    'RecoveryEvent', 'RecoveryStrategy', 'Region', 'SafetyModel', 'SelfStabError',
    'SignStateChanges', 'Stabilizer', 'StabilizerConfig', 'StateChanges', 'VisitedStates',
    'make_strategy', 'region_from_dict', 'state_changes_from_dict', 'strategies_for',
    'strategy_problem',
]
