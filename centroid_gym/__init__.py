"""centroid-gym: reward centroids for inverse reinforcement learning and transfer.

Record an expert in a tabular Gymnasium environment, turn its demonstrations into the
centroid of the feasible reward set, and plan or train (tabular or Stable-Baselines3
agents) with that reward in a changed environment.
"""

from importlib.metadata import PackageNotFoundError, version

# Reward centroids, the reward wrapper and agents (agents, centroids, wrappers).
from centroid_gym.agents import EpisodeReturns, QLearning, evaluate_returns, sb3_policy_table, train_sb3

# Expert demonstrations (behavior, data, recording, states): experts, datasets, recording.
from centroid_gym.behavior import expert_policy
from centroid_gym.centroids import (
    Centroid,
    estimate_centroid,
    exact_centroid,
    sample_bound,
    transfer,
    visit_probability,
)
from centroid_gym.counts import Counts
from centroid_gym.data import DatasetError, Demonstrations
from centroid_gym.distributed import collect_counts, collect_shards

# Transfer metrics (evaluation): suboptimality, expected suboptimality, L1, violation.
from centroid_gym.evaluation import (
    Estimate,
    PriorCriterion,
    constraint_violation,
    control_variate_mean,
    expected_cost,
    expected_suboptimality,
    normalized_regret,
    normalized_suboptimality,
    occupancy_l1,
    optimal_values,
    policy_value,
    prior_criterion,
    prior_suboptimality,
)
from centroid_gym.experiments.sweep import JobResult, run_sweep

# Feasible-set sampling (feasible): random rewards of the expert's feasible set.
from centroid_gym.feasible import feasible_reward_mean, sample_feasible_rewards, sample_hypercube_rewards

# Foundation: the model and the planners.
from centroid_gym.learned import (
    LearnedCentroid,
    LearnedCentroidReward,
    ObservationDataset,
    collect_observations,
    termination_penalty,
)
from centroid_gym.lp import constrained_plan, flow_constraints, policy_from_occupancy
from centroid_gym.mdp import TabularMDP, TabularModel
from centroid_gym.model_estimation import (
    EmpiricalModel,
    Transitions,
    estimate_model,
    transitions_from_demonstrations,
)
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
from centroid_gym.recording import ExpertRecorder, collect, sample_demonstrations
from centroid_gym.states import state_mapper
from centroid_gym.wrappers import CentroidReward

try:
    __version__ = version("centroid-gym")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

__all__ = [
    "Centroid",
    "CentroidReward",
    "ConvergenceWarning",
    "Counts",
    "DatasetError",
    "Demonstrations",
    "EmpiricalModel",
    "EpisodeReturns",
    "Estimate",
    "ExpertRecorder",
    "JobResult",
    "LearnedCentroid",
    "LearnedCentroidReward",
    "ObservationDataset",
    "PriorCriterion",
    "QLearning",
    "TabularMDP",
    "TabularModel",
    "Transitions",
    "__version__",
    "boltzmann_policy",
    "collect",
    "collect_counts",
    "collect_observations",
    "collect_shards",
    "constrained_plan",
    "constraint_violation",
    "control_variate_mean",
    "estimate_centroid",
    "estimate_model",
    "evaluate_returns",
    "exact_centroid",
    "expected_cost",
    "expected_suboptimality",
    "expert_policy",
    "feasible_reward_mean",
    "flow_constraints",
    "greedy_policy",
    "normalized_regret",
    "normalized_suboptimality",
    "occupancy",
    "occupancy_l1",
    "optimal_values",
    "plan",
    "policy_evaluation",
    "policy_from_occupancy",
    "policy_transitions",
    "policy_value",
    "prior_criterion",
    "prior_suboptimality",
    "run_sweep",
    "sample_bound",
    "sample_demonstrations",
    "sample_feasible_rewards",
    "sample_hypercube_rewards",
    "sb3_policy_table",
    "soft_value_iteration",
    "state_mapper",
    "support",
    "termination_penalty",
    "train_sb3",
    "transfer",
    "transitions_from_demonstrations",
    "value_iteration",
    "visit_probability",
]

# The environment suite registers its ids (namespace ``centroid_gym/``) when imported, so
# ``import centroid_gym`` alone makes ``gym.make("centroid_gym/GridWorld-v0")`` work. Last:
# centroid_envs imports the names above.
import centroid_envs  # noqa: F401
