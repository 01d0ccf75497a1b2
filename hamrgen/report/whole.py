"""The whole-robot section of the build report (report.md, report.json's ``whole_robot``)
and its figure: metrics against stride frequency for trot and pronk."""

from __future__ import annotations

from pathlib import Path


FIGURE = "whole_robot.png"


def _median(r: dict) -> str:
    return f" ({r['E_cont_median']:.1f})" if "E_cont_median" in r else ""


def _by_actuator(r: dict) -> str:
    b = r.get("E_cont_by_actuator")
    return f"{b['swing']:.1f} / {b['lift']:.1f}" if b else "-"


def leg_tip_over_bound(doc: dict | None) -> list[tuple[float, float]]:
    """(stride frequency, leg-tip E_est) of each full-robot estimator run over its bound:
    the whole robot's part of the verdict."""
    if not doc or not doc.get("runs"):
        return []
    bound = doc["bounds"]["E_est_leg_tip"]
    return [(r["freq_Hz"], r["E_est_leg_tip_max"]) for r in doc["runs"]
            if r["mode"] == "estimator" and r["E_est_leg_tip_max"] > bound]


def whole_lines(doc: dict | None) -> list[str]:
    """report.md's "Whole robot" section (without the heading)."""
    if not doc or not doc.get("runs"):
        return [f"Not run: {'; '.join((doc or {}).get('notes') or ['no whole-robot stage'])}."]
    b = doc["bounds"]
    est = [r for r in doc["runs"] if r["mode"] == "estimator"]
    ctl = [r for r in doc["runs"] if r["mode"] == "closed-loop"]
    pr = doc["paper_ranges"]
    lines = [
        f"The build's firmware in charge of the whole simulated robot (MuJoCo body on its floor, "
        f"the four transmissions coupled every physics substep), {doc['ticks']:,} ticks in "
        f"{doc['seconds']:g} s, every tick checked against the Python twin: bit-exact "
        f"**{doc['bit_exact']}**, DAC in range **{doc['dac_in_range']}**. Metrics over the last "
        "whole strides after the body settles (docs/sil.md, \"Whole robot\"); "
        f"L_s = {1e3 * ctl[0]['step_length_m'] if ctl else float('nan'):.2f} mm.", "",
        f"Estimator (sine drive on every actuator, L = 0): leg-tip E_est (l^x, l^z through the "
        f"design's kinematics), worst leg, bound {b['E_est_leg_tip']:g} % (paper 6-15 %):", "",
        "| f Hz | " + " | ".join(f"{r['freq_Hz']:g}" for r in est) + " |",
        "|---" * (len(est) + 1) + "|",
        "| leg-tip E_est max % | " + " | ".join(f"{r['E_est_leg_tip_max']:.1f}" for r in est) + " |",
        "| actuator E_est max % | " + " | ".join(f"{r['E_est_max']:.1f}" for r in est) + " |",
        "", f"Controller on the running robot (part of the verdict: E_cont"
        f"{' and E_track' if 'E_track' in b else ''} <= {b['E_cont']:g} %, the worst channel and "
        "seed, and no hold past a hard stop over 10 ms); the paper's "
        f"hardware ranges: trot {pr['trot']['v_mm_per_s'][0]}-{pr['trot']['v_mm_per_s'][1]} mm/s, "
        f"sigma {pr['trot']['sigma'][0]}-{pr['trot']['sigma'][1]}, epsilon "
        f"{pr['trot']['epsilon'][0]}-{pr['trot']['epsilon'][1]}; pronk "
        f"{pr['pronk']['v_mm_per_s'][0]}-{pr['pronk']['v_mm_per_s'][1]} mm/s:", "",
        "| gait | f Hz | v mm/s | BL/s | nu | sigma | epsilon | COT | stride CV | heading deg/s "
        "| E_cont max % (worst seed; median) | E_cont mean swing / lift % | E_track max % "
        "| leg-tip E_est max % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in ctl:
        flag = " **(over)**" if r["E_cont_max"] > b["E_cont"] else ""
        tflag = " **(over)**" if r["E_track_max"] > b.get("E_track", float("inf")) else ""
        lines.append(f"| {r['gait']} | {r['freq_Hz']:g} | {r['v_mm_per_s']:.0f} | {r['v_bl_per_s']:.2f} | "
                     f"{r['nu']:.2f} | {r['sigma']:.2f} | {r['epsilon']:.3f} | {r['cot']:.2f} | "
                     f"{r['stride_speed_cv']:.3f} | {r['heading_drift_deg_per_s']:+.1f} | "
                     f"{r['E_cont_max']:.1f}{flag}{_median(r)} | {_by_actuator(r)} | "
                     f"{r['E_track_max']:.1f}{tflag} | "
                     f"{r['E_est_leg_tip_max']:.1f} |")
    seeds = len((ctl[0].get("seeds") or [None])) if ctl else 0
    if seeds > 1:
        lines += ["", f"Each controller run is made with {seeds} sensor-noise realisations (seeds "
                  f"{', '.join(str(x['seed']) for x in ctl[0]['seeds'])}); the locomotion "
                  "metrics are the first's, E_cont and E_track the worst over them (the running "
                  "robot's E_cont varies from one to the next, most at 50 Hz)."]
    if ctl:
        lines += ["", "E_cont max is the worst of the 8 actuators, the figure judged against the "
                  "bound; E_cont mean is the paper's statistic (its Fig. 7: the mean over the "
                  "four transmissions, swing and lift apart), worst seed."]
    lr = doc.get("long_run")
    if lr and lr.get("windows"):
        w = lr["windows"]
        lb = (b.get("long_run") or {})
        judged = (f"part of the verdict: over the last window actuator E_est <= "
                  f"{lb['E_est']:g} %, leg-tip <= {lb['E_est_leg_tip']:g} %, and at most "
                  f"{lb['drift_pp']:g} points above the first window" if lb else
                  "reported, not part of the verdict")
        lines += ["", f"Long run ({judged}): the estimator experiment at "
                  f"{lr['freq_Hz']:g} Hz for {lr['seconds']:g} s, E_est over 15 strides from each "
                  "time, worst channel. The windows above see a run's first second; an estimate "
                  "that drifts does so over seconds (docs/design.md, \"Anchoring\").", "",
                  "| from | " + " | ".join(f"{x['from_s']:g} s" for x in w) + " |",
                  "|---" * (len(w) + 1) + "|",
                  "| leg-tip E_est max % | " + " | ".join(f"{x['E_est_leg_tip_max']:.1f}" for x in w) + " |",
                  "| actuator E_est max % | " + " | ".join(f"{x['E_est_max']:.1f}" for x in w) + " |"]
    longs = [r for r in doc.get("long_running") or [] if r.get("windows")]
    if longs:
        w = longs[0]["windows"]
        est = all("E_est_max" in x for r in longs for x in r["windows"])
        lb = b.get("long_run") or {}
        judged_est = (f"; the actuators' E_est <= {lb['E_est']:g} % and at most "
                      f"{lb['drift_pp']:g} points above the first window"
                      if est and lb else "")
        lines += ["", f"The running robot over {longs[0]['seconds']:g} s (part of the verdict: over "
                  f"the last window E_cont and E_track <= {b['E_cont']:g} %, worst channel"
                  f"{judged_est}): each gait at {longs[0]['freq_Hz']:g} Hz, seed "
                  f"{longs[0]['seed']}, E_cont / E_track{' / E_est' if est else ''} over 15 "
                  "strides from each time. A gait, a learned term or an estimate that drifts "
                  "does so over seconds.", "",
                  "| gait | " + " | ".join(f"from {x['from_s']:g} s" for x in w) + " | v mm/s |",
                  "|---" * (len(w) + 2) + "|"]
        for r in longs:
            lines.append(f"| {r['gait']} {r['freq_Hz']:g} Hz | " + " | ".join(
                f"{x['E_cont_max']:.1f} / {x['E_track_max']:.1f}"
                + (f" / {x['E_est_max']:.1f}" if est else "") for x in r["windows"])
                + f" | {r['v_mm_per_s']:.0f} |")
    if ctl:
        which = " and ".join(ctl[0].get("integrated") or ["swing", "lift"])
        law = (f"LQR with integral action on the {which} actuators, off on the rig's fixed "
               "floor (`--k-i 0` leaves it out: the paper's law; docs/design.md, "
               "\"Integral action\")"
               if ctl[0].get("integral_action") else
               "LQR without integral action, the paper's law (`--k-i derived` adds it on "
               "the lifts: docs/design.md, \"Integral action\")")
        lines += ["", f"Control law: {law}."]
    held = [r for r in doc["runs"] if (r.get("hard_stop") or {}).get("over_limit")]
    for r in held:
        h = r["hard_stop"]
        lines.append("")
        lines.append(f"* {r['gait']} {r['freq_Hz']:g} Hz: {h['channel']} held past its hard stop "
                     f"for {1e3 * h['held_s']:.1f} ms from t = {h['start_s']:.3f} s (over the 10 ms "
                     "a `hamrgen run` stops at; recorded here with --allow-hard-stop; part of "
                     "the verdict)")
    tips = [(r, f"{r['gait']} {r['freq_Hz']:g} Hz" + (f", {r['seconds']:g} s" if r.get("seconds") else ""))
            for r in list(doc["runs"]) + list(doc.get("long_running") or []) if r.get("tipped_over")]
    if lr and lr.get("tipped_over"):
        tips.append((lr, f"the long run at {lr['freq_Hz']:g} Hz"))
    for r, what in tips:
        t = r["tipped_over"]
        seed = t.get("seed", r.get("seed"))
        seed = "" if seed is None else f", seed {seed}"
        lines += ["", f"* {what}{seed}: the robot tipped over at {t['t_s']:.2f} s, over its "
                  f"{t['edge']} edge ({t['tilt_deg']:.1f} deg against the {t['limit_deg']:.1f} deg "
                  "that takes its centre of mass past its feet"
                  + ("; upright again by the end" if t.get("upright_at_end") else "; still over at the end")
                  + "; part of the verdict: docs/sil.md, \"Tip-over\")"]
    lines += ["", "epsilon is the paper's definition, m g v over the sum of the 8 actuators' "
              "mean i^m V^m (motional current times amplifier-side voltage).",
              "", f"![whole robot]({FIGURE})"]
    return lines + ground_lines(doc.get("ground_range"))


_GROUND_LABELS = {"friction_coefficient": ("mu", ""), "normal_stiffness_N_per_m": ("k", " N/m"),
                  "normal_damping_Ns_per_m": ("b", " N s/m"),
                  "tangential_stiffness_N_per_m": ("k_t", " N/m"),
                  "tangential_damping_Ns_per_m": ("b_t", " N s/m")}


def _ground_cell(cells: list[dict], key: str, fmt: str) -> str:
    return " / ".join("stopped" if "stopped" in c else format(c[key], fmt) for c in cells)


def ground_lines(g: dict | None) -> list[str]:
    """report.md's "Ground range" table: the closed-loop gaits at the floor's plausible
    ends beside the nominal floor (part of the verdict where the document says ``judged``)."""
    if not g or not g.get("rows"):
        return []
    keys = g["range"]["keys"]
    ends = "; ".join(f"{col}: " + ", ".join(
        f"{_GROUND_LABELS.get(k, (k, ''))[0]} {v[col]:g}{_GROUND_LABELS.get(k, (k, ''))[1]}"
        for k, v in keys.items()) for col in g["columns"])
    held = ", ".join(f"`{k}`" for k in g["range"].get("held", {})) or "nothing"
    steps = g.get("substeps") or {}
    step = (" Physics substeps per tick: " + ", ".join(f"{end} {n}" for end, n in steps.items())
            + " (an end with a stiffer or more damped floor runs on a step refined for its "
            "fastest contact motion: docs/plant-model.md, \"The whole robot's step\")."
            if steps else "")
    lines = ["", "### Ground range", "",
             ("Part of the verdict (E_cont and E_track <= 16 %, the worst channel, and no hold "
              "past a hard stop over 10 ms, as on the nominal floor; a run that went unstable "
              "fails): " if g.get("judged") else "Reported, not part of the verdict: ")
             + f"the closed-loop gaits (seed {g['seed']}) on the "
             f"robot with its floor at each end of its plausible range (`[arena]`, "
             f"docs/robot-format.md: friction sourced, stiffness and damping estimates), beside "
             f"the nominal floor's seed-{g['seed']} run. {ends}; held at the nominal: {held}."
             f"{step} Each cell is low / nominal / high; E_cont and E_track are the worst actuator.", "",
             "| gait | f Hz | v mm/s | E_cont max % | E_track max % | sigma |",
             "|---|---|---|---|---|---|"]
    stops = []
    for r in g["rows"]:
        cells = [r[c] for c in g["columns"]]
        lines.append(f"| {r['gait']} | {r['freq_Hz']:g} | {_ground_cell(cells, 'v_mm_per_s', '.0f')} | "
                     f"{_ground_cell(cells, 'E_cont_max', '.1f')} | "
                     f"{_ground_cell(cells, 'E_track_max', '.1f')} | "
                     f"{_ground_cell(cells, 'sigma', '.2f')} |")
        stops += [f"* {r['gait']} {r['freq_Hz']:g} Hz, {c} end: stopped: {r[c]['stopped']}"
                  for c in g["columns"] if "stopped" in r[c]]
    return lines + ([""] + stops if stops else [])


def whole_verdict_lines(doc: dict | None) -> list[str]:
    """The whole robot's lines in the Verdict: its leg-tip E_est, its long run and the
    running robot's E_cont and E_track are part of it (with the other bounds above)."""
    if not doc or not doc.get("runs"):
        return []
    b = doc["bounds"]
    ctl = [r for r in doc["runs"] if r["mode"] == "closed-loop"]
    judged_track = "E_track" in b
    bt = b.get("E_track", b["E_cont"])
    over = [f"{r['gait']} {r['freq_Hz']:g} Hz ({r['E_cont_max']:.1f} / {r['E_track_max']:.1f} %)"
            for r in ctl if r["E_cont_max"] > b["E_cont"] or (judged_track and r["E_track_max"] > bt)]
    within = "part of the verdict" if judged_track else "reported, not part of the verdict"
    line = (f"* whole robot, bit-exact on every tick: **{doc['bit_exact']}**; leg-tip E_est "
            f"within {b['E_est_leg_tip']:g} % (part of the verdict): "
            f"**{not leg_tip_over_bound(doc)}** (worst "
            f"{doc['E_est_leg_tip_max']:.1f} %); the running robot's E_cont"
            f"{' and E_track' if judged_track else ''} within {b['E_cont']:g} % ({within}): "
            f"**{not over}** (worst {doc['E_cont_max']:.1f}"
            + (f" / {max((r['E_track_max'] for r in ctl), default=0.0):.1f}" if judged_track else "")
            + " %)")
    if over:
        line += f"; over (E_cont / E_track, worst seed): {', '.join(over)}"
    for r in doc.get("long_running") or []:
        if len(r.get("windows") or []) > 1:
            w = r["windows"][-1]
            line += (f"; {r['gait']} {r['freq_Hz']:g} Hz from {w['from_s']:g} s: "
                     f"{w['E_cont_max']:.1f} / {w['E_track_max']:.1f} %")
    lr = (doc.get("long_run") or {}).get("windows")
    if lr:
        line += (f"; the long run's E_est from {lr[-1]['from_s']:g} s: actuator "
                 f"{lr[-1]['E_est_max']:.1f} % (first window {lr[0]['E_est_max']:.1f} %), leg tip "
                 f"{lr[-1]['E_est_leg_tip_max']:.1f} %")
    return [line]


def fig_whole(doc: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 4, figsize=(15, 3.6))
    runs = doc["runs"]
    for gait, mk in (("trot", "o-"), ("pronk", "s-")):
        rs = [r for r in runs if r["gait"] == gait and r["mode"] == "closed-loop"]
        if not rs:
            continue
        f = [r["freq_Hz"] for r in rs]
        ax[0].plot(f, [r["nu"] for r in rs], mk, label=gait)
        ax[1].plot(f, [r["sigma"] for r in rs], mk, label=gait)
        ax[2].plot(f, [r["epsilon"] for r in rs], mk, label=gait)
        ax[3].plot(f, [r["E_cont_max"] for r in rs], mk, label=f"E_cont {gait}")
    est = [r for r in runs if r["mode"] == "estimator"]
    if est:
        ax[3].plot([r["freq_Hz"] for r in est], [r["E_est_leg_tip_max"] for r in est], "^--",
                   label="leg-tip E_est (sine)")
    ax[3].axhline(doc["bounds"]["E_cont"], color="r", lw=0.8, ls=":", label="E_cont bound")
    ax[3].axhline(doc["bounds"]["E_est_leg_tip"], color="m", lw=0.8, ls=":", label="E_est bound")
    for a, title in zip(ax, ("normalised speed nu", "step effectiveness sigma",
                             "locomotion economy epsilon", "worst E_cont / leg-tip E_est, %")):
        a.set_title(title, fontsize=10)
        a.set_xlabel("stride frequency, Hz")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    ax[0].axhline(1.0, color="k", lw=0.6, ls=":")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
