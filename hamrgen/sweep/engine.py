"""`hamrgen sweep`: the grid's trials on Dask, each committed to the database as it finishes.

The driver (this process) checks everything it can before any work: the grid, the output
folder, the database (another hamrgen version or robot description is refused), the Dask
scheduler (a local cluster by default, or ``scheduler``). Then, once per robot, its design
(given, kept in ``OUT/designs/``, a build folder's, or designed now and kept), scattered to
every worker; then the trials not yet in the database, one Dask task each, and last the
paper's open-loop baselines of the best closed-loop trial per robot, gait and frequency.

Only the driver writes the database. A worker that dies takes its trial with it; the
scheduler reruns the trial elsewhere up to :data:`MAX_RETRIES` times (Dask's
``allowed-failures``), then it is recorded ``lost`` and a re-run tries it again.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import dask
from distributed import Client, KilledWorker, LocalCluster, as_completed

from hamrgen.atomic import check_folder, check_writable
from hamrgen.codegen.render import design_hash
from hamrgen.design.artifact import robot_hash
from hamrgen.design.pipeline import Design
from hamrgen.robot.load import Robot, embedded_text, parse
from hamrgen.robot.load import load as load_robot
from hamrgen.robot.variants import apply, manufacturing_spread
from hamrgen.sweep.db import FINISHED, Outcome, SweepDB, check_compatible, rows
from hamrgen.sweep.grid import Grid, SweepError, Trial
from hamrgen.sweep.optimise import OBJECTIVES, Search, best_grid_trials, run_searches
from hamrgen.sweep.trial import run_baselines, run_trial
from hamrgen.workspace import design_for_run, load_design, save_design

Say = Callable[[str], None]
#: a trial whose worker died is rerun this many times before it is recorded 'lost'
MAX_RETRIES = 2
CONNECT_TIMEOUT_S = 5.0


def default_robots() -> list[Robot]:
    """The paper explored two robots: the embedded ``hamr`` and the same robot with the
    manufacturing spread of tests/data/hamr_variant.toml (:func:`manufacturing_spread`)."""
    spread = parse(apply(embedded_text("hamr"), manufacturing_spread()),
                   "<hamr with the manufacturing spread (robot/variants.py)>")
    return [load_robot(None), spread]


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: where its results are and what happened to its trials."""

    db: Path
    out: Path
    trials: int                        # the grid's closed-loop trials
    ran: int                           # trials (and baselines) run by this call
    skipped: int                       # already in the database
    by_status: dict[str, int] = field(default_factory=dict)   # closed-loop trials, whole DB
    not_bit_exact: int = 0             # ok trials whose firmware differed from its twin
    baselines: int = 0                 # open-loop baseline rows in the database
    wall_s: float = 0.0
    report: Path | None = None
    searched: int = 0                  # trials of the optimiser's searches in the database


@dataclass
class _Dask:
    client: Client
    cluster: LocalCluster | None

    @property
    def dashboard(self) -> str | None:
        """The dashboard's address; None when it is not served (Dask serves it only with
        bokeh installed, the ``[cluster]`` extra)."""
        if importlib.util.find_spec("bokeh") is None:
            return None
        try:
            return self.client.dashboard_link
        except Exception:   # noqa: BLE001 - a scheduler without one
            return None

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def connect(scheduler: str | None, workers: int) -> _Dask:
    """A client of the Dask scheduler at ``scheduler``, or of a new local cluster of
    ``workers`` single-threaded worker processes."""
    if scheduler:
        try:
            return _Dask(Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s"), None)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"scheduler {scheduler}: cannot reach a Dask scheduler there "
                             f"({str(exc).splitlines()[0][:120]}); start one with `dask "
                             "scheduler` (docs/sweep.md) or leave the scheduler out for a "
                             "local cluster") from None
    if workers < 1:
        raise SweepError(f"workers = {workers}: give at least 1 worker")
    # the scheduler runs in this process: its allowed-failures bounds a dead worker's retries
    with dask.config.set({"distributed.scheduler.allowed-failures": MAX_RETRIES}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
    return _Dask(Client(cluster), cluster)


def design_of(robot: Robot, given: Sequence[Design], kept: Path, say: Say) -> Design:
    """``robot``'s design: one of ``given`` made for this very description, else the one
    kept at ``kept`` by an earlier sweep, else a build folder's or designed now
    (:func:`~hamrgen.workspace.design_for_run`), then kept at ``kept`` for the next run."""
    for des in given:
        if des.robot.text == robot.text:
            return des
    if kept.is_file():
        des = load_design(kept)
        if des.robot.text == robot.text:
            say(f"sweep: {robot.name}: the design kept in {kept}")
            return des
    des, _ = design_for_run(robot, say)
    save_design(des, kept)
    return des


def _status_line(done: int, total: int, t0: float, counts: dict[str, int],
                 label: str = "trials") -> str:
    rate = done / max(time.perf_counter() - t0, 1e-9) * 60.0
    eta = (total - done) / rate * 60.0 if rate > 0 else math.inf
    extra = ", ".join(f"{n} {k}" for k, n in sorted(counts.items()) if k != "ok" and n)
    eta_txt = "?" if not math.isfinite(eta) else f"{eta / 60:.1f} min"
    return (f"sweep: {done}/{total} {label}{f' ({extra})' if extra else ''}, "
            f"{rate:.1f} {label}/min, ETA {eta_txt}")


def _gather(dsk: _Dask, futures: dict, db: SweepDB, say: Say, label: str) -> dict[str, int]:
    """Record each future's outcome(s) as it finishes; counts by status."""
    counts: dict[str, int] = {}
    t0 = time.perf_counter()
    total = len(futures)
    for i, fut in enumerate(as_completed(list(futures)), 1):
        trials = futures[fut]
        try:
            got = fut.result()
            outs = got if isinstance(got, list) else [got]
        except KilledWorker:
            outs = [Outcome(t, "lost", f"its worker died {MAX_RETRIES + 1} times running it "
                            "(out of memory? killed?); a re-run of the sweep tries it again")
                    for t in trials]
        except Exception as exc:   # noqa: BLE001 - the task, not the trial, failed
            outs = [Outcome(t, "failed", f"{type(exc).__name__}: {exc}") for t in trials]
        for out in outs:
            db.record(out)
            counts[out.status] = counts.get(out.status, 0) + 1
        fut.release()
        say(_status_line(i, total, t0, counts, label))
    return counts


def _trials(dsk: _Dask, shared: dict, todo: list[Trial], db: SweepDB, say: Say,
            label: str = "trials") -> None:
    """Run ``todo`` (one task each) and record them as they finish."""
    futures = {dsk.client.submit(run_trial, shared[t.robot], t, pure=False,
                                 key=f"trial-{t.key}"): [t] for t in todo}
    _gather(dsk, futures, db, say, label)


def _best_closed_loop(db_path: Path, grid: Grid) -> list[Trial]:
    """The fastest ok closed-loop trial per robot, gait and frequency of the grid (the
    trial the paper matches its sinusoids to)."""
    best: dict[tuple, dict] = {}
    for r in rows(db_path):
        if (r["mode"] != "closed-loop" or r["status"] != "ok" or r["origin"] != "grid"
                or r["robot"] not in grid.robots
                or r["gait"] not in grid.gaits or r["freq_Hz"] not in grid.freqs_Hz
                or r["seconds"] != grid.seconds):
            continue
        k = (r["robot"], r["gait"], r["freq_Hz"])
        if k not in best or r["v_mm_s"] > best[k]["v_mm_s"]:
            best[k] = r
    return [Trial(r["robot"], r["gait"], r["freq_Hz"], r["s1"],
                  r["s2"] if r["gait"] == "trot" else r["s3"], r["seed"], r["seconds"])
            for r in best.values()]


def sweep(grid: Grid, robots: Sequence[Robot], out: Path, db_path: Path | None = None,
          designs: Sequence[Design] = (), workers: int = 2, scheduler: str | None = None,
          force: bool = False, baselines: bool = True, say: Say | None = None,
          report: Callable[[Path, Path], Path] | None = None,
          optimise: str | None = None) -> SweepResult:
    """Run ``grid`` over ``robots`` (``grid.robots`` are their names) into ``out``: the
    database (``db_path``, default ``out/sweep.sqlite``), the designs kept in
    ``out/designs/``, and, through ``report(db, out)``, the report. ``optimise``
    (speed, cot, sigma): then search the shape space beyond the grid (optimise.py)."""
    say = say or (lambda s: None)
    if optimise is not None and optimise not in OBJECTIVES:
        raise SweepError(f"optimise = {optimise!r}: choose {', '.join(OBJECTIVES)}")
    t_start = time.perf_counter()
    grid = grid.checked()
    by_name = {r.name: r for r in robots}
    if sorted(by_name) != sorted(grid.robots):
        raise SweepError(f"robots {', '.join(by_name)} do not match the grid's "
                         f"{', '.join(grid.robots)}")
    out = Path(out)
    db_path = Path(db_path) if db_path is not None else out / "sweep.sqlite"
    check_folder(out)
    check_writable(db_path)
    if not force:   # before the designs' minutes: the robot descriptions and the version
        check_compatible(db_path, {r.name: (robot_hash(r.text), None) for r in robots})
    dsk = connect(scheduler, workers)
    try:
        info = dsk.client.scheduler_info()
        say(f"sweep: Dask scheduler {dsk.client.scheduler.address}, "
            f"{len(info.get('workers', {}))} worker(s); dashboard "
            f"{dsk.dashboard or 'not served (install bokeh, the [cluster] extra, for it)'}")
        des = {r.name: design_of(r, designs, out / "designs" / f"{r.name}.json", say)
               for r in robots}
        hashes = {n: (robot_hash(d.robot.text), design_hash(d)) for n, d in des.items()}
        db = SweepDB(db_path, hashes, force)
        try:
            done = db.finished()
            todo = [t for t in grid.trials() if t.key not in done]
            skipped = len(grid.trials()) - len(todo)
            say(f"sweep: {len(grid.trials())} trials, {skipped} already in {db_path}, "
                f"{len(todo)} to run on {workers if scheduler is None else 'the cluster'}")
            shared = {n: dsk.client.scatter(d, broadcast=True, hash=False) for n, d in des.items()}
            _trials(dsk, shared, todo, db, say)
            ran = len(todo)
            if baselines:
                finished = db.finished()
                best = [b for b in _best_closed_loop(db_path, grid)
                        if replace(b, mode="open-loop decoupled").key not in finished]
                if best:
                    say(f"sweep: open-loop baselines of the best trial at {len(best)} "
                        "robot / gait / frequency point(s)")
                    futures = {dsk.client.submit(run_baselines, shared[b.robot], b, pure=False,
                                                 key=f"baselines-{b.key}"):
                               [replace(b, mode=m) for m in ("open-loop coupled", "open-loop decoupled")]
                               for b in best}
                    _gather(dsk, futures, db, say, "baseline sets")
                    ran += 2 * len(best)
            if optimise is not None:
                ran += _optimise(dsk, shared, db, db_path, grid, optimise, say)
        finally:
            db.close()
    finally:
        dsk.close()
    all_rows = rows(db_path)
    n_opt = sum(1 for r in all_rows if r["origin"] != "grid")
    keys = {t.key for t in grid.trials()}
    mine = [r for r in all_rows if r["key"] in keys]
    by_status: dict[str, int] = {}
    for r in mine:
        by_status[r["status"]] = by_status.get(r["status"], 0) + 1
    not_exact = sum(1 for r in mine if r["status"] == "ok" and not r["bit_exact"])
    n_base = sum(1 for r in all_rows if r["mode"] != "closed-loop" and r["status"] in FINISHED)
    rep = report(db_path, out) if report is not None else None
    return SweepResult(db_path, out, len(keys), ran, skipped, by_status, not_exact, n_base,
                       time.perf_counter() - t_start, rep, n_opt)


def _optimise(dsk: _Dask, shared: dict, db: SweepDB, db_path: Path, grid: Grid, objective: str,
              say: Say) -> int:
    """The searches beyond the grid, one per robot, gait and frequency; trials run."""
    searches = [Search(t, objective) for t in best_grid_trials(rows(db_path), grid, objective)]
    ran = [0]

    def run_batch(trials: list[Trial]) -> None:
        done = db.finished()
        todo = list({t.key: t for t in trials if t.key not in done}.values())
        ran[0] += len(todo)
        _trials(dsk, shared, todo, db, say, "candidates")

    run_searches(searches, run_batch, lambda: {r["key"]: r for r in rows(db_path)}, say)
    return ran[0]


__all__ = ["sweep", "SweepResult", "default_robots", "connect", "design_of", "MAX_RETRIES"]
