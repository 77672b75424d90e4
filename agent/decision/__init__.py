"""The decision module (seed §4): state features, the four actions, Q-table, SARSA, reward, strategies.

Reads only `agent.fireview.FireView`, so the live kernel world and sim_lite mean the same thing by a state.
"""

from agent.decision.actions import ACTIONS, action_index, choose_target
from agent.decision.features import (
    FEATURE_DEFINITION,
    NUM_ACTIONS,
    NUM_STATES,
    FeatureBins,
    Features,
    compute_features,
    state_features,
    state_index,
)
from agent.decision.policy import QPolicy
from agent.decision.qtable import EpsilonSchedule, QTable, QTableError
from agent.decision.reward import RewardParts, step_reward
from agent.decision.rules import extinguish_water, in_range, needs_refill, refill_complete, refill_threshold
from agent.decision.sarsa import Sarsa
from agent.decision.strategies import STRATEGY_NAMES, Strategy, make_strategy

__all__ = [
    "ACTIONS",
    "FEATURE_DEFINITION",
    "NUM_ACTIONS",
    "NUM_STATES",
    "STRATEGY_NAMES",
    "EpsilonSchedule",
    "FeatureBins",
    "Features",
    "QPolicy",
    "QTable",
    "QTableError",
    "RewardParts",
    "Sarsa",
    "Strategy",
    "action_index",
    "choose_target",
    "compute_features",
    "extinguish_water",
    "in_range",
    "make_strategy",
    "needs_refill",
    "refill_complete",
    "refill_threshold",
    "state_features",
    "state_index",
    "step_reward",
]
