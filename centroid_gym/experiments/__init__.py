"""Everything that defines, runs and reports an experiment, in one package.

* :mod:`~centroid_gym.experiments.scenarios`: the transfer scenarios (data) and the
  models made from them;
* :mod:`~centroid_gym.experiments.methods`: the registry of methods, the one place a
  new baseline is added;
* :mod:`~centroid_gym.experiments.run`: one seed of a scenario, or one JSON job;
* :mod:`~centroid_gym.experiments.sweep`: the runner of independent jobs (serial or Ray);
* :mod:`~centroid_gym.experiments.report`: summaries, tables, figures, results files.

Imports flow one way: scenarios <- methods <- run <- report, and sweep stands alone. The
library below (``centroid_gym.*``) never imports this package. Every public name of the
modules is importable from here; a module loads when one of its names is first used.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> the module of this package that defines it.
_EXPORTS = {
    "scenarios": (
        "SCENARIOS",
        "SLIP_SCENARIOS",
        "SLIP_SWEEP",
        "EnvConfig",
        "Scenario",
        "get_scenario",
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
        "run_from_job",
        "run_job",
        "run_scenario",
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
    "report": (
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
