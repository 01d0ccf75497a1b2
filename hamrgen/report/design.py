"""Design reports: the paper's validation experiments on the float loop, tables, figures."""

from __future__ import annotations

from pathlib import Path
from typing import Callable


import matplotlib
import matplotlib.pyplot as plt

from hamrgen.codegen.floatloop import FloatLoop
from hamrgen.design.pipeline import Design
from hamrgen.plant.drives import MEASURE_CYCLES, SETTLE_CYCLES
from hamrgen.sil.experiments import (channel_pair, controller_validation, cycle_metric,
                                     estimator_validation, run_experiment)

def feedforward_report(des: Design) -> dict:
    """Solve times and the open-loop tracking error of the feed-forward alone (in air)."""
    out: dict = {}
    loop = FloatLoop.of(des)
    for key, ffs in des.feedforward.items():
        spec = des.references[key].spec
        r = run_experiment(des, spec.freq_Hz, False, spec.gait, loop=loop, feedback=False)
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
    lines = ["Identification (free-run fit 100(1-NRMSE) %, worst state; modes Hz / damping: the "
             "modes of the identified V-input model (actuator voltage as input), not those of "
             "`hamrgen robot show`)"]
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figures(des: Design, val: dict, outdir: str | Path) -> list[Path]:
    """E_est and E_cont vs stride frequency (paper Figs. 6, 7 analogues) and example traces."""
    matplotlib.use("Agg")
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
    freqs = des.reference_set.freqs_Hz
    f = 20.0 if 20.0 in freqs else freqs[0]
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
