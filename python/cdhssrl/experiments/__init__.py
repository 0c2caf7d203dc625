"""The experiment pipeline: the paper's tables and figures from specs (docs/experiments.md).

The layer above agents, training and evaluation (nothing below imports it):

- :mod:`.spec`: YAML specs (``python/cdhssrl/configs/experiments``), validation, expansion
  into runs (:class:`RunPlan`: one training and its evaluations) and table cells.
- :mod:`.store`: run folders named by the hash of the resolved config and the code
  version, manifests, locks, completeness checks.
- :mod:`.worker`: one run in its own process (train with resume, then evaluate).
- :mod:`.executor`: the local executor (worker processes, resume, retries, progress).
- :mod:`.report`: Markdown / CSV / LaTeX tables and PNG / PDF figures over seeds.
- :mod:`.reproduce`: every shipped spec at one preset and the whole report
  (``cdhssrl reproduce``), and the time estimate of a sweep (``--dry-run``).
"""

from __future__ import annotations

from .executor import SweepResult, plan_runs, run_experiments
from .report import SMOKE_LABEL, MixedVersions, RunIndex, build_report, table_status, write_report
from .reproduce import ReproduceResult, RunEstimate, estimate, reproduce
from .spec import (CONDITION_KINDS, FIGURE_TYPES, METRICS, Cell, Condition, EvalPlan, ExperimentSpec, RunPlan,
                   cells, expand, list_specs, load_spec, merge_plans, spec_dir, stable_hash)
from .store import code_version, eval_complete, read_manifest, run_dir

__all__ = ["CONDITION_KINDS", "FIGURE_TYPES", "METRICS", "SMOKE_LABEL", "Cell", "Condition", "EvalPlan",
           "ExperimentSpec", "MixedVersions", "ReproduceResult", "RunEstimate", "RunIndex", "RunPlan", "SweepResult",
           "build_report", "cells", "code_version", "estimate", "eval_complete", "expand", "list_specs", "load_spec",
           "merge_plans", "plan_runs", "read_manifest", "reproduce", "run_dir", "run_experiments", "spec_dir",
           "stable_hash", "table_status", "write_report"]
