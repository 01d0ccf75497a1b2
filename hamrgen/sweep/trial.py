"""One trial on a worker: a whole-robot run (:func:`hamrgen.whole.run.run`) made into an
:class:`~hamrgen.sweep.db.Outcome`.

A trial never raises: an infeasible reference (it leaves 95 % of the hard stop), an unstable
run or any other failure comes back as its status and error, so one bad grid point does not
stop the sweep. The reference and its firmware are made from the shared design for the
trial's shape (``run``'s one-reference copy of the design: feed-forward optimised, core
generated and compiled), never patched; each trial compiles into a temporary folder that is
removed after it (a cached folder per trial would grow the cache by ~1.3 MB a trial).
"""

from __future__ import annotations

import os
import socket
import tempfile
import time
import traceback
from dataclasses import replace
from pathlib import Path

from hamrgen.design.pipeline import Design
from hamrgen.design.references import GaitSpec, build_reference
from hamrgen.errors import DesignError, UserError
from hamrgen.sweep.db import Outcome
from hamrgen.sweep.grid import MODES, Trial
from hamrgen.whole.run import RunSpec, run


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


#: reference checks made in this worker: (robot text, gait, S1, S2, S3) -> reason or None
_CHECKED: dict[tuple, str | None] = {}


def infeasible(des: Design, gait: str, s1: float, s2: float, s3: float) -> str | None:
    """Why the reference of this shape cannot be driven on ``des``'s robot (it leaves 95 %
    of the hard stop: :func:`~hamrgen.design.references.build_reference`), or None."""
    # the reference's actuator range does not depend on the frequency (only its velocity
    # does), so one check per shape and robot
    key = (des.robot.text, gait, s1, s2, s3)
    if key not in _CHECKED:
        try:
            build_reference(des.robot, GaitSpec(gait, 10.0, s1, s2, s3))
            _CHECKED[key] = None
        except DesignError as exc:
            shape = f"S2 {s2:g}" if gait == "trot" else f"S3 {s3:g}"
            _CHECKED[key] = str(exc).replace(f"{gait}-10Hz", f"{gait} S1 {s1:g} {shape}")
    return _CHECKED[key]


def run_spec(trial: Trial) -> RunSpec:
    return RunSpec(trial.gait, trial.freq_Hz, trial.s1, trial.s2, trial.s3, trial.open_loop,
                   trial.seconds, trial.seed)


def summary(metrics: dict) -> dict:
    """The database's metric columns of a run's RUN.json metrics."""
    loc = metrics["locomotion"]
    return {"v_mm_s": loc["v_mm_per_s"], "nu": loc["nu"], "sigma": loc["sigma"],
            "epsilon": loc["epsilon"], "cot": loc["cot"], "e_est_max": metrics["E_est_max"],
            "e_cont_max": metrics.get("E_cont_max"), "gated_ticks": metrics["gated_ticks"],
            "ticks": metrics["ticks"], "bit_exact": int(bool(metrics["bit_exact"])),
            "mismatched_ticks": metrics["mismatched_ticks"]}


def _outcome(trial: Trial, t0: float, status: str, error: str | None = None,
             metrics: dict | None = None) -> Outcome:
    doc = None if metrics is None else {k: v for k, v in metrics.items() if k != "paper_ranges"}
    return Outcome(trial, status, error, None if metrics is None else summary(metrics), doc,
                   time.perf_counter() - t0, worker_name())


def run_trial(des: Design, trial: Trial) -> Outcome:
    """Run ``trial`` with ``des``'s firmware (the design of ``trial.robot``)."""
    t0 = time.perf_counter()
    rs = des.reference_set
    reason = infeasible(des, trial.gait, trial.s1, rs.s2 if trial.s2 is None else trial.s2,
                        rs.s3 if trial.s3 is None else trial.s3)
    if reason is not None:
        return _outcome(trial, t0, "infeasible", reason)
    try:
        with tempfile.TemporaryDirectory(prefix="hamrgen-trial.") as tmp:
            res = run(des, run_spec(trial), cache=Path(tmp))
    except (UserError, ArithmeticError, ValueError, RuntimeError) as exc:
        # UnstableError (a hard-stop hold, a diverged body) and bad parameters are the
        # trial's result, not the sweep's end
        return _outcome(trial, t0, "failed", f"{type(exc).__name__}: {str(exc).splitlines()[0]}")
    except Exception as exc:   # noqa: BLE001 - recorded with its place, the sweep goes on
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return _outcome(trial, t0, "failed", f"{type(exc).__name__}: {exc} "
                        f"({Path(where.filename).name}:{where.lineno})")
    return _outcome(trial, t0, "ok", None, res.metrics)


def run_baselines(des: Design, best: Trial) -> list[Outcome]:
    """The paper's open-loop baselines of closed-loop trial ``best``: its run again (the run
    is deterministic: the same trajectory the database's row came from), then the coupled
    and the decoupled sinusoids RMS-matched to its drive (:func:`~hamrgen.whole.run.matched_sinusoids`)."""
    outs = []
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hamrgen-trial.") as tmp:
        try:
            closed = run(des, run_spec(best), cache=Path(tmp)).trajectory
        except Exception as exc:   # noqa: BLE001
            return [_outcome(replace(best, mode=m), t_start, "failed",
                             f"the closed-loop run to match: {type(exc).__name__}: {exc}")
                    for m in MODES[1:]]
        for mode in MODES[1:]:
            t0 = time.perf_counter()
            trial = replace(best, mode=mode)
            try:
                res = run(des, run_spec(trial), closed=closed, cache=Path(tmp))
            except Exception as exc:   # noqa: BLE001 - an unstable baseline is its result
                outs.append(_outcome(trial, t0, "failed", f"{type(exc).__name__}: "
                                     f"{str(exc).splitlines()[0]}"))
                continue
            outs.append(_outcome(trial, t0, "ok", None, res.metrics))
    return outs


__all__ = ["run_trial", "run_baselines", "run_spec", "infeasible", "summary", "worker_name"]
