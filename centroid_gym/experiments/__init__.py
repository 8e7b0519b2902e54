"""Everything that defines, runs and reports an experiment, in one package.

* :mod:`~centroid_gym.experiments.scenarios`: the transfer scenarios (data) and the
  models made from them;
* :mod:`~centroid_gym.experiments.scenario_file`: scenarios as TOML files, read, checked
  and written;
* :mod:`~centroid_gym.experiments.methods`: the registry of methods, the one place a
  new baseline is added;
* :mod:`~centroid_gym.experiments.run`: one seed of a scenario, or one JSON job;
* :mod:`~centroid_gym.experiments.sweep`: the runner of independent jobs (serial or Ray);
* :mod:`~centroid_gym.experiments.report`: summaries, tables, figures, results files.

Imports flow one way: scenarios <- methods <- scenario_file <- run <- report, and sweep
stands alone. The
library below (``centroid_gym.*``) never imports this package. Every public name of the
modules is importable from here; a module loads when one of its names is first used.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "scenarios": (
        "DYNAMICS_SHIFT",
        "MINIGRID_WRAPPER",
        "SCENARIOS",
        "SLIP_SCENARIOS",
        "SLIP_SWEEP",
        "EnvConfig",
        "Scenario",
        "SourceModel",
        "dataset_expert",
        "expert_demonstrations",
        "expert_support",
        "get_scenario",
        "load_expert_dataset",
        "make_env",
        "source_model",
        "target_model",
    ),
    "methods": ("METHODS", "NEEDS", "Diagnostic", "FittedReward", "Method", "RunContext", "get_method"),
    "run": (
        "RESULT_FIELDS",
        "MethodResult",
        "PriorReference",
        "ScenarioRun",
        "apply_references",
        "expert_panel_inputs",
        "prior_reference",
        "job_scenario",
        "run_from_job",
        "run_job",
        "run_scenario",
        "scenario_methods",
    ),
    "sweep": (
        "BACKENDS",
        "JobResult",
        "add_sweep_arguments",
        "import_ray",
        "job_key",
        "ray_map",
        "run_sweep",
        "sweep_options",
    ),
    "scenario_file": (
        "FIELDS",
        "ScenarioFileError",
        "check_scenario_envs",
        "dump_scenario",
        "load_scenario",
        "scenario_from_dict",
        "scenario_from_toml",
        "scenario_to_dict",
        "scenario_to_toml",
    ),
    "report": (
        "DATASET_FOOTNOTE",
        "NO_TRUE_REWARD",
        "fmt_number",
        "markdown_table",
        "plot_run",
        "save_figure",
        "summarize",
        "write_json",
        "write_text",
    ),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
