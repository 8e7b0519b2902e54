"""Deprecated: moved to :mod:`centroid_gym.experiments.sweep` (this alias goes in the next
release; ``centroid_gym.run_sweep`` and ``centroid_gym.JobResult`` stay)."""

import warnings

from centroid_gym.experiments.sweep import (
    BACKENDS,
    JobResult,
    add_sweep_arguments,
    import_ray,
    job_key,
    ray_map,
    run_sweep,
    sweep_options,
)

__all__ = ["BACKENDS", "JobResult", "add_sweep_arguments", "import_ray", "job_key", "ray_map", "run_sweep",
           "sweep_options"]

warnings.warn(
    "centroid_gym.sweep is deprecated and will be removed in the next release: import from "
    "centroid_gym.experiments.sweep (or use centroid_gym.run_sweep)",
    DeprecationWarning,
    stacklevel=2,
)
