"""`hamrgen sweep --optimise speed|cot|sigma`: beyond the grid, a search of the continuous shape
space (S1, S2 | S3) per robot, gait and stride frequency, seeded by the grid's best trial.

The search is a small elitist evolution strategy (mu + lambda, a step-size rule), written here
rather than taken from Optuna (not installed; a new dependency for ~60 lines) or CMA-ES (its
covariance adaptation needs more evaluations than a 2-D search with a handful of generations
gives it). Why this one: each generation is one batch of independent trials, so the whole
batch of every (robot, gait, frequency) search goes to Dask at once and both workers (or a
cluster's hundreds) stay busy, which a sequential optimiser (Nelder-Mead, Bayesian
optimisation one point at a time) would not; and it is deterministic given the trials'
results (its random draws are seeded by the search's name), so a re-run of the same command
regenerates the same candidates, finds them in the database and resumes.

Every candidate is an ordinary trial (the same firmware generation, twin check and database
row), its ``origin`` naming the search; candidates are rounded to 0.1 % so their keys repeat.
An infeasible or failed candidate scores -inf.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from hamrgen.sweep.grid import Grid, SweepError, Trial

OBJECTIVES = ("speed", "cot", "sigma")
#: GaitSpec's own ranges (design/references.py, ``validated``)
BOUNDS = {"s1": (10.0, 90.0), "trot": (-100.0, 100.0), "pronk": (15.0, 85.0)}
#: the first generation's step: half Table 1's grid spacing
STEP0 = {"s1": 5.0, "trot": 12.5, "pronk": 7.5}
GENERATIONS = 4
OFFSPRING = 6
PARENTS = 2


def score(row: dict | None, objective: str) -> float:
    """Higher is better: v (speed); sigma of a forward gait (sigma); epsilon = 1 / COT of a
    forward gait with positive power (cot). -inf for a trial that is not ok."""
    if row is None or row["status"] != "ok":
        return -math.inf
    if objective == "speed":
        return float(row["v_mm_s"])
    forward = row["v_mm_s"] > 0
    if objective == "sigma":
        return float(row["sigma"]) if forward else -math.inf
    return float(row["epsilon"]) if forward and row["epsilon"] > 0 else -math.inf


@dataclass(frozen=True)
class Search:
    """One search: the best grid trial it starts from and its objective."""

    start: Trial
    objective: str

    @property
    def name(self) -> str:
        return f"optimise-{self.objective}"

    def rng(self, generation: int) -> np.random.Generator:
        tag = f"{self.start.robot}/{self.start.gait}/{self.start.freq_Hz:g}/{self.objective}/{generation}"
        return np.random.default_rng(int(hashlib.sha256(tag.encode()).hexdigest()[:12], 16))

    def candidates(self, parents: list[tuple[float, float]], step: tuple[float, float],
                   generation: int) -> list[Trial]:
        g = self.start.gait
        rng = self.rng(generation)
        out = []
        for k in range(OFFSPRING):
            s1, sh = parents[k % len(parents)]
            z = rng.standard_normal(2)
            c1 = float(np.clip(round(s1 + step[0] * z[0], 1), *BOUNDS["s1"]))
            c2 = float(np.clip(round(sh + step[1] * z[1], 1), *BOUNDS[g]))
            out.append(replace(self.start, s1=c1, shape=c2, origin=self.name))
        return out


def best_grid_trials(rows: list[dict], grid: Grid, objective: str) -> list[Trial]:
    """The grid's best trial by ``objective`` per robot, gait and frequency (the searches'
    starts); a point with no ok trial is not searched."""
    best: dict[tuple, tuple[float, dict]] = {}
    for r in rows:
        if (r["mode"] != "closed-loop" or r["origin"] != "grid" or r["robot"] not in grid.robots
                or r["gait"] not in grid.gaits or r["freq_Hz"] not in grid.freqs_Hz
                or r["seconds"] != grid.seconds):
            continue
        k = (r["robot"], r["gait"], r["freq_Hz"])
        s = score(r, objective)
        if math.isfinite(s) and (k not in best or s > best[k][0]):
            best[k] = (s, r)
    return [Trial(r["robot"], r["gait"], r["freq_Hz"], r["s1"],
                  r["s2"] if r["gait"] == "trot" else r["s3"], r["seed"], r["seconds"])
            for _, r in best.values()]


def run_searches(searches: list[Search], run_batch: Callable[[list[Trial]], None],
                 lookup: Callable[[], dict[str, dict]], say: Callable[[str], None]) -> None:
    """Every search's generations, one batch per generation over all searches:
    ``run_batch(trials)`` runs (and records) those not yet in the database, ``lookup()``
    maps keys to database rows."""
    if not searches:
        raise SweepError("optimise: no grid point with an ok trial to start from; run the "
                         "grid first")
    state = {s: ([(s.start.s1, s.start.shape)],
                 (STEP0["s1"], STEP0[s.start.gait]),
                 score(lookup().get(s.start.key), s.objective)) for s in searches}
    for gen in range(GENERATIONS):
        batch = {s: s.candidates(state[s][0], state[s][1], gen) for s in searches}
        say(f"sweep: optimise generation {gen + 1}/{GENERATIONS}, "
            f"{sum(len(c) for c in batch.values())} candidates")
        run_batch([t for c in batch.values() for t in c])
        found = lookup()
        for s, cands in batch.items():
            parents, step, best = state[s]
            scored = sorted(((score(found.get(t.key), s.objective), t) for t in cands),
                            key=lambda st: -st[0])
            improved = scored[0][0] > best
            # the 1/5th rule in its simplest form: widen on success, narrow on failure
            grow = 1.5 if improved else 0.6
            keep = [(t.s1, t.shape) for sc, t in scored[:PARENTS] if math.isfinite(sc)]
            state[s] = (keep if improved and keep else parents,
                        (step[0] * grow, step[1] * grow), max(best, scored[0][0]))


__all__ = ["OBJECTIVES", "Search", "score", "best_grid_trials", "run_searches", "GENERATIONS",
           "OFFSPRING"]
