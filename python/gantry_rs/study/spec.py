"""What a study runs: its controller laws, algorithms, seeds and budget, one
task per (law, algorithm, seed), each task's key, and the arithmetic that
gives every algorithm (and law) the same evaluation budget and start."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from .. import _core
from .._core import ConfigError
from ..config import SimConfig
from ..contours import CONTOUR_NAMES
from ..params import LAW_GAINS

ALGORITHMS = tuple(_core.ALGORITHMS)
#: The paper's four (the study's default); DE and CMA-ES are yardsticks.
PAPER_ALGORITHMS = tuple(_core.PAPER_ALGORITHMS)


#: Most seeds a study runs (the standard protocol is 30).
MAX_SEEDS = 1000


@dataclass(frozen=True)
class StudySpec:
    """What to run. ``budget`` defaults to ``population * (iterations + 1)``;
    every algorithm gets exactly that many evaluations, and its schedules
    (GWO's a, IWO's sigma) end where the budget ends."""

    algorithms: Tuple[str, ...] = PAPER_ALGORITHMS
    seeds: Tuple[int, ...] = (0,)
    iterations: int = 200
    population: int = 30
    contours: Tuple[str, ...] = tuple(CONTOUR_NAMES)
    config: SimConfig = field(default_factory=SimConfig)
    budget: Optional[int] = None
    #: Stop evaluations that can no longer change the search (exact: the
    #: same results; see ``tune``).
    early_abandoning: bool = True
    #: The controller laws tuned beside the config's own (docs/controllers.md);
    #: None: the config's alone. Each runs every algorithm and seed with the
    #: same budget (each seed's draw mapped onto the law's boxes); the report
    #: compares the config's law with the paper and every law with the others.
    controllers: Optional[Tuple[str, ...]] = None

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ConfigError(f"iterations: must be >= 1, got {self.iterations}")
        if self.population < 4:
            raise ConfigError(f"population: must be >= 4 (GWO's minimum), got {self.population}")
        if not self.seeds:
            raise ConfigError("seeds: need at least one seed")
        if len(self.seeds) > MAX_SEEDS:
            # 30 is the standard protocol; 1e8 seeds took 4 GB before the first run.
            raise ConfigError(f"seeds: at most {MAX_SEEDS}, got {len(self.seeds)}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"seeds: each at most once, got {list(self.seeds)[:20]}")
        if not self.algorithms:
            raise ConfigError("algorithms: need at least one")
        bad = [a for a in self.algorithms if a not in ALGORITHMS]
        if bad:
            raise ConfigError(f"algorithms: unknown {bad[0]!r}; valid: {', '.join(ALGORITHMS)}")
        twice = sorted({a for a in self.algorithms if self.algorithms.count(a) > 1})
        if twice:
            raise ConfigError(f"algorithms: {twice[0]!r} is listed twice")
        if self.controllers is not None:
            laws = self.controllers
            bad = [c for c in laws if c not in LAW_GAINS]
            if bad:
                raise ConfigError(
                    f"controllers: unknown law {bad[0]!r}; valid: {', '.join(LAW_GAINS)}"
                )
            twice = sorted({c for c in laws if laws.count(c) > 1})
            if twice:
                raise ConfigError(f"controllers: {twice[0]!r} is listed twice")

    @property
    def laws(self) -> Tuple[str, ...]:
        """The laws tuned, the config's first."""
        main = self.config.controller
        return (main,) + tuple(c for c in (self.controllers or ()) if c != main)

    @property
    def evaluations(self) -> int:
        return self.budget if self.budget is not None else self.population * (self.iterations + 1)

    def tasks(self) -> List[Dict[str, Any]]:
        """One JSON-serialisable task per (law, algorithm, seed): the
        config's law's first (a task of another law says its law)."""
        out = []
        for law in self.laws:
            main = law == self.config.controller
            cfg = (self.config if main else self.config.replace(controller=law)).to_toml()
            for seed in self.seeds:
                for a in self.algorithms:
                    t = {
                        "algorithm": a,
                        "seed": int(seed),
                        "population": self.population,
                        "budget": self.evaluations,
                        "contours": list(self.contours),
                        "config": cfg,
                        "early_abandoning": bool(self.early_abandoning),
                    }
                    if not main:
                        t["controller"] = law
                    t["key"] = task_key(t)
                    out.append(t)
        return out


def task_key(task: Dict[str, Any]) -> str:
    """A hash of everything that determines a run's result."""
    payload = {k: task[k] for k in sorted(task) if k != "key"}
    payload["version"] = _core.__version__
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def initial_population(seed: int, population: int, dim: int = 18) -> np.ndarray:
    """The common starting population of a seed: uniform in [0.1, 1.9]."""
    rng = np.random.default_rng([int(seed), 0x6A47])
    return rng.uniform(0.1, 1.9, size=(population, dim))
