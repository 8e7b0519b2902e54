"""Deprecated: moved to :mod:`centroid_gym.experiments` (this alias goes in the next release).

The scenarios are :mod:`centroid_gym.experiments.scenarios`, the methods' registry
:mod:`centroid_gym.experiments.methods`, running them :mod:`centroid_gym.experiments.run`,
and the tables and figures :mod:`centroid_gym.experiments.report`; every name below is
importable from :mod:`centroid_gym.experiments` too.
"""

import warnings

from centroid_gym.experiments.methods import METHODS
from centroid_gym.experiments.report import markdown_table, plot_run, summarize
from centroid_gym.experiments.run import (
    MethodResult,
    PriorReference,
    ScenarioRun,
    apply_references,
    expert_panel_inputs,
    prior_reference,
    run_from_job,
    run_job,
    run_scenario,
)
from centroid_gym.experiments.scenarios import (
    SCENARIOS,
    SLIP_SCENARIOS,
    SLIP_SWEEP,
    EnvConfig,
    Scenario,
    get_scenario,
    make_env,
)

__all__ = [
    "METHODS",
    "SCENARIOS",
    "SLIP_SCENARIOS",
    "SLIP_SWEEP",
    "EnvConfig",
    "MethodResult",
    "PriorReference",
    "Scenario",
    "ScenarioRun",
    "apply_references",
    "expert_panel_inputs",
    "get_scenario",
    "make_env",
    "markdown_table",
    "plot_run",
    "prior_reference",
    "run_from_job",
    "run_job",
    "run_scenario",
    "summarize",
]

warnings.warn(
    "centroid_gym.scenarios is deprecated and will be removed in the next release: import from "
    "centroid_gym.experiments",
    DeprecationWarning,
    stacklevel=2,
)
