"""The experiment pipeline: the paper's tables and figures from specs (docs/experiments.md).

The layer above agents, training and evaluation (nothing below imports it):

- :mod:`.spec`: YAML specs (``python/cdhssrl/configs/experiments``), validation, expansion
  into runs (:class:`RunPlan`: one training and its evaluations) and table cells.
- :mod:`.store`: run folders named by the hash of the resolved config and the code
  version, manifests, locks, completeness checks.
- :mod:`.worker`: one run in its own process (train with resume, then evaluate).
- :mod:`.executor`: the local executor (worker processes, resume, retries, progress).
- :mod:`.report`: Markdown / CSV / LaTeX tables and PNG / PDF figures over seeds.
"""

from __future__ import annotations

from .executor import SweepResult, plan_runs, run_experiments
from .report import MixedVersions, RunIndex, build_report, write_report
from .spec import (CONDITION_KINDS, FIGURE_TYPES, METRICS, Cell, Condition, EvalPlan, ExperimentSpec, RunPlan,
                   cells, expand, list_specs, load_spec, merge_plans, spec_dir, stable_hash)
from .store import code_version, eval_complete, read_manifest, run_dir

__all__ = ["CONDITION_KINDS", "FIGURE_TYPES", "METRICS", "Cell", "Condition", "EvalPlan", "ExperimentSpec",
           "MixedVersions", "RunIndex", "RunPlan", "SweepResult", "build_report", "cells", "code_version",
           "eval_complete", "expand", "list_specs", "load_spec", "merge_plans", "plan_runs", "read_manifest",
           "run_dir", "run_experiments", "spec_dir", "stable_hash", "write_report"]
