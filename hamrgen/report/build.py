"""``hamrgen build``'s report: ``report.json``, ``report.md`` and the PNG figures."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen._version import __version__
from hamrgen.design.guard import GUARDED, stop_guards
from hamrgen.design.references import reference_key
from hamrgen.plant.from_robot import robot_params
from hamrgen.plant.drives import voltage_frequency_response
from hamrgen.report.whole import leg_tip_over_bound, whole_lines, whole_verdict_lines
from hamrgen.whole.validation import (hard_stop_over_limit, long_run_over_bound,
                                      running_robot_over_bound, tipped_over_lines)
from hamrgen.sil.experiments import BOUNDS, LONG_RUN_BOUNDS
from hamrgen.tuning import REPLICAS as SEARCH_REPLICAS

#: Fixed-minus-float budget per metric, percentage points.
FIXED_FLOAT_BUDGET_PP = 1.0
#: Frequency-response figure: periods in ticks (f = loop_hz / P, whole periods per run).
FR_PERIODS_TICKS = (500, 250, 125, 83, 62, 50, 42, 36, 32, 30, 28, 27, 26, 25, 24, 23, 22,
                    21, 20, 18, 16, 14, 12)


def _leaves(tree, path=()):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, path + (k,))
    else:
        yield path, tree


def checks(sil: dict, whole: dict | None = None) -> dict:
    """Acceptance checks of the SIL results: bounds, fixed-minus-float, bit-exactness.

    ``whole``: the whole-robot stage's document, when it ran. Its full-robot estimator
    experiment (leg-tip E_est against its bound, the paper's 6-15 %), its long run (the
    estimate over the last 15 strides of 30 s and its drift: ``long_run_over_bound``) and
    its DAC range are part of the verdict, and so are the running robot's E_cont and
    E_track (worst channel and seed, bound 16 %: issue 23), a hold past a hard stop
    longer than ``hamrgen run`` allows and a tip-over in any of those experiments. The ground range's
    runs are reported beside it.

    ``over_bounds`` and ``over_budget`` name each failing metric and its margin, one line
    each (what ``hamrgen build`` prints when the verdict fails)."""
    over = []
    for f, val in leg_tip_over_bound(whole):
        bound = whole["bounds"]["E_est_leg_tip"]
        over.append(f"E_est_leg_tip.whole.{f:g} = {val:.2f} % > {bound:g} % "
                    f"(by {val - bound:.2f} points)")
    over += long_run_over_bound(whole)
    over += running_robot_over_bound(whole)
    over += hard_stop_over_limit(whole)
    over += tipped_over_lines(whole)
    for metric, envs in BOUNDS.items():
        for path, val in _leaves(sil["fixed"][metric]):
            env, side = path[0], path[-1]
            bound = envs[env][side]
            if val > bound:
                over.append(f"{metric}.{'.'.join(path)} = {val:.2f} % > {bound:g} % "
                            f"(by {val - bound:.2f} points)")
    diffs = [((m, *path), v) for m in ("E_est", "E_cont")
             for path, v in _leaves(sil["fixed_minus_float"][m])]
    worst = max(abs(v) for _, v in diffs)
    # The arithmetic is judged on the same input (the float loop on the fixed runs' own ADC
    # counts) against the budget; the closed-loop difference (two runs of the plant) against
    # the budget or its own spread over the realisations, whichever is larger: two closed
    # loops whose estimates agree to 0.001 % on the same input can still part by more than
    # a point in one metric (issue 23). An older sil.json without them: the budget alone.
    same = sil.get("fixed_minus_float_same_input")
    spread = sil.get("fixed_minus_float_spread_pp") or {}
    over_budget = []
    for path, v in diffs:
        name = ".".join(path)
        allowed = FIXED_FLOAT_BUDGET_PP
        node = spread
        for p in path:
            node = node.get(p, {}) if isinstance(node, dict) else {}
        if same is not None and isinstance(node, float):
            allowed = max(allowed, node)
        if abs(v) > allowed:
            over_budget.append(f"fixed - float {name} = {v:+.2f} points, beyond the +-{allowed:.2f} "
                               f"point budget (by {abs(v) - allowed:.2f} points)")
    worst_same = None
    if same is not None:
        same_diffs = [(f"{m}.{'.'.join(path)}", v) for m in ("E_est", "E_cont")
                      for path, v in _leaves(same[m])]
        worst_same = max(abs(v) for _, v in same_diffs)
        over_budget += [f"fixed - float on the same input {name} = {v:+.2f} points, beyond the "
                        f"+-{FIXED_FLOAT_BUDGET_PP:g} point budget (by "
                        f"{abs(v) - FIXED_FLOAT_BUDGET_PP:.2f} points)"
                        for name, v in same_diffs if abs(v) > FIXED_FLOAT_BUDGET_PP]
    return {"within_bounds": not over, "over_bounds": over,
            "max_abs_fixed_minus_float_pp": worst,
            "max_abs_fixed_minus_float_same_input_pp": worst_same,
            "fixed_minus_float_within_budget": not over_budget,
            "over_budget": over_budget,
            "bit_exact": bool(sil["bit_exact"]),
            "dac_in_range": bool(sil["dac_in_range"]) and bool((whole or {}).get("dac_in_range", True))}


def failed_metric_lines(checks: dict) -> list[str]:
    """One line per metric that fails the verdict (outside its bound, or fixed-float over
    budget), with its margin; empty when the verdict holds."""
    lines = list(checks.get("over_bounds", []))
    if not checks.get("fixed_minus_float_within_budget", True):
        lines += checks.get("over_budget") or [
            f"largest |fixed - float| = {checks['max_abs_fixed_minus_float_pp']:.2f} points > "
            f"{FIXED_FLOAT_BUDGET_PP:g} point budget"]
    return lines


def _limit_line(entry) -> str:
    """A physical-limit entry of the design report: a string, or a dict with ``name``,
    ``value``, ``unit``, ``against``, ``verdict`` and ``text`` (each optional)."""
    if not isinstance(entry, dict):
        return str(entry)

    def num(v):
        if not isinstance(v, float):
            return str(v)
        text = f"{v:.4g}"
        if 0 < abs(v) < 1 and float(text) == 1:   # 0.99999 is not "1": as many digits as it takes
            text = next(t for t in (f"{v:.{d}f}" for d in range(5, 16)) if float(t) != 1)
        return text

    text = str(entry.get("name") or entry.get("text") or "limit")
    if entry.get("value") is not None:
        unit = entry.get("unit")
        text += f": {num(entry['value'])}" + (f" {unit}" if unit not in (None, "", "-") else "")
    if entry.get("against") is not None:
        text += f" against {num(entry['against'])}"
    if entry.get("verdict") is not None:
        text += f": **{entry['verdict']}**"
    if entry.get("name") and entry.get("text"):
        text += f" ({entry['text']})"
    return text


def verdict_lines(doc: dict) -> list[str]:
    """The Verdict section of report.md (without its heading)."""
    c = doc["checks"]
    failed = failed_metric_lines(c)
    ok = c["bit_exact"] and c["dac_in_range"] and not failed
    if ok:
        head = "**Verdict: passed.**"
    elif not (c["bit_exact"] and c["dac_in_range"]):
        head = "**Verdict: failed**: the firmware does not match its twin (`hamrgen build` exit 1)."
    else:
        head = (f"**Verdict: failed**: {len(failed)} metric{'s' if len(failed) != 1 else ''} "
                "outside the bounds or the fixed-float budget (`hamrgen build` exit 3).")
    lines = [head, "",
             f"* bit-exact (compiled C = Python twin on every SIL tick): **{c['bit_exact']}** "
             f"({doc['ticks_simulated']:,} robot-ticks, {doc['sil']['mismatched_ticks']} mismatched)",
             f"* every E_est / E_cont within the paper's bounds: **{c['within_bounds']}**"
             + ("" if c["within_bounds"] else f", {len(c['over_bounds'])} outside:")]
    lines += [f"  * {x}" for x in c["over_bounds"]]
    budget_ok = c["fixed_minus_float_within_budget"]
    same = c.get("max_abs_fixed_minus_float_same_input_pp")
    lines.append(f"* largest |fixed - float| metric difference: {c['max_abs_fixed_minus_float_pp']:.2f} "
                 f"percentage points between the closed loops (budget {FIXED_FLOAT_BUDGET_PP:g}, "
                 "or 3 standard errors of the paired difference over the realisations where "
                 "larger)" + (f", {same:.2f} on the same input (budget {FIXED_FLOAT_BUDGET_PP:g})"
                              if same is not None else "")
                 + ("" if budget_ok else ", over budget:"))
    if not budget_ok:
        lines += [f"  * {x}" for x in failed[len(c["over_bounds"]):]]
    lines.append("* estimate fixed vs float on the same input: "
                 f"{doc['fixed_vs_float']['max_dq_percent_p2p']:.3f} % of peak-to-peak")
    lines.append(f"* DAC outputs within limits: {c['dac_in_range']}; ticks on which the innovation "
                 f"gate held a transmission in the nominal experiments: {doc['sil']['gated_ticks']}")
    lines += whole_verdict_lines(doc.get("whole_robot"))
    limits = doc.get("limits")
    if limits:
        lines += ["", "### Physical limits", ""] + [f"* {_limit_line(e)}" for e in limits]
        tuning = doc.get("tuning") or {}
        guard = (tuning.get("resolved") or {}).get("stop_guard")
        lines += [f"* **{x}**" for x in limits_met(c, limits, guard,
                                                   (tuning.get("stop_guard") or {}).get("references"),
                                                   tuning.get("stop_guard_choice"))]
    return lines


#: A drive use at or above this share of the range means the references ask for all the
#: actuators can give (the feed-forward saturates somewhere in the stride).
DRIVE_SATURATED = 0.95


def limits_met(checks: dict, limits: list, stop_guard: str | None = None,
               guarded: list[str] | None = None, choice: dict | None = None) -> list[str]:
    """For a failed verdict: which physical limit each failing metric ran into. E_est
    fails on the sensing (signal per tick against its noise); E_cont on the drive when the
    feed-forward of that metric's own reference already uses the whole range; anything
    else is named as a shortfall of the design, not of the physics. ``stop_guard``: the
    design's option, and ``guarded`` the references it acts on (None: every one); a
    reference it does not act on that held a lift past its stop gets the option that
    pushes it back, and ``choice`` (``stop_guard = "auto"``'s record,
    :mod:`hamrgen.whole.guard_choice`) says why the default's runs did not choose it."""
    by = {e.get("name", "").split(" (")[0]: e for e in limits if isinstance(e, dict)}
    sensing = next((e for k, e in by.items() if k.startswith("sensing")), None)
    floor = next((e for k, e in by.items() if k.startswith("estimation floor")), None)
    drive = next((e for k, e in by.items() if k.startswith("drive")), None) or {}
    per_ref = drive.get("per_reference") or {}
    out = []
    failed = checks.get("over_bounds", [])
    est_failed = [x for x in failed if x.startswith("E_est")]
    if est_failed and floor is not None:
        # a sensing limit only where the optimal filter's own error at this noise exceeds
        # the bound; else the estimator falls short of what the sensing allows
        bounds = [float(m.group(1)) for x in est_failed if (m := re.search(r"> ([\d.]+) %", x))]
        if bounds and floor["value"] > min(bounds):
            out.append(f"E_est out of bounds: limited by the sensing, {floor.get('text', '')} "
                       f"(bound {min(bounds):g} %)")
        else:
            out.append(f"E_est out of bounds: no physical limit met: {floor.get('text', '')}, "
                       "below the bound: a shortfall of the design")
    elif est_failed and sensing:
        out.append(f"E_est out of bounds: limited by the sensing, {sensing.get('text', '')}")
    running: dict[tuple, list[str]] = {}   # one line per reference: its failing figures
    for line in failed:
        run = re.match(r"(E_cont|E_track|hard_stop|tipped)\.whole\.(trot|pronk)\.([\d.]+)Hz", line)
        if run:   # grouped by reference and the failing channel's kind of actuator
            kind = re.search(r"\.(swing|lift)(?: =| held)", line)
            running.setdefault((run.group(2), run.group(3), kind and kind.group(1)),
                               []).append(line.split(" =")[0])
            continue
        if line.startswith("hard_stop.whole."):
            # the estimator experiments run open loop (L = 0): the operator's sine and the
            # body's standing load, not a controller, put the lift on its stop
            out.append(f"{line.split(' =')[0]}: limited by the stroke, the estimator "
                       "experiment's open-loop sine on top of the body's standing load drives "
                       "the lift past its hard stop (robot show: the standing share of the drive)")
            continue
        m = re.match(r"E_cont\.(\w+)\.(\w+)\.([\d.]+)\.(\w+)", line)
        if not m:
            continue
        metric, key = line.split(" =")[0], f"{m.group(2)}-{m.group(3)}Hz"
        ref = per_ref.get(key)
        if ref is not None:   # the failing actuator kind's own drive (older reports: the worst)
            ref = (ref.get("by_actuator") or {}).get(m.group(4), ref)
        if ref is None and not per_ref and drive.get("value", 0) >= DRIVE_SATURATED:
            ref = {"use": drive["value"], "channel": None}   # a report without per-reference figures
        if ref is not None and ref["use"] >= DRIVE_SATURATED:
            where = f"drives {ref['channel']} to" if ref["channel"] else "uses"
            head = drive.get("headroom_V")
            out.append(f"{metric}: limited by the drive, the feed-forward of {key} {where} "
                       f"{100 * ref['use']:.0f} % of the "
                       + (f"{head:g} V " if head else "") + "range about u_0")
        elif ref is not None:
            out.append(f"{metric}: no physical limit met (the feed-forward of {key} uses "
                       f"{100 * ref['use']:.0f} % of the drive range): a shortfall of the design")
        elif sensing:
            out.append(f"{metric}: limited by the estimate it tracks, {sensing.get('text', '')}")
    def unguarded(key: str) -> bool:   # built without the guard on reference ``key``
        return stop_guard is not None and (stop_guard not in GUARDED
                                           or (guarded is not None and key not in guarded))

    def hint(kind: str | None, key: str) -> str:
        # "lift" guards the lifts, "both" the swings too (design/guard.py's GUARDED); a
        # design that guards other references keeps its setting unless this hold needs more
        if kind not in ("lift", "swing"):
            return ""
        opt = "both" if stop_guard == "both" or kind == "swing" else "lift"
        kept = stop_guard not in GUARDED or stop_guard == opt
        refs = ",".join((list(guarded or []) if stop_guard in GUARDED else []) + [key])
        return (f"; a {kind} held past its stop: `--stop-guard {opt} --stop-guard-refs {refs}` "
                "pushes it back on this reference"
                + (" without touching the others" if kept else
                   f" (and guards the {'swings' if opt == 'both' else 'lifts'} of the others too)")
                + _not_chosen(choice, key)
                + " (docs/design.md, \"The stop guard\", measured on the default robot "
                "and its variants)")
    for (gait, freq, kind), metrics in running.items():
        key = reference_key(gait, float(freq))
        held = unguarded(key) and any(m.startswith("hard_stop.") for m in metrics)
        out.append(_running_robot_limit(metrics, gait, freq, kind, per_ref)
                   + (hint(kind, key) if held else ""))
    return out


def _seeds(choice: dict) -> str:
    seeds = choice["seeds"]
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def _not_chosen(choice: dict | None, key: str) -> str:
    """Why ``stop_guard = "auto"`` left reference ``key`` to the law ("" if not asked)."""
    if not choice:
        return ""
    t = (choice.get("trials") or {}).get(key)
    head = f"; the default's choice (auto, {_seeds(choice)}) "
    if t is None:
        return head + "did not run it (its body does not fly)"
    if "law_failed" in t:
        return head + f"left it to the law: a run under the law went unstable ({t['law_failed']})"
    if "guarded" not in t:
        return (head + f"left it to the law: its runs held a lift {t['law_hold_ms']:g} ms at most, "
                f"within {choice.get('limit_ms', 10):g} ms")
    if "guard_failed" in t:
        return head + f"left it to the law: guarded, a run failed ({t['guard_failed']})"
    return (head + f"left it to the law: guarded, its runs held a stop "
            f"{t['guard_any_hold_ms']:g} ms with E_track "
            f"{t['guard_E_track']:g} % (the law: a lift {t['law_hold_ms']:g} ms, "
            f"{t['law_E_track']:g} %)")


def _share(x: float) -> str:
    """A share of the drive range in percent: whole percents, one decimal within a percent
    of the whole range (so 1.004 does not print as the 100 % it exceeds)."""
    return f"{100 * x:.1f} %" if 0.99 <= x <= 1.01 else f"{100 * x:.0f} %"


def _running_robot_limit(metrics: list[str], gait: str, freq: str, kind: str | None,
                         per_ref: dict) -> str:
    """What a reference's failing running-robot figures ran into: the drive when the
    feed-forward of that reference already uses the whole range on the failing channel's
    kind of actuator (nothing is left to carry the load with), or when carrying the body's
    weight in stance at the reference would take more than the range (``with_weight``,
    docs/design.md "The body's weight on the stance legs"); else no physical limit: the
    controller falls short (issue 23: a controller shortfall is not a physical limit)."""
    key = f"{gait}-{freq}Hz"
    ref = per_ref.get(key)
    if ref is not None and kind:
        ref = (ref.get("by_actuator") or {}).get(kind, ref)
    names = ", ".join(metrics)
    weight = ref.get("with_weight") if ref is not None else None
    carried = (f"; carrying the body's weight in stance at the reference would take "
               f"{_share(weight)} ({ref['with_weight_channel']})") if weight is not None else ""
    if ref is not None and ref["use"] >= DRIVE_SATURATED:
        return (f"{names}: limited by the drive, the feed-forward of {key} drives "
                f"{ref['channel']} to {100 * ref['use']:.0f} % of the range about u_0{carried}: "
                "no drive is left to carry the body's load and the landing")
    if weight is not None and weight > 1.0:
        return (f"{names}: limited by the drive, carrying the body's weight in stance at the "
                f"reference {key} would take {ref['with_weight_channel']} to "
                f"{_share(weight)} of the range about u_0 (the feed-forward alone: "
                f"{100 * ref['use']:.0f} %)")
    use = (f" (the feed-forward of {key} uses {100 * ref['use']:.0f} % of the drive range"
           + (f", {_share(weight)} with the body's weight carried in stance" if weight is not None else "")
           + ")") if ref else ""
    return (f"{names}: no physical limit met{use}: a shortfall of the controller, which "
            "sees only its own actuators' signals while the body loads the legs "
            "(docs/design.md, \"What the learned term trades\")")


#: the libraries whose versions move a build's figures (MuJoCo the whole robot's contact,
#: numpy/scipy/control the design, CasADi the feed-forward); recorded in report.json
VERSIONED = ("mujoco", "numpy", "scipy", "control", "casadi")


def library_versions() -> dict[str, str]:
    """The installed versions of VERSIONED ("not installed" where one is missing)."""
    from importlib import metadata
    out = {}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def report_document(des, core, ident: dict, sil: dict, bench: dict, how: dict,
                    limits: list | None = None) -> dict:
    """report.json; ``limits``: the design report's physical limits (``Physical limits``
    in the Verdict), included when given."""
    doc = {
        "format": "hamrgen.report/1", "generator": f"hamrgen {__version__}",
        "versions": library_versions(),
        "robot": des.robot.name, "loop_hz": des.robot.loop_hz,
        "design_sha256": core.design_hash,
        "E_est": sil["fixed"]["E_est"], "E_cont": sil["fixed"]["E_cont"],
        "E_track": sil["fixed"]["E_track"],
        "float": {"E_est": sil["float"]["E_est"], "E_cont": sil["float"]["E_cont"],
                  "E_track": sil["float"]["E_track"]},
        "fixed_vs_float": {"max_dq_percent_p2p": sil["max_dq_percent_p2p"],
                           "difference_pp": sil["fixed_minus_float"]},
        "bit_exact": bool(sil["bit_exact"]), "ticks_simulated": int(sil["ticks_simulated"]),
        "sil": {"replicas": sil["replicas"], "mismatched_ticks": sil["mismatched_ticks"],
                "dac_in_range": sil["dac_in_range"], "seconds": sil.get("seconds"),
                "gated_ticks": sil.get("gated_ticks")},
        "firmware": {"flash_bytes": bench.get("flash_bytes"), "ram_bytes": bench.get("ram_bytes"),
                     "flash_tables_bytes": bench.get("flash_tables_bytes"),
                     "flash_code_bytes": bench.get("flash_code_bytes"),
                     "instructions_per_tick": _headline_ipt(bench),
                     "instructions_per_tick_max": _headline_max(bench),
                     "instructions_per_tick_source": ("PIL mean at -O2 on the recorded streams"
                                                      if (bench.get("pil") or {}).get("images")
                                                      else "not measured (no PIL run)"),
                     "references": [r["key"] for r in core.refs], "notes": bench.get("notes", [])},
        "pil": _without_key(bench.get("pil")),
        "whole_robot": _without_key(bench.get("whole")),
        "identification": ident,
        "tuning": {**des.tuning, "resolved": dataclasses.asdict(des.options),
                   "anchor": anchor_document(des), "learning": learning_document(des),
                   "stop_guard": stop_guard_document(des),
                   "landing": (getattr(des, "landing_ticks", None)
                               if getattr(getattr(des, "options", None), "landing_clip", False)
                               else None)},
        "checks": checks(sil, bench.get("whole")),
    }
    if limits:
        doc["limits"] = list(limits)
    return doc


def _headline_ipt(bench: dict) -> dict:
    """Instructions per tick per target: the PIL mean at -O2 on the recorded streams when
    the PIL stage ran (else None)."""
    pil = bench.get("pil") or {}
    out = {c: bench.get("instructions_per_tick", {}).get(c) for c in ("cortex-m4", "cortex-m3")}
    for im in pil.get("images") or []:
        if im["opt"] == "-O2":
            out[im["target"]] = round(im["instructions"]["mean"])
    return out


def _headline_max(bench: dict) -> dict:
    """The worst tick per target at -O2 when the PIL stage ran: over the recorded streams
    (``realistic``), over the adversarial ones (``adversarial``) and the bound over both
    (``max``); {} without a PIL run."""
    out: dict = {}
    for im in (bench.get("pil") or {}).get("images") or []:
        i = im["instructions"]
        if im["opt"] == "-O2" and "max_adversarial" in i:
            out[im["target"]] = {"realistic": i["max_realistic"], "adversarial": i["max_adversarial"],
                                 "max": i["max"]}
    return out


def _without_key(stage: dict | None) -> dict | None:
    """A stage's document (pil.json, whole.json) for report.json, without its cache key."""
    if not stage:
        return None
    return {k: v for k, v in stage.items() if k != "key"}


def pil_lines(pil: dict | None) -> list[str]:
    """The PIL table of report.md (the headline per-tick cost)."""
    if not pil or not pil.get("images"):
        return [f"No processor-in-the-loop figures: {'; '.join((pil or {}).get('notes') or ['not run'])}."]
    out = [f"Processor-in-the-loop: {pil['ticks']} recorded ticks ({pil['nominal_streams']} SIL "
           f"experiment streams and {pil['fault_streams']} fault-campaign streams with "
           f"{pil['missed_ticks']} missed ticks; {pil['subsample']}) replayed through each "
           "image under QEMU; every DAC count and telemetry byte compared with the host build "
           f"(host replay vs the closed-loop SIL run: {pil['host_vs_sil_mismatches']} mismatches). "
           "Per-tick cost of `hamr_ctrl_missed` + `hamr_ctrl_step` in emulated instructions "
           f"(QEMU `-icount shift={pil['icount_shift']}`): QEMU counts instructions, not cycles.", "",
           f"Mean and median are over the recorded streams; beside their maximum (realistic max) "
           f"the stage replays {pil.get('adversarial_streams', 0)} adversarial streams "
           f"({pil.get('adversarial_ticks', 0)} ticks: ADC rails at 0 and full scale, full-range "
           "16-bit counts, missed ticks, the first tick with a command and every gate open; "
           "their expected DAC and telemetry are the Python twin's, compared like the rest). "
           "The worst case for a real-time budget is the larger of the two maxima.", "",
           "| target | gcc | mismatches | mean | median | realistic max | adversarial max | worst tick |",
           "|---|---|---|---|---|---|---|---|"]
    for im in pil["images"]:
        i = im["instructions"]
        real = i.get("max_realistic", i["max"])
        adv = i.get("max_adversarial")
        out.append(f"| {im['target']} | {im['opt']} | {im['mismatches']} | {i['mean']:.0f} | "
                   f"{i['median']:.0f} | {real} | {'-' if adv is None else adv} | "
                   f"{i['max']} ({im['worst_tick']}) |")
    if pil.get("figure"):
        out += ["", f"![PIL instructions per tick]({pil['figure']})"]
    return out


def casadi_lines(cas: dict | None) -> list[str]:
    """The CasADi comparison of report.md, on the PIL's recorded streams."""
    if not cas or not cas.get("rows"):
        return []
    hc = cas["host_check"]
    out = [f"CasADi comparison on the same recorded streams: CasADi-generated C of the same tick "
           f"IR in float and double against the fixed-point core, {cas['opt']}, on {cas['ticks']} "
           f"stepped ticks of {cas['streams']} streams ({cas['subsample']}); mean / median / max "
           f"emulated instructions per tick (QEMU `-icount shift={cas['icount_shift']}`: "
           "instructions, not cycles). CasADi's measured span: " + cas["measured_span"] + ". "
           f"Its double build on the host gives the float core's DAC counts on "
           f"{cas['ticks'] - hc['ticks_differ']} of {cas['ticks']} ticks (max difference "
           f"{hc['max_abs_diff_counts']} counts).", "",
           "| implementation | target | mean | median | max | flash B (tables apart) | RAM B | "
           "max \\|DAC - fixed-point DAC\\| (counts) |", "|---|---|---|---|---|---|---|---|"]
    for r in cas["rows"]:
        name = r["name"] + ("" if r["precision"] == "fixed" else f" ({r['fpu']})")
        diff = "-" if r["precision"] == "fixed" else str(r["max_abs_vs_fixed"])
        out.append(f"| {name} | {r['target']} | {r['mean']:.0f} | {r['median']:.0f} | {r['max']} | "
                   f"{r['flash_bytes']} | {r['ram_bytes']} | {diff} |")
    ratios = cas.get("ratios") or {}
    if ratios:
        out += ["", "; ".join(f"{k.replace('cortex-m', 'Cortex-M', 1)} = {v:.2f}"
                              for k, v in ratios.items()) + " (mean instructions per tick)."]
    return out


def _table(tree_fixed: dict, tree_float: dict, rows: list[tuple[str, tuple]]) -> list[str]:
    freqs = list(_get(tree_fixed, rows[0][1]).keys())
    head = "| experiment | " + " | ".join(f"{f} Hz" for f in freqs) + " |"
    out = [head, "|---" * (len(freqs) + 1) + "|"]
    for label, path in rows:
        a, b = _get(tree_fixed, path), _get(tree_float, path)
        cells = [f"{a[f]['swing']:.1f} / {a[f]['lift']:.1f} ({a[f]['swing'] - b[f]['swing']:+.2f} / "
                 f"{a[f]['lift'] - b[f]['lift']:+.2f})" for f in freqs]
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    return out


def _get(tree, path):
    for p in path:
        tree = tree[p]
    return tree


def markdown(doc: dict, figures: list[str], how: dict) -> str:
    fw = doc["firmware"]
    gaits = list(doc["E_cont"]["air"].keys())
    lines = [f"# hamrgen build: robot '{doc['robot']}'", "",
             f"Generated by {doc['generator']} from design `{doc['design_sha256'][:16]}`; loop "
             f"{doc['loop_hz']:g} Hz. Stages: " + ", ".join(f"{k} {v}" for k, v in how.items()) + "."
             + (" Built with " + ", ".join(f"{k} {v}" for k, v in doc["versions"].items()) + "."
                if doc.get("versions") else ""),
             "", "## Verdict", ""]
    lines += verdict_lines(doc)
    lines += ["",
             "## Estimator and controller (SIL, fixed-point C in the loop)", "",
             f"Percent, swing / lift, worst leg; mean over {doc['sil']['replicas']} noise realisations "
             "of the paper's 15-cycle metric; in brackets fixed minus float (same plant and seed).", ""]
    rows = [(f"E_est {env}", ("E_est", env)) for env in ("air", "contact")]
    rows += [(f"E_cont {env} {g}", ("E_cont", env, g)) for env in ("air", "contact") for g in gaits]
    rows += [(f"E_track {env} {g}", ("E_track", env, g)) for env in ("air", "contact") for g in gaits]
    fixed = {"E_est": doc["E_est"], "E_cont": doc["E_cont"], "E_track": doc["E_track"]}
    lines += _table(fixed, doc["float"], rows)
    lines += ["", "E_track is the true tracking error (true vs desired), which the paper could not "
              "measure. Controller experiments with contact put the surface 10 % of the leg tip's "
              "vertical stroke above its lowest point (docs/design.md, \"Contact experiments\").", "",
              "## Whole robot (MuJoCo body, firmware in charge)", ""]
    lines += whole_lines(doc.get("whole_robot"))
    # without the cross-compiler the stage measures nothing: say so and why, not "None B"
    why = "; ".join(fw["notes"]) or "the benchmarks stage did not run"
    size = lambda key: _bytes(fw.get(key), why)  # noqa: E731
    lines += ["", "## Firmware (Cortex-M)", "",
              "| figure | value |", "|---|---|",
              f"| flash, total (code + tables) | {size('flash_bytes')} |",
              f"| flash, code | {size('flash_code_bytes')} |",
              f"| flash, reference/feed-forward tables ({len(fw['references'])} references) | "
              f"{size('flash_tables_bytes')} |",
              f"| RAM (static) | {size('ram_bytes')} |"]
    lines += [""] + pil_lines(doc.get("pil"))
    lines += [""] + casadi_lines((doc.get("pil") or {}).get("casadi"))
    for note in fw["notes"]:
        lines.append(f"\nNote: {note}")
    lines += ["", "## Tuning", ""] + tuning_lines(doc.get("tuning", {})) + search_vs_validation(doc)
    lines += ["", "## Identification", ""] + identification_lines(doc["identification"])
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    lines += ["", "`firmware/` builds on its own (`make -C firmware`; `make -C firmware bench` "
              "runs the Cortex-M images under QEMU) and drops into an on-board firmware tree: "
              "the target provides the five functions of `hamr_hal.h`.", ""]
    return "\n".join(lines)


def _bytes(value: int | None, why: str) -> str:
    """A size in bytes, or "not measured" and the reason when the stage had no tool."""
    return f"{value} B" if value is not None else f"not measured ({why})"


def anchor_document(des) -> dict | None:
    """The anchoring's derived thresholds (docs/design.md, "Anchoring"), per leg."""
    if not getattr(des, "anchoring", False):   # a design without it (or a stand-in)
        return None
    return {"fraction": des.options.anchor_fraction, "sigmas": des.options.anchor_sigmas,
            "latch_ticks": getattr(des, "anchor_latch_ticks", 0),
            "innovation_limit_V": np.round(des.anchor_innovation_V, 3).tolist(),
            "idle_lift_um": np.round(1e6 * des.anchor_idle_m, 2).tolist(),
            "reference_lift_um": {k: np.round(1e6 * des.anchor_threshold_m(k), 2).tolist()
                                  for k in sorted(des.feedforward)}}


def learning_document(des) -> dict | None:
    """The learning term's derived constants (docs/design.md, "A stride-phase learning
    feed-forward"): per reference its harmonics and worst convergence figure."""
    if not getattr(des, "learning", False):
        return None
    return {"actuators": des.options.learning, "cut_Hz": round(des.learning_cut_Hz, 3),
            "cut_from": "option" if des.options.learn_cut_Hz is not None else "the body's slowest mode",
            "tau_body_s": round(des.learning_tau_body_s, 4),
            "references": {k: {"learned": des.learning_plan(k).learned,
                               "harmonics": des.learning_plan(k).harmonics,
                               "rho": round(des.learning_plan(k).rho, 4)}
                           for k in sorted(des.references)}}


def stop_guard_document(des) -> dict | None:
    """The stop guard's derived constants (docs/design.md, "The stop guard"), per leg and
    guarded actuator: the references' envelope, the stop margin and the gain."""
    # "off", or "auto" not resolved (a design made below the whole robot's choice): no guard
    if getattr(getattr(des, "options", None), "stop_guard", "off") not in GUARDED:
        return None
    legs = {}
    for i, leg in enumerate(des.robot.legs):
        for g in stop_guards(des, i):
            legs[f"{leg}.{'swing' if g.actuator == 0 else 'lift'}"] = {
                "envelope_um": [round(g.lo_m * 1e6, 1), round(g.hi_m * 1e6, 1)],
                "stop_um": round(g.stop_m * 1e6, 1), "margin_um": round(g.margin_m * 1e6, 2),
                "gain_V_per_um": round(g.gain_V_per_m * 1e-6, 3)}
    return {"actuators": des.options.stop_guard, "guards": legs,
            "references": (sorted(k for k in des.references if des.stop_guard_on(k))
                           if des.stop_guard_per_reference else None)}


def validated_worst(doc: dict) -> tuple[float, str] | None:
    """The validation's worst metric / bound over E_est and E_cont (the fixed-point SIL,
    every realisation), as the tuning search scores its candidates."""
    worst = None
    for metric in ("E_est", "E_cont"):
        for path, val in _leaves(doc.get(metric) or {}):
            bound = BOUNDS[metric][path[0]][path[-1]]
            if worst is None or val / bound > worst[0]:
                worst = (val / bound, f"{metric}.{'.'.join(path)} = {val:.2f} %")
    return worst


def search_vs_validation(doc: dict) -> list[str]:
    """One line: the search's score of the chosen design (its realisations) beside the
    validation's (more realisations): the two can name different worst metrics, and a
    candidate the search passed can fail the validation (issue 23)."""
    t = doc.get("tuning") or {}
    val = validated_worst(doc)
    if t.get("chosen_objective") is None or val is None:
        return []
    s_pass, v_pass = t["chosen_objective"] <= 1.0, val[0] <= 1.0
    return ["", f"Search against validation: the search scored the chosen design "
            f"{t['chosen_objective']:.3f} of its bounds (worst {t['chosen_worst']}; "
            f"{SEARCH_REPLICAS} noise realisations per experiment), the validation above "
            f"{val[0]:.3f} (worst {val[1]}; {(doc.get('sil') or {}).get('replicas', '?')} "
            "realisations)" + ("." if s_pass == v_pass else
                               ": **they disagree on the bounds** (the search's realisations "
                               "are fewer; the verdict is the validation's).")]


def choice_line(ch: dict) -> str:
    """``stop_guard = "auto"``'s choice and its evidence, one paragraph."""
    trials = ch.get("trials") or {}
    if not trials:
        return f"Stop guard chosen from the robot's runs (auto): none ({ch.get('note', 'no runs')})."

    def side(t: dict, pre: str) -> str:
        if f"{pre}failed" in t:
            return f"failed ({t[pre + 'failed']})"
        # the law's side: the lifts' hold (the candidate's test); guarded: any actuator's
        hold = t[pre + ("any_hold_ms" if pre == "guard_" else "hold_ms")]
        return f"held {hold:g} ms, E_track {t[pre + 'E_track']:g} %"
    cells = []
    for k, t in sorted(trials.items()):
        cell = f"{k} {side(t, 'law_')}"
        if "guarded" in t:
            cell += f" -> guarded {side(t, 'guard_')} ({'kept' if t['guarded'] else 'not kept'})"
        cells.append(cell)
    chosen = ch.get("references") or []
    return ("Stop guard chosen from the robot's runs (auto; docs/design.md, \"The guard chosen from "
            f"the robot's runs\"): {ch.get('rule', '')}. Worst of {_seeds(ch)}, under the law (the "
            "lifts' longest hold; guarded: any actuator's): "
            + "; ".join(cells) + ". Guarded: " + (", ".join(chosen) if chosen else "none") + ".")


def tuning_lines(tuning: dict) -> list[str]:
    """The chosen estimator and controller tuning, where each value came from, and the
    search's candidates (docs/design.md, "Tuning")."""
    resolved, sources = tuning.get("resolved", {}), tuning.get("sources", {})
    lines = ["| option | value | chosen by |", "|---|---|---|"]
    for k, v in resolved.items():
        if k == "stop_guard_refs" and not v:   # every reference, or no guard: said below
            continue
        # None: not resolved (an older design file); text options as they are
        shown = ("-" if v is None else v if isinstance(v, str)
                 else (", ".join(map(str, v)) or "every reference") if isinstance(v, (list, tuple))
                 else f"{v:.4g}")
        lines.append(f"| `{k}` | {shown} | {sources.get(k, 'option')} |")
    gate = tuning.get("gate") or {}
    if gate:
        lines += ["", f"The innovation gate is {gate['margin']:g} x the largest innovation of the "
                  f"chosen candidate's nominal experiments ({gate['max_nominal_innovation_V']:.2f} V)."]
    rec = tuning.get("recovery") or {}
    if rec:
        lines += ["", f"The recovery gain is used for {rec['ticks']} ticks after the last gated "
                  f"tick: the recovery filter's slowest error mode (tau = {rec['tau_ms']:.2f} ms) "
                  f"takes that long to bring the largest error the gate lets through "
                  f"({rec['largest_error_V']:.3g} V) down to one ADC LSB "
                  f"({rec['adc_lsb_V']:.3g} V): tau ln(gate / LSB)."]
    land = tuning.get("landing")
    if land is not None:
        lines += ["", (f"Landings (docs/design.md, \"Landings and the gate\"): a dead stop at the "
                       f"fastest reference velocity closes the gate for {land} tick(s); a closure "
                       f"that long uses the innovation clipped to the gate and no recovery, a "
                       f"longer one is a fault." if land else
                       "Landings: no reference is fast enough for a landing to close the gate; "
                       "every gated tick is a fault (the measurement dropped, the recovery after).")]
    anc = tuning.get("anchor")
    if anc:
        refs = anc["reference_lift_um"]
        lo = min(min(v) for v in refs.values()) if refs else float("nan")
        hi = max(max(v) for v in refs.values()) if refs else float("nan")
        lim = [x for leg in anc["innovation_limit_V"] for x in leg]
        lines += ["", f"Anchoring (docs/design.md, \"Anchoring\"): the recovery gain also runs "
                  f"where a leg's predicted lift position is in the top {anc['fraction']:g} of "
                  f"its reference's stroke ({lo:.0f} to {hi:.0f} um over the references; "
                  f"{min(anc['idle_lift_um']):.0f} um while disabled) and both innovations "
                  f"are within {anc['sigmas']:g} standard deviations of the model-trusting "
                  f"filter's ({min(lim):.2f} to {max(lim):.2f} V): derived from the references, "
                  "the identified model and its DARE."
                  + (" A veto holds the anchor off until the lift leaves its window (latched)."
                     if anc.get("latch_ticks") else "")]
    lrn = tuning.get("learning")
    if lrn:
        refs = {k: r for k, r in lrn["references"].items() if r.get("learned", True)}
        skipped = sorted(k for k in lrn["references"] if k not in refs)
        cut = (f"{lrn['cut_Hz']:g} Hz" + (f" ({lrn['cut_from']})" if lrn.get("cut_from") else ""))
        lines += ["", "Learning (docs/design.md, \"A stride-phase learning feed-forward\"): "
                  + (f"on {', '.join(sorted(refs))}, the {lrn['actuators']} actuators learn the "
                     f"stride's harmonics up to {cut} that converge on the identified loop in air "
                     f"and in contact (H {min(r['harmonics'] for r in refs.values())}-"
                     f"{max(r['harmonics'] for r in refs.values())}, worst "
                     f"|1 - gamma e^(j theta) (T + c)| {max(r['rho'] for r in refs.values()):.3f}), "
                     f"at one fifth of the body's slowest mode (tau {lrn['tau_body_s'] * 1e3:.0f} ms)."
                     if refs else "no reference learns.")
                  + (f" Not learned: {', '.join(skipped)} (the body flies part of the stride)."
                     if skipped else "")]
    sg = tuning.get("stop_guard")
    if sg:
        gs = sg["guards"]
        lines += ["", "Stop guard (docs/design.md, \"The stop guard\"): "
                  + (f"outside the references' envelope the {sg['actuators']} actuators' command "
                     f"pushes back from the hard stop, with the whole drive range at the nearer "
                     f"stop: {', '.join(sorted(gs))}; margins "
                     f"{min(g['margin_um'] for g in gs.values()):.1f}-"
                     f"{max(g['margin_um'] for g in gs.values()):.1f} um, gains "
                     f"{min(g['gain_V_per_um'] for g in gs.values()):.2f}-"
                     f"{max(g['gain_V_per_um'] for g in gs.values()):.2f} V/um: from the "
                     "references and the description's stops"
                     + (f"; on {', '.join(sg['references'])} alone (the others run the paper's law)."
                        if sg.get("references") else ".")
                     if gs else "no actuator: every reference reaches its stop.")]
    ch = tuning.get("stop_guard_choice")
    if ch:
        lines += ["", choice_line(ch)]
    search = tuning.get("search") or []
    if search:
        lines += ["", f"Search ({len(search)} evaluations of the float loop's validation metrics, "
                  f"{tuning.get('seconds', 0):.0f} s; objective: {tuning.get('objective')}, lower "
                  "is better):", "",
                  "| searched | process_noise_scale | k_p | objective | worst metric |",
                  "|---|---|---|---|---|"]
        for r in search:
            worst = r["worst"]
            if "fault_check" in r:
                fc = r["fault_check"]
                took = "not within the horizon" if fc["worst_ms"] is None else f"{fc['worst_ms']:.0f} ms"
                worst = (f"fault recovery {'holds' if fc['ok'] else 'FAILS'}: slowest {took} "
                         f"({fc['worst']})")
            lines.append(f"| {r['searched']} | {r['process_noise_scale']:.3g} | {r['k_p']:.3g} | "
                         f"{r['objective']:.3f} | {worst} |")
    drift = tuning.get("drift") or []
    if drift:
        d0 = drift[0]
        lines += ["", f"Drift window (the search's metrics see a run's first second): the "
                  f"estimator experiments in air and in contact at {d0['freq_Hz']:g} Hz for "
                  f"{d0['seconds']:g} s, a quarter of the filter's slowest error mode "
                  f"(tau = {d0['error_time_constant_s']:.1f} s), E_est over 15 strides after "
                  f"settling and from {d0['from_s']:g} s, judged like a long run (<= "
                  f"{LONG_RUN_BOUNDS['E_est']:g} %, at most {LONG_RUN_BOUNDS['drift_pp']:g} points "
                  "above the first window); a choice that fails gives way to the next best:", "",
                  "| process_noise_scale | air swing / lift %, first ; last | contact swing / lift %, "
                  "first ; last | holds |", "|---|---|---|---|"]
        for d in drift:
            w = d["windows"]
            cell = lambda e: (f"{w[e]['first']['swing']:.1f} / {w[e]['first']['lift']:.1f} ; "  # noqa: E731
                              f"{w[e]['last']['swing']:.1f} / {w[e]['last']['lift']:.1f}")
            lines.append(f"| {d['process_noise_scale']:.3g} | {cell('air')} | {cell('contact')} | "
                         f"{'yes' if d['ok'] else 'no: ' + d['worst']} |")
    return lines


def identification_lines(ident: dict) -> list[str]:
    """Markdown table: modes, and per sine frequency the worst state's free-run fit of the
    identified model (and, in brackets, of the plant's own linearisation)."""
    freqs = list(next(iter(ident.values())).get("sine_fit_percent", {}))
    lines = ["The modes are the modes of the identified V-input model (actuator voltage as "
             "input). `hamrgen robot show` lists different ones: the modes of the plant "
             "linearised at u_0 with the drive circuit (DAC command as input), which the shunt "
             "stiffens and damps.",
             "",
             "Free-run fit 100 (1 - NRMSE) %, worst state, on 150 um sines in air; in brackets "
             "the plant's own linearisation with the same inputs (the best a linear model "
             "can do near rest).", "",
             "| leg | modes of the identified V-input model (Hz / damping) | "
             + " | ".join(f"{f} Hz" for f in freqs) + " |",
             "|---|---|" + "---|" * len(freqs)]
    for leg, e in ident.items():
        modes = ", ".join(f"{m['freq_Hz']:.1f} / {m['damping']:.3f}" for m in e["modes"])
        cells = []
        for f in freqs:
            c = f"{min(e['sine_fit_percent'][f].values()):.1f}"
            if "linearisation_fit_percent" in e:
                c += f" ({min(e['linearisation_fit_percent'][f].values()):.1f})"
            cells.append(c)
        lines.append(f"| {leg} | {modes} | " + " | ".join(cells) + " |")
    return lines


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def measured_frequency_response(robot) -> np.ndarray:
    """The nonlinear plant's V -> q response of ``robot`` at FR_PERIODS_TICKS (the figure's
    dots): about 6 s of simulation on one core, and it reads only the description, so the
    build starts it in a process of its own beside an earlier stage (stages.run)."""
    return voltage_frequency_response(robot_params(robot), robot.period_s,
                                      robot.data["loop"]["plant_substeps"], FR_PERIODS_TICKS)


def fig_frequency_response(des, path: Path, measured: np.ndarray | None = None) -> None:
    """The identified models' V -> q response against the nonlinear plant's (``measured``:
    :func:`measured_frequency_response` of the design's robot, computed here when None)."""
    plt = _plt()
    robot = des.robot
    h = robot.period_s
    measured = measured_frequency_response(robot) if measured is None else measured
    f_meas = 1.0 / (np.array(FR_PERIODS_TICKS) * h)
    f = np.geomspace(f_meas.min(), f_meas.max(), 300)
    fig, axes = plt.subplots(2, len(des.models), figsize=(4 * len(des.models), 6), sharex=True)
    for i, m in enumerate(des.models):
        z = np.exp(2j * np.pi * f * h)
        g = np.array([np.linalg.solve(zi * np.eye(4) - m.A, m.B)[[0, 2]] * (1 + zi) / 2 for zi in z])
        for j, name in enumerate(("swing", "lift")):
            ax = axes[0, i]
            ax.loglog(f, np.abs(g[:, j, j]) * 1e6, f"C{j}", label=f"{name}: identified")
            ax.loglog(f_meas, np.abs(measured[i, :, j, j]) * 1e6, f"C{j}o", ms=3,
                      label=f"{name}: nonlinear plant")
            axes[1, i].semilogx(f, np.degrees(np.unwrap(np.angle(g[:, j, j]))), f"C{j}")
            axes[1, i].semilogx(f_meas, np.degrees(np.unwrap(np.angle(measured[i, :, j, j]))),
                                f"C{j}o", ms=3)
        axes[0, i].set(title=f"{m.leg}: V -> q", ylabel="|q / V| [um/V]")
        axes[1, i].set(xlabel="f [Hz]", ylabel="phase [deg]")
        axes[0, i].legend(fontsize=6)
        for ax in axes[:, i]:
            ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_traces(traces: Path, path: Path) -> None:
    plt = _plt()
    d = np.load(traces)
    names = sorted({k.split("/")[0] for k in d.files})
    fig, axes = plt.subplots(len(names), 2, figsize=(12, 3 * len(names)), squeeze=False)
    for r, name in enumerate(names):
        t = d[f"{name}/t_s"]
        f = float(d[f"{name}/freq_Hz"])
        sel = (t >= 5 / f) & (t < 8 / f)
        for c, side in enumerate(("swing", "lift")):
            ax = axes[r, c]
            ax.plot(t[sel] * 1e3, d[f"{name}/fixed/q"][sel, c] * 1e6, "k", lw=1.2, label="true")
            ax.plot(t[sel] * 1e3, d[f"{name}/fixed/q_hat"][sel, c] * 1e6, "C0", lw=1, label="estimate, fixed-point C")
            ax.plot(t[sel] * 1e3, d[f"{name}/float/q_hat"][sel, c] * 1e6, "C1--", lw=1, label="estimate, float loop")
            if name != "estimator":
                ax.plot(t[sel] * 1e3, d[f"{name}/fixed/q_ref"][sel, c] * 1e6, "C2:", lw=1, label="reference")
            ax.set(title=f"FL {side}: {name} {f:g} Hz, contact", xlabel="t [ms]", ylabel="q [um]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_vs_frequency(doc: dict, metric: str, path: Path) -> None:
    plt = _plt()
    envs = ("air", "contact")
    series = []
    for env in envs:
        tree = doc[metric][env]
        if metric == "E_est":
            series.append((env, tree, doc["float"][metric][env]))
        else:
            for g in tree:
                series.append((f"{env} {g}", tree[g], doc["float"][metric][env][g]))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for a, side in enumerate(("swing", "lift")):
        ax = axes[a]
        for i, (label, fx, fl) in enumerate(series):
            fr = [float(k) for k in fx]
            ax.plot(fr, [fx[k][side] for k in fx], f"C{i}o-", label=f"{label}: fixed (SIL)")
            ax.plot(fr, [fl[k][side] for k in fl], f"C{i}x--", label=f"{label}: float")
        for env in envs:
            ax.axhline(BOUNDS[metric][env][side], color="grey", lw=0.8,
                       ls="-" if env == "air" else ":")
        ax.set(title=f"{metric} {side} (worst leg)", xlabel="stride frequency [Hz]", ylabel="%")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def design_limits(design_file: Path) -> list | None:
    """The physical limits the design file's report states (``report.limits``), if any."""
    try:
        rep = json.loads(Path(design_file).read_text()).get("report") or {}
    except (OSError, ValueError):
        return None
    limits = rep.get("limits") if isinstance(rep, dict) else None
    return limits if isinstance(limits, list) and limits else None


FIGURE_FREQUENCY_RESPONSE = "frequency_response.png"


def needs_frequency_response(paths, how: dict) -> bool:
    """Whether :func:`write_report` draws the frequency-response figure anew."""
    return how.get("design") != "reused" or not (Path(paths.root) / FIGURE_FREQUENCY_RESPONSE).exists()


def write_report(des, core, ident: dict, sil: dict, bench: dict, paths, how: dict,
                 measured_fr: Callable[[], np.ndarray] | None = None) -> None:
    """report.json, report.md and the figures. ``measured_fr``: gives the frequency-response
    figure's measurement (:func:`measured_frequency_response`) when it was started earlier."""
    doc = report_document(des, core, ident, sil, bench, how, design_limits(paths.design))
    root = Path(paths.root)
    figures = [FIGURE_FREQUENCY_RESPONSE, "estimator_traces.png", "E_est_vs_frequency.png",
               "E_cont_vs_frequency.png"]
    if needs_frequency_response(paths, how):
        fig_frequency_response(des, root / figures[0], measured_fr() if measured_fr else None)
    if how.get("sil") != "reused" or not (root / figures[1]).exists():
        fig_traces(paths.traces, root / figures[1])
    fig_vs_frequency(doc, "E_est", root / figures[2])
    fig_vs_frequency(doc, "E_cont", root / figures[3])
    (root / "report.json").write_text(json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n")
    (root / "report.md").write_text(markdown(doc, figures, how))
