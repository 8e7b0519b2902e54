"""centroid-gym: reward centroids for inverse reinforcement learning and transfer.

Record an expert in a tabular Gymnasium environment, turn its demonstrations into the
centroid of the feasible reward set, and plan or train (tabular or Stable-Baselines3
agents) with that reward in a changed environment.
"""

from importlib.metadata import PackageNotFoundError, version

# Foundation: the model and the planners.
from centroid_gym.lp import constrained_plan, flow_constraints, policy_from_occupancy
from centroid_gym.mdp import TabularMDP, TabularModel
from centroid_gym.planning import (
    ConvergenceWarning,
    boltzmann_policy,
    greedy_policy,
    occupancy,
    plan,
    policy_evaluation,
    policy_transitions,
    soft_value_iteration,
    support,
    value_iteration,
)

try:
    __version__ = version("centroid-gym")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

__all__ = [
    "ConvergenceWarning",
    "TabularMDP",
    "TabularModel",
    "__version__",
    "boltzmann_policy",
    "constrained_plan",
    "flow_constraints",
    "greedy_policy",
    "occupancy",
    "plan",
    "policy_evaluation",
    "policy_from_occupancy",
    "policy_transitions",
    "soft_value_iteration",
    "support",
    "value_iteration",
]
