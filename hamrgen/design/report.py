"""Design reports: identification quality, the paper's validation experiments, figures."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen.design.calibration import readings_V
from hamrgen.design.experiments import (MEASURE_CYCLES, SETTLE_CYCLES, SINE_AMPLITUDE_M,
                                        channel_pair, controller_validation, cycle_metric,
                                        estimator_validation, run_experiment)
from hamrgen.design.pipeline import Design, Records, leg_states
from hamrgen.ident.excitation import record_drive
from hamrgen.ident.model import TransmissionModel, fit_percent, process_input
from hamrgen.model.from_robot import robot_params
from hamrgen.model.linearize import voltage_input_model
from hamrgen.robot.load import Robot

STATE_NAMES = ("q_s", "qdot_s", "q_l", "qdot_l")


def identification_report(des: Design, records: Records | None, simulate: bool = True,
                          freqs_Hz: tuple[float, ...] | None = None) -> dict:
    """Per leg: modes, free-run fit on the validation record and on sines at 10-50 Hz.

    With ``simulate``, the sines run on the simulated robot, and beside each fit of the
    identified model stands the fit of the plant's own linearisation with the same inputs
    (``linearisation_fit_percent``, :func:`hamrgen.model.linearize.voltage_input_model`):
    where both are low, the linear model class is the limit, not the identification.
    """
    robot = des.robot
    out: dict = {m.leg: {"modes": [{"freq_Hz": f, "damping": z} for f, z in m.modes()]}
                 for m in des.models}
    if records is not None:
        for leg, fits in record_fits(des, records.validation, des.models).items():
            out[leg]["validation_fit_percent"] = dict(zip(STATE_NAMES, fits.tolist()))
    if simulate:
        models = {"sine_fit_percent": des.models,
                  "linearisation_fit_percent": linearised_models(des, robot)}
        for f in freqs_Hz or des.options.freqs_Hz:
            for name, per_leg in sine_fits(des, robot, f, SINE_AMPLITUDE_M, models).items():
                for leg, fits in per_leg.items():
                    out[leg].setdefault(name, {})[f"{f:g}"] = dict(zip(STATE_NAMES, fits.tolist()))
    return out


def linearised_models(des: Design, robot: Robot) -> list[TransmissionModel]:
    """The simulated ``robot``'s own V-input linearisation per transmission, as models
    (:func:`hamrgen.model.linearize.voltage_input_model`; reads the plant's parameters)."""
    p = robot_params(robot)
    h = robot.period_s
    return [TransmissionModel(m.leg, *voltage_input_model(p[i], h), W=np.zeros((4, 4)),
                              u0_V=des.u0_V, h_s=h) for i, m in enumerate(des.models)]


def sine_fits(des: Design, robot: Robot, freq_Hz: float, amplitude_m: float,
              models: dict[str, list[TransmissionModel]], seed: int = 21,
              noise: bool = True) -> dict[str, dict[str, np.ndarray]]:
    """Free-run fit (percent, per state) of each model set on one sine record in air.

    The simulated ``robot`` is driven on both actuators of every leg (lift leading by
    90 deg) with the amplitude that gives ``amplitude_m`` in its linearisation at rest;
    the models run on the record's calibrated actuator voltages from the true initial
    state; the first SETTLE_CYCLES are left out. Returns {name: {leg: fits (4,)}}.
    """
    from sil.experiments import small_signal_drive_V

    amp = small_signal_drive_V(robot_params(robot), freq_Hz, amplitude_m).reshape(8)
    n = int(round((SETTLE_CYCLES + 10) / freq_Hz * robot.loop_hz))
    t = np.arange(n) / robot.loop_hz
    drive = des.u0_V + amp * np.sin(2 * np.pi * freq_Hz * t[:, None] + np.tile([0.0, np.pi / 2], 4))
    tr = record_drive(robot, drive, seed=seed, noise=noise)
    start = int(round(SETTLE_CYCLES / freq_Hz * robot.loop_hz))
    return {name: record_fits(des, tr, per_leg, start) for name, per_leg in models.items()}


def record_fits(des: Design, traj, models: list[TransmissionModel],
                start: int = 0) -> dict[str, np.ndarray]:
    """Free-run fit (percent, per state) of one model per leg on a recorded run with truth:
    each model runs on the run's calibrated actuator voltages from the true initial state,
    scored from tick ``start`` on. Returns {leg: fits (4,)}."""
    _, v = readings_V(traj, des.adc_offsets_V)
    out = {}
    for i, m in enumerate(models):
        x = leg_states(traj, i)
        xh = m.free_run(process_input(v[:, 2 * i:2 * i + 2]), x[0])
        out[m.leg] = fit_percent(x[start:], xh[start:])
    return out


def feedforward_report(des: Design) -> dict:
    """Solve times and the open-loop tracking error of the feed-forward alone (in air)."""
    from hamrgen.floatloop import FloatLoop

    out: dict = {}
    for key, ffs in des.feedforward.items():
        spec = des.references[key].spec
        loop = FloatLoop(des.loop_matrices())
        loop.m = loop.m.__class__(**{**loop.m.__dict__, "L": np.zeros_like(loop.m.L)})
        r = run_experiment(des, spec.freq_Hz, False, spec.gait, loop=loop)
        e = cycle_metric(r.q, r.q_ref, r.q_ref, r.t_s, spec.freq_Hz)
        out[key] = {"solve_s": [ff.solve_s for ff in ffs],
                    "model_rms_error_um": [ff.model_rms_error_m * 1e6 for ff in ffs],
                    "open_loop_E_track_percent": channel_pair(e)}
    return out


def validation_report(des: Design, progress: Callable[[str], None] | None = None) -> dict:
    say = progress or (lambda s: None)
    say("estimator validation (L = 0, sines, in air and with contact)")
    e_est = estimator_validation(des)
    say("controller validation (trot and pronk, in air and with contact)")
    e_cont, e_track = controller_validation(des)
    say("feed-forward alone (open loop, in air)")
    return {"E_est": e_est, "E_cont": e_cont, "E_track": e_track, "feedforward": feedforward_report(des),
            "cycles": {"settle": SETTLE_CYCLES, "measured": MEASURE_CYCLES}}


def format_tables(ident: dict, val: dict) -> str:
    """Plain-text tables of a report (what `hamrgen design --report` prints)."""
    lines = ["Identification (free-run fit 100(1-NRMSE) %, worst state; modes Hz / damping)"]
    freqs = list(next(iter(ident.values())).get("sine_fit_percent", {}))
    lines.append(f"{'leg':4} {'modes':34} {'multisine':>9} " + " ".join(f"{f + ' Hz':>8}" for f in freqs))
    for leg, e in ident.items():
        modes = ", ".join(f"{m['freq_Hz']:.1f}/{m['damping']:.3f}" for m in e["modes"])
        ms = min(e.get("validation_fit_percent", {"-": float("nan")}).values())
        sf = " ".join(f"{min(e['sine_fit_percent'][f].values()):8.1f}" for f in freqs)
        lines.append(f"{leg:4} {modes:34} {ms:9.1f} {sf}")
    if any("linearisation_fit_percent" in e for e in ident.values()):
        lines.append("the plant's own linearisation (V inputs), same sines: where it is low too, "
                     "a linear model cannot do better")
        for leg, e in ident.items():
            sf = " ".join(f"{min(e['linearisation_fit_percent'][f].values()):8.1f}" for f in freqs)
            lines.append(f"{leg:4} {'':34} {'':9} {sf}")
    if val:
        fr = list(val["E_est"]["air"])
        head = f"{'':22}" + " ".join(f"{f + ' Hz':>13}" for f in fr)
        lines += ["", "Estimator E_est % (swing / lift, worst leg)", head]
        for env in ("air", "contact"):
            row = " ".join(f"{v['swing']:6.1f}/{v['lift']:<6.1f}" for v in val["E_est"][env].values())
            lines.append(f"{env:22}{row}")
        for name in ("E_cont", "E_track"):
            lines += ["", f"Controller {name} % (swing / lift, worst leg)", head]
            for env in ("air", "contact"):
                for gait, per in val[name][env].items():
                    row = " ".join(f"{v['swing']:6.1f}/{v['lift']:<6.1f}" for v in per.values())
                    lines.append(f"{env + ' ' + gait:22}{row}")
        lines += ["", "Feed-forward: solve time (s, max over legs), open-loop E_track % (swing / lift)"]
        for key, ff in val["feedforward"].items():
            e = ff["open_loop_E_track_percent"]
            lines.append(f"{key:14} {max(ff['solve_s']):6.2f} s   {e['swing']:6.1f}/{e['lift']:.1f}")
    return "\n".join(lines)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figures(des: Design, val: dict, outdir: str | Path) -> list[Path]:
    """E_est and E_cont vs stride frequency (paper Figs. 6, 7 analogues) and example traces."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    fr = [float(f) for f in val["E_est"]["air"]]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for a, act in zip(ax, ("swing", "lift")):
        for env, style in (("air", "o-"), ("contact", "s--")):
            a.plot(fr, [v[act] for v in val["E_est"][env].values()], style, label=env)
        a.axhline(10 if act == "swing" else 16, color="grey", lw=0.8, ls=":", label="paper bound")
        a.set(title=f"E_est, {act}", xlabel="stride frequency [Hz]", ylabel="E_est [%]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    paths.append(_save(fig, outdir / "E_est_vs_frequency.png"))
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for a, act in zip(ax, ("swing", "lift")):
        for env in ("air", "contact"):
            for gait in val["E_cont"][env]:
                a.plot(fr, [v[act] for v in val["E_cont"][env][gait].values()],
                       "o-" if env == "air" else "s--", label=f"{gait}, {env}")
        a.axhline(15, color="grey", lw=0.8, ls=":")
        a.axhline(16, color="grey", lw=0.8, ls="-.")
        a.set(title=f"E_cont, {act}", xlabel="stride frequency [Hz]", ylabel="E_cont [%]")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    paths.append(_save(fig, outdir / "E_cont_vs_frequency.png"))
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5))
    f = 20.0 if 20.0 in des.options.freqs_Hz else des.options.freqs_Hz[0]
    for col, contact in enumerate((False, True)):
        r = run_experiment(des, f, contact, None)
        sel = r.t_s >= SETTLE_CYCLES / f
        sel &= r.t_s < (SETTLE_CYCLES + 3) / f
        for row, ch in enumerate((0, 1)):
            a = ax[row, col]
            a.plot(r.t_s[sel] * 1e3, r.q[sel, ch] * 1e6, label="true")
            a.plot(r.t_s[sel] * 1e3, r.q_hat[sel, ch] * 1e6, "--", label="estimate")
            a.set(title=f"FL {'swing' if ch == 0 else 'lift'}, {f:g} Hz, "
                        f"{'contact' if contact else 'air'}", xlabel="t [ms]", ylabel="q [um]")
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
    paths.append(_save(fig, outdir / "estimator_traces.png"))
    if des.references:
        key = next(k for k in des.references if k.startswith("trot")) if any(
            k.startswith("trot") for k in des.references) else next(iter(des.references))
        spec = des.references[key].spec
        r = run_experiment(des, spec.freq_Hz, False, spec.gait)
        sel = (r.t_s >= SETTLE_CYCLES / spec.freq_Hz) & (r.t_s < (SETTLE_CYCLES + 2) / spec.freq_Hz)
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
        for a, ch in zip(ax, (0, 1)):
            a.plot(r.t_s[sel] * 1e3, r.q_ref[sel, ch] * 1e6, "k:", label="reference")
            a.plot(r.t_s[sel] * 1e3, r.q[sel, ch] * 1e6, label="true")
            a.plot(r.t_s[sel] * 1e3, r.q_hat[sel, ch] * 1e6, "--", label="estimate")
            a.set(title=f"FL {'swing' if ch == 0 else 'lift'}: {key} in air", xlabel="t [ms]",
                  ylabel="q [um]")
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
        paths.append(_save(fig, outdir / "controller_traces.png"))
    return paths
