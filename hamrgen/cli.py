"""The ``hamrgen`` command line."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import textwrap
import threading
from dataclasses import replace
from pathlib import Path
from typing import Sequence

from hamrgen._version import __version__
from hamrgen.atomic import check_folder, check_writable, staged
from hamrgen.errors import UserError

# The sub-commands' own modules (NumPy, Matplotlib, CasADi, MuJoCo, python-control, the
# pipeline: ~2-3 s to import) are imported inside their handlers, so that `hamrgen --help`
# and argument errors answer at once.

ROBOT_HELP = ("robot description TOML file, or the name of an embedded robot "
              "(default: the embedded 'hamr')")

#: Exit statuses (docs/sil.md).
EXIT_OK, EXIT_FIRMWARE_MISMATCH, EXIT_BAD_INPUT, EXIT_VERDICT_FAILED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_CODES_HELP = """exit status:
  0    built, and the verdict holds
  1    the compiled firmware does not match its Python twin in the loop
       (or a DAC output left its range)
  2    bad input (robot description, option, output folder), or no design
       can be made (the message says why); DIR is left as it was
  3    verdict failed: a metric outside the paper's bounds (the running
       robot's E_cont and E_track included), a whole-robot experiment held
       past a hard stop for over 10 ms or in which the robot tipped over,
       or fixed minus float over budget;
       DIR and its report are written, the failing metrics printed
       (--allow-out-of-bounds: exit 0, printed as a warning)
  130  interrupted (Ctrl-C); DIR is left as it was"""

#: Set by Ctrl-C. Native code (CasADi's function calls, IPOPT) catches the KeyboardInterrupt
#: that Python raises inside it; the progress callbacks re-raise it at the next step.
_INTERRUPTED = threading.Event()


def _on_sigint(signum, frame) -> None:
    _INTERRUPTED.set()
    raise KeyboardInterrupt


def _check_interrupt() -> None:
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


def _progress(quiet: bool, label: str):
    """Progress printer for long runs: a live line on a terminal, quarters otherwise."""
    if quiet:
        return None
    tty = sys.stderr.isatty()
    last = [-1]

    def report(done: int, total: int) -> None:
        _check_interrupt()
        pct = 100 * done // total
        if not tty and pct // 25 == last[0]:
            return
        last[0] = pct // 25
        end = "\r" if tty and done < total else "\n"
        print(f"{label}: {pct:3d}% ({done}/{total} ticks)", end=end, file=sys.stderr, flush=True)
    return report


def cmd_robot_show(args: argparse.Namespace) -> int:
    from hamrgen.plant.standing import check_standing
    from hamrgen.report.robot import render
    from hamrgen.robot.load import load
    robot = load(args.robot)
    check_standing(robot)   # a body that cannot stand is refused in one line
    sys.stdout.write(render(robot))
    return 0


def cmd_robot_mjcf(args: argparse.Namespace) -> int:
    from hamrgen.report.robot import render_mjcf_text
    from hamrgen.robot.load import load
    sys.stdout.write(render_mjcf_text(load(args.robot)))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from hamrgen.api import load_robot
    from hamrgen.plant.simulate import open_loop_sine
    from hamrgen.report.plots import plot_trajectory
    from hamrgen.trajectory import save

    out = Path(args.out)
    if out.suffix != ".npz":
        raise UserError(f"--out {out}: the trajectory file must end in .npz")
    check_writable(out)
    check_writable(out.with_suffix(".png"))
    if args.seed < 0:
        raise UserError(f"--seed {args.seed}: must be >= 0")
    robot = load_robot(args.robot)
    traj = open_loop_sine(robot, args.freq, args.amplitude_um * 1e-6, args.seconds,
                          contact=args.contact, seed=args.seed,
                          progress=_progress(args.quiet, "simulate"))
    png = out.with_suffix(".png")
    with staged([out, png]) as (tmp_npz, tmp_png):
        save(traj, tmp_npz)
        plot_trajectory(traj, tmp_png)
    if not args.quiet:
        q = traj.truth["q_m"]
        print(f"wrote {out} ({traj.n_ticks} ticks at {traj.loop_hz:g} Hz) and {png}")
        print(f"peak-to-peak deflection: swing {np.ptp(q[:, 0::2], axis=0).mean() * 1e6:.1f} um, "
              f"lift {np.ptp(q[:, 1::2], axis=0).mean() * 1e6:.1f} um (mean over legs)")
    return 0


def _design_options(args: argparse.Namespace, base=None):
    import numpy as np

    from hamrgen.api import DesignOptions, ReferenceSet
    from hamrgen.design.references import parse_reference_key, reference_key

    opts = base or DesignOptions()
    over = {k: getattr(args, k) for k in ("k_p", "k_d", "k_u", "process_noise_scale")
            if getattr(args, k, None) is not None}
    for k, v in over.items():
        if not (np.isfinite(v) and v > 0):
            raise UserError(f"--{k.replace('_', '-')} {v:g}: must be a positive number")
    k_i = getattr(args, "k_i", None)
    if k_i is not None:
        if k_i == "derived":
            over["k_i"] = None
        else:
            try:
                over["k_i"] = float(k_i)
            except ValueError:
                raise UserError(f"--k-i {k_i}: give a number >= 0 (0: no integral action) or "
                                "'derived'") from None
            if not (np.isfinite(over["k_i"]) and over["k_i"] >= 0):
                raise UserError(f"--k-i {k_i}: must be a number >= 0 (0: no integral action) "
                                "or 'derived'")
    if getattr(args, "learning", None) is not None:
        over["learning"] = args.learning
    cut = getattr(args, "learn_cut", None)
    if cut is not None:
        if not (np.isfinite(cut) and cut >= 0):
            raise UserError(f"--learn-cut {cut:g}: give the learned harmonics' cut in Hz, >= 0 "
                            "(0: the stride's mean alone)")
        over["learn_cut_Hz"] = float(cut)
    if getattr(args, "integral", None) is not None:
        over["integral"] = args.integral
    if getattr(args, "stop_guard", None) is not None:
        over["stop_guard"] = args.stop_guard
    refs = getattr(args, "stop_guard_refs", None)
    if refs is not None:
        keys = []
        for text in refs.split(","):
            try:
                gait, freq = parse_reference_key(text)
            except UserError as exc:
                raise UserError(f"--stop-guard-refs: {exc}") from None
            keys.append(reference_key(gait, freq))
        if over.get("stop_guard", opts.stop_guard) in ("off", "auto"):
            raise UserError(f"--stop-guard-refs {refs}: give --stop-guard lift (or both) with "
                            "it (the default, auto, chooses the references from the robot's "
                            "runs; off is the paper's law)")
        over["stop_guard_refs"] = tuple(keys)
        known = [s.key for s in ReferenceSet().specs()]
        unknown = [k for k in keys if k not in known]
        if unknown:
            raise UserError(f"--stop-guard-refs: {', '.join(unknown)} "
                            f"{'is' if len(unknown) == 1 else 'are'} not among the design's "
                            f"references: give some of {', '.join(known)}")
    return replace(opts, **over)


def _say(quiet: bool):
    """Progress lines on stderr (none when ``quiet``); each one is a point where a Ctrl-C
    that native code swallowed takes effect."""
    def say(s: str) -> None:
        _check_interrupt()
        if not quiet:
            print(f"hamrgen: {s}", file=sys.stderr, flush=True)
    return say


def _check_out(out: Path, suffix: str) -> None:
    if out.suffix != suffix:
        raise UserError(f"--out {out}: the design file must end in {suffix}")
    check_writable(out)


def _records(args: argparse.Namespace, robot, say):
    """Records of --data, or simulated rig sessions; with the identification."""
    from hamrgen.api import identify
    from hamrgen.ident.records import records_from_files
    from hamrgen.workspace import simulated_identification

    if not args.data:
        if say:
            say("recording rest, identification and validation runs on the simulated robot")
        return simulated_identification(robot, say)
    records = records_from_files(args.data, robot)
    return records, identify(robot, data=records, progress=say)


def cmd_identify(args: argparse.Namespace) -> int:
    from hamrgen.api import ReferenceSet, load_robot, save_design
    from hamrgen.design.pipeline import design   # untuned: the identified file needs no search
    from hamrgen.ident.fits import identification_report
    from hamrgen.report.design import format_tables

    out = Path(args.out)
    _check_out(out, ".json")
    robot = load_robot(args.robot)
    say = _say(args.quiet)
    records, ident = _records(args, robot, say)
    des = design(ident, _design_options(args), ReferenceSet(gaits=()), progress=say)
    rep = {"identification": identification_report(ident, records, simulate=not args.data)}
    save_design(des, out, rep)
    if not args.quiet:
        print(format_tables(rep["identification"], {}))
        print(f"wrote {out} (identified: calibration and models; complete it with "
              f"`hamrgen design --out {out}`)")
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    from hamrgen.api import ReferenceSet, design, load_robot, save_design
    from hamrgen.ident.fits import identification_report
    from hamrgen.report.design import figures, format_tables, validation_report
    from hamrgen.workspace import stored_identification

    out = Path(args.out)
    _check_out(out, ".json")
    figdir = Path(args.report_dir) if args.report_dir else out.with_suffix("")
    if args.report:
        check_folder(figdir)
    robot = load_robot(args.robot)
    say = _say(args.quiet)
    opts = _design_options(args)
    des = None
    report: dict = {}
    # the identification is reused when the file is for the same robot description
    stored = None if args.data else stored_identification(out, robot)
    if stored is not None:
        prev, prev_report = stored
        if say:
            say(f"reusing the calibration and models in {out}")
        des = design(prev.identification, opts, ReferenceSet(), say, reuse=prev)
        report["identification"] = prev_report.get("identification", {})
    if des is None:
        records, ident = _records(args, robot, say)
        des = design(ident, opts, ReferenceSet(), say)
        report["identification"] = identification_report(ident, records, simulate=not args.data)
    if args.report:
        report["validation"] = validation_report(des, progress=say)
    save_design(des, out, report)
    if not args.quiet:
        print(format_tables(report["identification"], report.get("validation", {})))
    if args.report:
        paths = figures(des, report["validation"], figdir)
        if not args.quiet:
            print("figures: " + ", ".join(str(p) for p in paths))
    if not args.quiet:
        print(f"wrote {out}")
    return 0


def cmd_reference(args: argparse.Namespace) -> int:
    from hamrgen.api import load_robot
    from hamrgen.design.references import GaitSpec, build_reference
    from hamrgen.report.plots import plot_reference

    if args.gait == "trot" and args.s3 is not None:
        raise UserError("--s3 (leg adduction period) applies to pronk; trot takes --s2")
    if args.gait == "pronk" and args.s2 is not None:
        raise UserError("--s2 (maximum leg adduction) applies to trot; pronk takes --s3")

    out = Path(args.out)
    if out.suffix != ".png":
        raise UserError(f"--out {out}: the plot must end in .png")
    check_writable(out)
    spec = GaitSpec(args.gait, args.freq, args.s1,
                    -25.0 if args.s2 is None else args.s2, 50.0 if args.s3 is None else args.s3)
    ref = build_reference(load_robot(args.robot), spec)
    with staged([out]) as (tmp,):
        plot_reference(ref, spec, tmp)
    if not args.quiet:
        q = ref.x_ref
        print(f"{spec.key}: swing {q[:, :, 0].min() * 1e6:.0f}..{q[:, :, 0].max() * 1e6:.0f} um, "
              f"lift {q[:, :, 2].min() * 1e6:.0f}..{q[:, :, 2].max() * 1e6:.0f} um, phase offsets "
              f"{ref.phase_offsets}; wrote {out}")
    return 0


def cmd_codegen(args: argparse.Namespace) -> int:
    from hamrgen.api import generate, load_design
    from hamrgen.codegen.render import explain

    out = Path(args.out)
    check_folder(out)
    des = load_design(args.design)
    fw = generate(des, out, tuple(args.gait) if args.gait else None, args.prefix)
    if args.explain:
        print(explain(fw.core))
    if not args.quiet:
        print(f"wrote {', '.join(sorted(fw.sources))} and the firmware support files to {out} "
              f"({len(fw.core.refs)} references; `make -C {out}` builds the host library)")
    return 0


def verdict_exit_code(checks: dict, allow_out_of_bounds: bool = False) -> int:
    """Exit status of a finished build from its report's ``checks``: 1 when the firmware
    does not match its twin or a DAC output left its range; 3 when a metric is outside the
    bounds or fixed-float over budget (0 with ``allow_out_of_bounds``); else 0."""
    if not (checks["bit_exact"] and checks["dac_in_range"]):
        return EXIT_FIRMWARE_MISMATCH
    if not (checks["within_bounds"] and checks["fixed_minus_float_within_budget"]):
        return EXIT_OK if allow_out_of_bounds else EXIT_VERDICT_FAILED
    return EXIT_OK


def cmd_build(args: argparse.Namespace) -> int:
    from hamrgen.api import build
    from hamrgen.report.build import failed_metric_lines

    say = _say(args.quiet)
    res = build(args.robot, args.out, _design_options(args), progress=say)
    out, doc, c = res.folder, res.report, res.checks
    if not args.quiet:
        print((out / "report.md").read_text().split("## Identification")[0].rstrip())
        print(f"\nwrote {out}/ (firmware/, design.json, report.json, report.md, figures) "
              f"in {doc['build_seconds']:.0f} s")
    code = verdict_exit_code(c, args.allow_out_of_bounds)
    if code == EXIT_FIRMWARE_MISMATCH:
        print("hamrgen: error: the compiled firmware did not match its Python twin in the loop "
              f"(see {out}/report.md)", file=sys.stderr)
    lines = failed_metric_lines(c)
    if lines and (code == EXIT_VERDICT_FAILED or not args.quiet):
        kind = "error" if code == EXIT_VERDICT_FAILED else "warning"
        print(f"hamrgen: {kind}: the verdict failed ({out}/report.md, Verdict):", file=sys.stderr)
        for line in lines:
            print(f"  {line}", file=sys.stderr)
        if code == EXIT_VERDICT_FAILED:
            print("  (the build folder is written; --allow-out-of-bounds accepts it with exit 0)",
                  file=sys.stderr)
    return code


def cmd_sil(args: argparse.Namespace) -> int:
    from hamrgen.api import load_design, validate
    from hamrgen.report.build import checks
    from hamrgen.sil import faults
    from hamrgen.workspace import compiled_firmware

    des = load_design(args.design)
    names = faults.parse(args.fault) if args.fault else []
    say = _say(args.quiet)
    with tempfile.TemporaryDirectory() as tmp:
        fw = compiled_firmware(des, args.firmware, Path(tmp))
        if names:
            res = faults.campaign(des, fw.core, fw.library, names, fw.folder, progress=say)
            print(faults.format_table(res))
            return 0 if all(r["ok"] for r in res) else 1
        doc = validate(des, fw, progress=say).document()
        print(json.dumps({"E_est": doc["fixed"]["E_est"], "E_cont": doc["fixed"]["E_cont"],
                          **{k: doc[k] for k in ("bit_exact", "ticks_simulated", "max_dq_percent_p2p")},
                          "checks": checks(doc)}, indent=1))
        return 0 if doc["bit_exact"] else 1


def cmd_pil(args: argparse.Namespace) -> int:
    from hamrgen.api import load_design
    from hamrgen.targets.cortex_m import casadi_pil, pil
    from hamrgen.workspace import compiled_firmware

    des = load_design(args.design)
    missing = pil.tools_missing()
    if missing:
        raise UserError(f"hamrgen pil needs {', '.join(missing)} on PATH (Debian: apt-get install "
                        "gcc gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)")
    if args.replicas is not None and args.replicas < 1:
        raise UserError(f"--replicas {args.replicas}: must be at least 1")
    say = _say(args.quiet)
    with tempfile.TemporaryDirectory() as tmp:
        fw = compiled_firmware(des, args.firmware, Path(tmp))
        # the streams are recorded while the images build
        res = pil.run(des, fw.core, fw.library, fw.folder, replicas=args.replicas, progress=say)
        streams = list(res.inputs)
        cas = None
        if args.casadi and res.ok:
            # every replayed stream; the fixed-point rows from this run's -O2 images
            cas = casadi_pil.run(des, fw.core, fw.folder, streams,
                                 fixed={t: res.recorded(f"{t} -O2") for t in casadi_pil.TARGETS},
                                 subsample=res.subsample, progress=say)
    print(pil.format_table(res))
    if cas is not None:
        print(casadi_pil.format_table(cas))
    if args.figure:
        pil.figure(res, Path(args.figure))
    if args.json:
        doc = {**res.document(), **({"casadi": cas.document()} if cas is not None else {})}
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    if not res.ok:
        print(f"hamrgen: error: processor-in-the-loop mismatch: {res.first_failure()}", file=sys.stderr)
        return 1
    if cas is not None and not cas.ok:
        print(f"hamrgen: error: CasADi comparison: {cas.first_failure()}", file=sys.stderr)
        return 1
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from hamrgen.api import RunSpec, load_design, load_robot, run
    from hamrgen.report.run_output import output_paths, save_run
    from hamrgen.workspace import design_for_run

    output_paths(Path(args.out))          # a bad output path fails before the work
    say = _say(args.quiet)
    spec = RunSpec(args.gait, args.freq, args.s1, args.s2, args.s3, args.open_loop,
                   args.seconds, args.seed)
    robot = load_robot(args.robot) if args.robot else None
    if args.design:
        des = load_design(args.design)
        design_file = Path(args.design)
        spec.check((robot or des.robot).loop_hz)
    else:
        target = robot or load_robot(None)
        spec.check(target.loop_hz)        # before the design's two minutes, not after
        des, design_file = design_for_run(target, say)
    res = run(des, spec, robot, progress=say, design_file=design_file,
              allow_hard_stop=args.allow_hard_stop)
    files = save_run(res, Path(args.out), video=not args.no_video)
    m = res.metrics
    if not args.quiet:
        loc = m["locomotion"]
        print(f"{spec.mode} {spec.gait} at {spec.freq_Hz:g} Hz on {m['robot']}: "
              f"v = {loc['v_mm_per_s']:.1f} mm/s ({loc['v_bl_per_s']:.2f} BL/s), "
              f"nu = {loc['nu']:.2f}, sigma = {loc['sigma']:.2f}, epsilon = {loc['epsilon']:.3f}, "
              f"COT = {loc['cot']:.2f}; per-stride speed CV {loc['stride_speed_cv']:.3f}")
        line = f"leg-tip E_est max {m['E_est_leg_tip_max']:.1f} %"
        if "E_cont_max" in m:
            line += f", E_cont max {m['E_cont_max']:.1f} %"
        print(line + f"; {m['ticks']} ticks, " + ("bit-exact" if m["bit_exact"] else
                                                   f"{m['mismatched_ticks']} ticks differ from the twin"))
        tip = m.get("tipped_over")
        if tip:
            print(f"the robot tipped over at {tip['t_s']:.2f} s, over its {tip['edge']} edge "
                  f"({tip['tilt_deg']:.1f} deg against the {tip['limit_deg']:.1f} deg that takes its "
                  "centre of mass past its feet); the metrics after it are of a robot on its chassis")
        print("wrote " + ", ".join(str(files[k]) for k in ("npz", "json", "png", "gif") if k in files))
        if "video_note" in files:
            print(f"no video: {files['video_note']}")
    if not (m["bit_exact"] and m["dac_in_range"]):
        print(f"hamrgen: error: the firmware does not match its twin in the loop "
              f"({m['first_mismatch']})" if not m["bit_exact"] else
              "hamrgen: error: a DAC output left its range", file=sys.stderr)
        return EXIT_FIRMWARE_MISMATCH
    return 0


def _sweep_status(quiet: bool):
    """The sweep's messages; its status line (``sweep: N/M trials ...``) live on a terminal,
    every tenth (and the last) otherwise."""
    if quiet:
        return None
    tty = sys.stderr.isatty()
    seen = [0]

    def say(line: str) -> None:
        _check_interrupt()
        live = any(f" {k}/min" in line for k in ("trials", "baseline sets", "candidates"))
        if not live:
            print(("\n" if tty and seen[0] else "") + line, file=sys.stderr, flush=True)
            seen[0] = 0
            return
        seen[0] += 1
        done, total = line.split()[1].split("/")
        if tty:
            print(line.ljust(100), end="\r" if done != total else "\n", file=sys.stderr, flush=True)
        elif seen[0] % 10 == 0 or done == total:
            print(line, file=sys.stderr, flush=True)
    return say


def cmd_sweep(args: argparse.Namespace) -> int:
    from hamrgen.sweep.grid import Grid, SweepError, parse_floats, parse_ints

    gaits = tuple(g.strip() for g in args.gait.split(",") if g.strip())
    grid = Grid(robots=(), gaits=gaits, freqs_Hz=parse_floats(args.freqs, "--freqs"),
                s1=parse_floats(args.s1, "--s1"), s2=parse_floats(args.s2, "--s2"),
                s3=parse_floats(args.s3, "--s3"), seeds=parse_ints(args.seeds, "--seeds"),
                seconds=args.seconds)
    grid.axes_checked()   # before the API's seconds of imports
    if args.workers < 1:
        raise SweepError(f"--workers {args.workers}: give at least 1")
    from hamrgen.api import run_sweep
    res = run_sweep(grid, args.robot or None, args.out, args.db, args.design or (), args.workers,
                    args.scheduler, args.force, not args.no_baselines, True,
                    _sweep_status(args.quiet), args.optimise)
    if not args.quiet:
        st = ", ".join(f"{n} {k}" for k, n in sorted(res.by_status.items()))
        print(f"sweep: {res.trials} trials in {res.db} ({st}); {res.ran} run now, {res.skipped} "
              f"already there; {res.baselines} open-loop baseline rows"
              + (f", {res.searched} searched trials" if res.searched else "")
              + f"; {res.wall_s / 60:.1f} min")
        print(f"wrote {res.report} and its figures")
    if res.not_bit_exact:
        print(f"hamrgen: error: {res.not_bit_exact} trial(s) whose firmware differs from its twin "
              f"(bit_exact = 0 in {res.db})", file=sys.stderr)
        return EXIT_FIRMWARE_MISMATCH
    return 0


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from hamrgen.api import sweep_report
    path = sweep_report(Path(args.db), Path(args.out))
    if not args.quiet:
        print(f"wrote {path} and its figures")
    return 0


class _FaultNamesHelp(argparse.HelpFormatter):
    """`hamrgen sil --help`: the fault names appended to --fault's help when the help is
    printed (the fault campaign's module loads the compiled core's bindings, too slow to
    import for every command's parser)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.dest != "fault":
            return action.help
        from hamrgen.sil import faults
        return f"{action.help}{', '.join(faults.FAULTS)}"


# -- the parser: one function per command, from shared argument groups -------------------------
Sub = argparse._SubParsersAction   # what add_subparsers returns


def _robot_arg(p: argparse.ArgumentParser, help: str = ROBOT_HELP) -> None:
    p.add_argument("--robot", default=None, metavar="FILE", help=help)


def _quiet_arg(p: argparse.ArgumentParser, help: str | None = None) -> None:
    p.add_argument("--quiet", action="store_true", help=help)


def _design_file_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--design", required=True, metavar="DESIGN", help="design file (.json)")


def _firmware_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--firmware", default=None, metavar="DIR",
                   help="generated firmware folder of this design (default: generate one)")


def _design_option_args(p: argparse.ArgumentParser) -> None:
    """The design options `identify`, `design` and `build` take (_design_options reads them)."""
    p.add_argument("--k-p", type=float, default=None, help="LQR position weight, 1/m^2")
    p.add_argument("--k-d", type=float, default=None, help="LQR velocity weight, (s/m)^2 "
                   "(default: derived from k_p and the body's slowest floating-base mode)")
    p.add_argument("--k-u", type=float, default=None, help="LQR drive weight, 1/V^2")
    p.add_argument("--k-i", default=None, metavar="K|derived",
                   help="LQR weight on the integrated position error, 1/m^2: integral "
                        "action against loads the model lacks (default 'derived': from the "
                        "closed loop and the fastest stride, on the lifts unless --integral "
                        "both, off on the rig's fixed floor; 0: none, the paper's law; "
                        "docs/design.md 'Integral action')")
    p.add_argument("--integral", default=None, choices=("lift", "both"),
                   help="which actuators integral action (--k-i) integrates: the lifts, "
                        "which carry the body (default), or both")
    p.add_argument("--process-noise-scale", type=float, default=None,
                   help="multiplier of the identified process noise W^p")
    p.add_argument("--learning", default=None, choices=("off", "lift", "both"),
                   help="a stride-phase learning feed-forward on the running robot, on the "
                        "references whose body never flies (the trot): the lift actuators "
                        "(which carry the body; the default), both, or off (the paper's law; "
                        "docs/design.md 'A stride-phase learning feed-forward')")
    p.add_argument("--learn-cut", type=float, default=None, metavar="HZ",
                   help="the learned harmonics' cut, Hz (default: the body's slowest "
                        "floating-base mode, from the description)")
    p.add_argument("--stop-guard", default=None, choices=("auto", "off", "lift", "both"),
                   help="outside the references' envelope, push an actuator back from its "
                        "hard stop with the whole drive range at the nearer stop: auto (the "
                        "default: the lifts, on the references whose run on the whole robot "
                        "under the paper's law holds a lift past its stop and which the guard "
                        "helps), the lifts, which a landing pushes, both, or off (the paper's "
                        "law; docs/design.md 'The stop guard')")
    p.add_argument("--stop-guard-refs", default=None, metavar="REFS",
                   help="with --stop-guard lift or both: the references the guard acts "
                        "on, e.g. pronk-10Hz,pronk-20Hz (without it: every reference; the "
                        "others run the paper's law)")


def _design_input_args(p: argparse.ArgumentParser) -> None:
    """What `identify` and `design` read and write."""
    _robot_arg(p)
    p.add_argument("--data", action="append", metavar="FILE",
                   help="recorded trajectory file (docs/trajectory-format.md); repeat")
    p.add_argument("--out", required=True, metavar="DESIGN", help="design file (.json)")
    _quiet_arg(p)
    _design_option_args(p)


def _add_robot(sub: Sub) -> None:
    robot = sub.add_parser("robot", help="inspect robot descriptions")
    rsub = robot.add_subparsers(dest="robot_command", metavar="SUBCOMMAND")
    rsub.required = True
    show = rsub.add_parser("show", help="print the resolved (validated) robot description")
    _robot_arg(show)
    show.set_defaults(func=cmd_robot_show)
    mjcf = rsub.add_parser(
        "mjcf", help="print the robot's MuJoCo model (MJCF) for MuJoCo's viewer",
        description="Write the whole-robot MuJoCo model generated from the description "
                    "(templates/hamr.xml.j2): floating chassis, legs, feet, floor from [body] "
                    "and [arena]. `hamrgen robot mjcf > hamr.xml; python -m mujoco.viewer "
                    "--mjcf hamr.xml`.")
    _robot_arg(mjcf)
    mjcf.set_defaults(func=cmd_robot_mjcf)


def _add_simulate(sub: Sub) -> None:
    sim = sub.add_parser(
        "simulate", help="open-loop sinusoidal drive of the simulated robot",
        description="Drive all 8 actuators with u_0 + a sin(2 pi f t) (lift leading swing by "
                    "90 deg) and write the run as a trajectory file (NPZ, "
                    "docs/trajectory-format.md) plus a PNG plot beside it.")
    _robot_arg(sim)
    sim.add_argument("--freq", type=float, required=True, metavar="HZ", help="drive frequency")
    sim.add_argument("--amplitude-um", type=float, default=100.0, metavar="A",
                     help="nominal actuator deflection amplitude in um (default 100)")
    sim.add_argument("--contact", action="store_true", help="ground contact on")
    sim.add_argument("--seconds", type=float, default=1.0, metavar="S",
                     help="simulated duration (default 1 s)")
    sim.add_argument("--seed", type=int, default=0, help="ADC noise seed (default 0)")
    sim.add_argument("--out", required=True, metavar="FILE", help="trajectory file (.npz)")
    _quiet_arg(sim, "no progress or summary output")
    sim.set_defaults(func=cmd_simulate)


def _add_identify(sub: Sub) -> None:
    ide = sub.add_parser(
        "identify", help="calibrate the sensors and identify a linear model per transmission",
        description="Excite every transmission of the simulated robot (multisine, +-0.15 mm, "
                    "5-200 Hz) or read recorded runs (--data, repeatable: a rest record and one "
                    "or two excited records with ground truth), calibrate the sensing channels "
                    "and run N4SID per transmission. Writes an identified design file.")
    _design_input_args(ide)
    ide.set_defaults(func=cmd_identify)


def _add_design(sub: Sub) -> None:
    des = sub.add_parser(
        "design", help="full offline design: estimator, LQR, references, feed-forward",
        description="Identify when needed (reusing an identified DESIGN of the same robot), "
                    "design the Kalman estimators and LQR controllers, the trot and pronk "
                    "references at 10-50 Hz and their feed-forward; with --report run the "
                    "paper's validation experiments on the float loop and save figures.")
    _design_input_args(des)
    des.add_argument("--report", action="store_true",
                     help="run the validation experiments, print the table, save PNG figures")
    des.add_argument("--report-dir", default=None, metavar="DIR",
                     help="folder for the figures (default: DESIGN without .json)")
    des.set_defaults(func=cmd_design)


def _add_reference(sub: Sub) -> None:
    ref = sub.add_parser("reference", help="plot a trot, pronk or sine leg reference")
    _robot_arg(ref)
    ref.add_argument("--gait", required=True, choices=("trot", "pronk", "sine"))
    ref.add_argument("--freq", type=float, required=True, metavar="HZ", help="stride frequency")
    ref.add_argument("--s1", type=float, default=60.0, help="leg retraction period, %% T (default 60)")
    ref.add_argument("--s2", type=float, default=None,
                     help="trot: maximum leg adduction, %% A_L (default -25)")
    ref.add_argument("--s3", type=float, default=None,
                     help="pronk: leg adduction period, %% T (default 50)")
    ref.add_argument("--out", required=True, metavar="FILE", help="plot (.png)")
    _quiet_arg(ref)
    ref.set_defaults(func=cmd_reference)


def _add_codegen(sub: Sub) -> None:
    cg = sub.add_parser(
        "codegen", help="emit the fixed-point C core of a design",
        description="Render the design's estimator, control law and reference/feed-forward "
                    "tables as integer-only C99 (templates/), with the firmware support files, "
                    "into DIR (only files hamrgen generated there before are replaced; others "
                    "are kept). --explain prints every signal's format, bound and headroom.")
    _design_file_arg(cg)
    cg.add_argument("--out", required=True, metavar="DIR", help="output folder")
    cg.add_argument("--gait", action="append", choices=("trot", "pronk", "sine"),
                    help="only these gaits' references (repeat; default: all in the design)")
    cg.add_argument("--prefix", default=None, metavar="NAME",
                    help="prefix of every generated C symbol and file, so that two cores link "
                         "into one image (lower-case C identifier; default: from the robot's "
                         "name, hamr for the default robot)")
    cg.add_argument("--explain", action="store_true", help="print formats, bounds, headroom")
    _quiet_arg(cg)
    cg.set_defaults(func=cmd_codegen)


def _add_build(sub: Sub) -> None:
    bd = sub.add_parser(
        "build", help="the main job: robot description -> validated firmware and report",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXIT_CODES_HELP,
        description=textwrap.fill(
            "Identify, calibrate, design, generate the fixed-point C, compile it and "
            "validate it software-in-the-loop against the plant (fixed and float on "
            "the same plant and seed, every tick checked against the Python twin), "
            "then benchmark it on emulated Cortex-M3/M4 and write DIR/report.json, "
            "DIR/report.md and figures. Up-to-date stages of a previous run in DIR "
            "are reused; DIR changes only when the whole build succeeds.", 78))
    _robot_arg(bd)
    bd.add_argument("--out", default=None, metavar="DIR", help="build folder (default build/<robot>)")
    _quiet_arg(bd, "no progress or summary output")
    bd.add_argument("--allow-out-of-bounds", action="store_true",
                    help="exit 0 although a metric is outside the bounds or fixed-float over "
                         "budget (the failing metrics are still printed, as a warning)")
    _design_option_args(bd)
    bd.set_defaults(func=cmd_build)


def _add_sil(sub: Sub) -> None:
    sl = sub.add_parser(
        "sil", help="software-in-the-loop validation or fault campaign of a design's firmware",
        formatter_class=_FaultNamesHelp,
        description="Compile the design's fixed-point core (or the generated --firmware DIR) "
                    "with the host HAL and close the loop with the plant. Without --fault: "
                    "the validation experiments (fixed vs float, twin check). With --fault: "
                    "inject faults on the firmware's interface and report recovery times.")
    _design_file_arg(sl)
    _firmware_arg(sl)
    sl.add_argument("--fault", action="append", metavar="NAME",
                    help="fault to inject (repeat, or 'all'): ")
    _quiet_arg(sl)
    sl.set_defaults(func=cmd_sil)


def _add_pil(sub: Sub) -> None:
    pl = sub.add_parser(
        "pil", help="processor-in-the-loop: the SIL's input streams through Cortex-M3/M4 under QEMU",
        description="Record the SIL's input streams (the validation experiments' and the fault "
                    "campaign's ADC counts per tick, commands, missed ticks), replay them "
                    "through Cortex-M3 and Cortex-M4 images (arm-none-eabi-gcc -O2 and -Os) "
                    "under QEMU, compare every DAC count and telemetry byte with the host "
                    "build, and print per-tick emulated instruction counts (not cycles). "
                    "Exit 1 on any mismatch (the first is named).")
    _design_file_arg(pl)
    _firmware_arg(pl)
    pl.add_argument("--replicas", type=int, default=None, metavar="N",
                    help="noise realisations per experiment to replay (default: all the SIL runs)")
    pl.add_argument("--casadi", action="store_true",
                    help="also replay the streams through CasADi's float/double C of the same tick "
                         "on Cortex-M3/M4 (-O2; slow: ~40-60k instructions a soft-float tick) and "
                         "check its host double build against the float core")
    pl.add_argument("--figure", default=None, metavar="PNG", help="write the histogram figure")
    pl.add_argument("--json", default=None, metavar="FILE", help="write the figures as JSON")
    _quiet_arg(pl)
    pl.set_defaults(func=cmd_pil)


def _add_run(sub: Sub) -> None:
    rn = sub.add_parser(
        "run", help="the whole robot on its floor with the generated firmware in charge",
        description="Run the whole simulated robot (MuJoCo body, four CasADi transmissions) "
                    "with the design's fixed-point firmware in the loop over its ADC/DAC "
                    "interface, check every tick against the Python twin, and write RUN.npz "
                    "(trajectory, docs/trajectory-format.md), RUN.json (the paper's metrics: "
                    "v, nu, sigma, epsilon, COT, heading drift, leg-tip E_est, E_cont), RUN.png "
                    "and RUN.gif (the gait, rendered offscreen). --open-loop runs the paper's "
                    "sinusoid baselines, RMS-matched to the closed-loop run of the same gait. "
                    "Exit 1 if the firmware differs from its twin, 2 on bad input or an unstable "
                    "run (nothing written).")
    _robot_arg(rn, ROBOT_HELP + "; the plant (default: the design's robot)")
    rn.add_argument("--design", default=None, metavar="DESIGN",
                    help="design file (.json) whose firmware runs (default: build/<robot>/"
                         "design.json if it is of this robot, else designed now)")
    rn.add_argument("--gait", required=True, choices=("trot", "pronk", "sine"),
                    help="gait (sine: the full-robot estimator experiment, L = 0)")
    rn.add_argument("--freq", type=float, required=True, metavar="HZ", help="stride frequency")
    rn.add_argument("--s1", type=float, default=None, metavar="P",
                    help="leg retraction period, %% T (default: the design's)")
    shape = rn.add_mutually_exclusive_group()
    shape.add_argument("--s2", type=float, default=None, metavar="P",
                       help="trot: maximum leg adduction, %% A_L (default: the design's)")
    shape.add_argument("--s3", type=float, default=None, metavar="P",
                       help="pronk: leg adduction period, %% T (default: the design's)")
    rn.add_argument("--open-loop", choices=("coupled", "decoupled"), default=None,
                    help="the paper's sinusoid baseline instead of the closed loop")
    rn.add_argument("--seconds", type=float, default=None, metavar="S",
                    help="simulated time (default: settle, then 15 measured strides)")
    rn.add_argument("--seed", type=int, default=0, help="ADC noise seed (default 0)")
    rn.add_argument("--out", required=True, metavar="RUN.npz",
                    help="trajectory file; RUN.json, RUN.png, RUN.gif go beside it")
    rn.add_argument("--no-video", action="store_true", help="skip the video")
    rn.add_argument("--allow-hard-stop", action="store_true",
                    help="record an actuator held on its hard stop over 10 ms in RUN.json "
                         "instead of stopping the run")
    _quiet_arg(rn)
    rn.set_defaults(func=cmd_run)


def _add_sweep(sub: Sub) -> None:
    from_table = "default: the paper's Table 1 grid"
    sw = sub.add_parser(
        "sweep", help="the paper's leg-trajectory exploration over a grid, on Dask",
        description="Run every grid point (robot x gait x stride frequency x S1 x S2|S3 x seed) "
                    "as a whole-robot run with the generated fixed-point firmware in the loop, "
                    "checked against its twin on every tick, on a Dask cluster (a local one by "
                    "default), each finished trial committed to a SQLite database; re-running "
                    "the same command resumes. Then the open-loop baselines of the best trial "
                    "per frequency and the report (hamrgen sweep-report). docs/sweep.md. Exit 1 "
                    "if a trial's firmware differs from its twin, 2 on bad input (nothing "
                    "written), 130 when interrupted (finished trials kept).")
    sw.add_argument("--robot", action="append", default=None, metavar="FILE",
                    help="robot description TOML file or embedded name, repeatable (default: "
                         "hamr and hamr-spread, the same robot with a manufacturing spread)")
    sw.add_argument("--design", action="append", default=None, metavar="DESIGN",
                    help="design file (.json) to use for the robot it was made for, repeatable "
                         "(default: OUT/designs/<robot>.json, build/<robot>/design.json, or "
                         "designed once now)")
    sw.add_argument("--gait", default="trot,pronk", metavar="LIST", help="gaits (default trot,pronk)")
    sw.add_argument("--freqs", default="10,20,30,40,50", metavar="HZ,...",
                    help=f"stride frequencies ({from_table})")
    sw.add_argument("--s1", default="50,60,70,80", metavar="P,...",
                    help=f"leg retraction periods, %% T ({from_table})")
    sw.add_argument("--s2", default="-75,-50,-25,0,25", metavar="P,...",
                    help=f"trot: maximum leg adductions, %% A_L ({from_table})")
    sw.add_argument("--s3", default="20,35,50,65,80", metavar="P,...",
                    help=f"pronk: leg adduction periods, %% T ({from_table})")
    sw.add_argument("--seeds", default="0", metavar="N,...", help="ADC noise seeds (default 0)")
    sw.add_argument("--seconds", type=float, default=None, metavar="S",
                    help="simulated time per trial (default: settle, then 15 measured strides)")
    sw.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                    help="local cluster's worker processes (default: the machine's cores)")
    sw.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="an existing Dask scheduler instead of a local cluster")
    sw.add_argument("--out", default="build/sweep", metavar="DIR",
                    help="database, designs, figures and report.md (default build/sweep)")
    sw.add_argument("--db", default=None, metavar="FILE", help="database (default OUT/sweep.sqlite)")
    sw.add_argument("--force", action="store_true",
                    help="start a new database where one of another hamrgen version, robot or "
                         "design is (the old one is deleted)")
    sw.add_argument("--no-baselines", action="store_true",
                    help="skip the open-loop sinusoid baselines of the best trials")
    sw.add_argument("--optimise", choices=("speed", "cot", "sigma"), default=None,
                    help="then search the continuous (S1, S2|S3) space per robot, gait and "
                         "frequency beyond the grid, seeded by its best trial (docs/sweep.md)")
    _quiet_arg(sw)
    sw.set_defaults(func=cmd_sweep)


def _add_sweep_report(sub: Sub) -> None:
    rp = sub.add_parser("sweep-report", help="figures and report.md from a sweep's database",
                        description="Contour maps of nu, sigma and epsilon over the shape grid "
                                    "(the paper's Fig. 8), the best trial per frequency against "
                                    "the open-loop sinusoids (Fig. 9) and report.md.")
    rp.add_argument("--db", required=True, metavar="FILE", help="the sweep's database")
    rp.add_argument("--out", required=True, metavar="DIR", help="folder for the figures and report")
    _quiet_arg(rp)
    rp.set_defaults(func=cmd_sweep_report)


#: The commands in the order `hamrgen --help` lists them.
COMMANDS = (_add_robot, _add_simulate, _add_identify, _add_design, _add_reference, _add_codegen,
            _add_build, _add_sil, _add_pil, _add_run, _add_sweep,
            _add_sweep_report)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="hamrgen",
        description="From a HAMR robot description to trusted on-board estimator and "
                    "controller firmware.")
    ap.add_argument("--version", action="version", version=f"hamrgen {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for add in COMMANDS:
        add(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _INTERRUPTED.clear()
    prev = signal.getsignal(signal.SIGINT)
    watch = (threading.current_thread() is threading.main_thread()
             and prev is signal.default_int_handler)
    if watch:
        signal.signal(signal.SIGINT, _on_sigint)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("hamrgen: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:
        # after a Ctrl-C, whatever native code made of the KeyboardInterrupt (a solver
        # failure, CasADi's SystemError) is the interrupt
        if _INTERRUPTED.is_set():
            print("hamrgen: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        if isinstance(exc, UserError):
            print(f"hamrgen: error: {exc}", file=sys.stderr)
            return exc.exit_code
        raise
    finally:
        if watch:
            signal.signal(signal.SIGINT, prev)


if __name__ == "__main__":
    sys.exit(main())
