"""The public Python API: the few functions and result types a script needs.

In the style of python-control: each step takes the previous step's result object and
returns a plain, frozen result::

    robot = load_robot()                      # the embedded 'hamr', or a TOML file
    ident = identify(robot)                   # calibration + N4SID per transmission
    des = design(ident, DesignOptions(k_p=2e11))  # hamrgen.design_robot
    fw = generate(des, "out/firmware").compile()
    val = validate(des, fw)                   # SIL: fixed vs float, twin check per tick
    res = build(robot, "build/hamr")          # all of the above, cached, with the report
    r = run(des, RunSpec("trot", 30.0))       # the whole robot, the firmware in charge
    s = run_sweep(Grid(gaits=("trot",), freqs_Hz=(30.0,)))  # trials on Dask, in SQLite

Errors a caller can cause are typed (``RobotError``, ``IdentificationError``,
``DesignError``, ``CodegenError``, all :class:`UserError`) and name the argument at fault.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

from hamrgen.stages import run as run_build
from hamrgen.codegen.firmware import Firmware, generate
from hamrgen.design.pipeline import Design, DesignOptions, ReferenceSet

from hamrgen.ident.identification import Identification, IdentOptions
from hamrgen.ident.identification import identify as identify_records
from hamrgen.ident.records import Records, records_from_files
from hamrgen.report.build import failed_metric_lines
from hamrgen.robot.load import Robot
from hamrgen.robot.load import load as load_robot
from hamrgen.sil.validation import REPLICAS, Validation
from hamrgen.sweep.engine import SweepResult, default_robots
from hamrgen.sweep.engine import sweep as sweep_grid
from hamrgen.sweep.grid import Grid
from hamrgen.sweep.report import sweep_report
from hamrgen.whole.run import RunResult, RunSpec
from hamrgen.whole.run import run as run_whole
from hamrgen.workspace import load_design, save_design, tuned_guarded_design
from hamrgen.sil.validation import validate as validate_core

Progress = Callable[[str], None]

__all__ = ["load_robot", "identify", "design", "design_robot", "generate", "validate", "build",
           "Robot", "Identification", "IdentOptions", "Design", "DesignOptions",
           "ReferenceSet", "Firmware", "Validation", "BuildResult", "Records", "run", "RunSpec",
           "RunResult", "load_design", "save_design", "run_sweep", "sweep_report", "Grid",
           "SweepResult", "default_robots"]


def identify(robot: Robot, options: IdentOptions = IdentOptions(),
             data: Sequence[str | Path] | Records | None = None,
             progress: Progress | None = None) -> Identification:
    """Calibrate and identify ``robot``: from recorded trajectory files ``data`` (a rest
    record and one or two excited records with ground truth), or, without ``data``, from
    simulated rig sessions of the robot (``options`` sets their length and seed)."""
    if data is not None and not isinstance(data, Records):
        data = records_from_files([str(p) for p in data], robot)
    return identify_records(robot, options, data, progress)


def design(identification: Identification, options: DesignOptions = DesignOptions(),
           reference_set: ReferenceSet = ReferenceSet(), progress: Progress | None = None,
           reuse: Design | None = None) -> Design:
    """Estimators, LQR gains, references and feed-forward for ``identification``.

    Options left ``None`` are chosen for this robot: the process-noise scale and k_p by a
    search against the float loop's validation metrics, the gate, k_d and the recovery
    time derived from its data (docs/design.md, "Tuning"; the record is in
    ``Design.tuning``). A number given overrides. A fully given ``options`` designs
    without the search. ``reuse``: a design of the same identification whose references
    and feed-forward (and gains, where unchanged) are kept. ``stop_guard = "auto"`` (the
    default) guards the lifts of the references whose runs on the whole robot under the law
    hold a lift past its stop over 10 ms on one of the verdict's seeds, where the guard helps (docs/design.md, "The guard chosen
    from the robot's runs"; the record in ``Design.tuning["stop_guard_choice"]``)."""
    return tuned_guarded_design(identification, options, reference_set, progress, reuse)


#: The name ``import hamrgen`` exports it under: ``hamrgen.design`` is the subpackage.
design_robot = design


def validate(des: Design, firmware: Firmware, seed: int = 11, replicas: int = REPLICAS,
             progress: Progress | None = None) -> Validation:
    """Software-in-the-loop validation of ``firmware`` (compiled if it is not yet) against
    the simulated plant: the paper's experiments, fixed and float on the same noise, every
    tick checked against the Python twin. ``firmware`` must come from ``des``."""
    firmware.check(des)
    if firmware.library is None:
        firmware = firmware.compile()
    return validate_core(des, firmware.core, firmware.library, seed=seed, replicas=replicas,
                         progress=progress)


def run(des: Design, spec: RunSpec, robot: Robot | None = None,
        progress: Progress | None = None, design_file: str | Path | None = None,
        allow_hard_stop: bool = False) -> RunResult:
    """The whole robot on its floor with ``des``'s firmware in charge: one run of ``spec``
    (gait, stride frequency, shape S1/S2/S3, closed loop or an open-loop sinusoid
    baseline, seconds, seed), a pure function of its arguments (the sweep's unit of work).
    ``robot``: the plant, when it is not the robot the design was made for.
    ``design_file``: where ``des`` was loaded from; the ``firmware/`` folder beside it
    (``hamrgen build``'s) is used when its manifest matches, as `hamrgen run` does. The
    result holds the trajectory (docs/trajectory-format.md) and the paper's metrics; every
    tick was checked against the Python twin (``result.bit_exact``). ``allow_hard_stop``:
    record an actuator held on its hard stop over 10 ms (``metrics["hard_stop"]``) instead
    of stopping the run."""
    return run_whole(des, spec, robot, progress=progress, allow_hard_stop=allow_hard_stop,
                     design_file=None if design_file is None else Path(design_file))


@dataclass(frozen=True)
class BuildResult:
    """A finished build: its folder and the report (``report.json``) it wrote."""

    folder: Path
    report: dict

    @property
    def checks(self) -> dict:
        return self.report["checks"]

    @property
    def failed_metrics(self) -> list[str]:
        """One line per metric outside its bound or fixed-float over budget, with its margin
        (e.g. ``E_cont.contact.pronk.50.lift = 16.30 % > 16 % (by 0.30 points)``); empty
        when every metric passes."""
        return failed_metric_lines(self.checks)

    @property
    def ok(self) -> bool:
        """Bit-exact, DAC in range, every metric within bounds, fixed-float within budget."""
        c = self.checks
        return bool(c["bit_exact"] and c["dac_in_range"] and c["within_bounds"]
                    and c["fixed_minus_float_within_budget"])


def build(robot: Robot | str | Path | None = None, out: str | Path | None = None,
          options: DesignOptions = DesignOptions(), ident_options: IdentOptions = IdentOptions(),
          reference_set: ReferenceSet = ReferenceSet(), progress: Progress | None = None
          ) -> BuildResult:
    """The main job into folder ``out`` (default ``build/<robot>``): identify, design,
    generate, compile, validate in the loop, benchmark on Cortex-M, report. Stages whose
    inputs did not change since a previous build in ``out`` are reused."""
    if isinstance(robot, Path):
        robot = str(robot)
    folder = run_build(robot, Path(out) if out is not None else None, options, ident_options,
                       reference_set, log=progress)
    return BuildResult(folder, json.loads((folder / "report.json").read_text()))


def run_sweep(grid: Grid = Grid(robots=()), robots: Sequence[Robot | str | Path] | None = None,
          out: str | Path = "build/sweep", db: str | Path | None = None,
          designs: Sequence[Design | str | Path] = (), workers: int = 2,
          scheduler: str | None = None, force: bool = False, baselines: bool = True,
          report: bool = True, progress: Progress | None = None,
          optimise: str | None = None) -> SweepResult:
    """The paper's leg-trajectory exploration (docs/sweep.md): every trial of ``grid`` (its
    axes; its robots are ``robots``', default :func:`default_robots`) a whole-robot run with
    the generated firmware in the loop, bit-exact against its twin, on Dask (a local cluster
    of ``workers`` processes, or the scheduler at ``scheduler``), committed one by one to the
    SQLite database ``db`` (default ``out/sweep.sqlite``; a re-run resumes it, ``force``
    starts a new one), then the open-loop baselines of the best trials and (``report``)
    :func:`sweep_report` into ``out``. (Not ``sweep``: ``hamrgen.sweep`` is the subpackage.) ``designs``: designs (or design files) to use for
    robots they were made for; the others come from ``out/designs/``, ``build/<robot>/``,
    or are designed once now. ``optimise`` (``speed``, ``cot``, ``sigma``): then search the
    continuous shape space per robot, gait and frequency, seeded by the grid's best trial."""
    robots = default_robots() if robots is None else [
        r if isinstance(r, Robot) else load_robot(str(r)) for r in robots]
    given = [d if isinstance(d, Design) else load_design(d) for d in designs]
    grid = replace(grid, robots=tuple(r.name for r in robots))
    return sweep_grid(grid, robots, Path(out), None if db is None else Path(db), given, workers,
                      scheduler, force, baselines, progress,
                      sweep_report if report else None, optimise)

