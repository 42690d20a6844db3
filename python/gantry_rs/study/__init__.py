"""The paper's study: its four algorithms (and, on request, the DE and
CMA-ES yardsticks), several seeds, equal budgets.

Its parts: :mod:`.spec` (what runs, budgets, starts), :mod:`.execution`
(running and caching), :mod:`.statistics`, :mod:`.interrupt` (Ctrl-C).

A study is a set of independent (algorithm, seed) runs. Each run tunes the
gantry on eq. 29's fitness with

- the same evaluation budget for every algorithm, ``population x
  (iterations + 1)`` evaluations (6 030 with the paper's 200 iterations and
  30 agents), met exactly; the run is given only the budget, so each
  algorithm's own schedule (GWO's ``a``, IWO's sigma) ends where the budget
  ends, by the Rust core's one rule;
- the same initial population for every algorithm within a seed
  (:func:`initial_population`; IWO starts from its first 10 rows, CMA-ES
  from its first lambda, whose best mu set its initial mean).

Runs execute in-process (``scheduler="inline"``), on a pool of worker
processes on this machine (:class:`LocalPool`, the default) or as tasks on an
existing Dask cluster (its scheduler's address). Each finished
run is written to ``<out>/runs/<algorithm>-seed<seed>.json`` as it arrives; a
rerun with the same settings skips the runs already there.
"""

from .execution import (
    PROGRESS_TOPIC,
    LocalPool,
    Pending,
    RunResult,
    StudyOutcome,
    local_pool,
    run_study,
    run_task,
)
from .interrupt import _sigint_deferred, sigint_is_ours
from .spec import ALGORITHMS, PAPER_ALGORITHMS, StudySpec, initial_population, task_key
from .statistics import friedman, pairwise_ranksums, summary_statistics

__all__ = [
    "ALGORITHMS",
    "PAPER_ALGORITHMS",
    "PROGRESS_TOPIC",
    "StudySpec",
    "StudyOutcome",
    "RunResult",
    "initial_population",
    "task_key",
    "run_task",
    "run_study",
    "summary_statistics",
    "pairwise_ranksums",
    "friedman",
    "local_pool",
    "LocalPool",
    "Pending",
    "sigint_is_ours",
    "_sigint_deferred",
]
