"""Designs that hold on robots the defaults were not tuned on (issue 11): the coarse-ADC
calibration fix, the tuning search and the derived values."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design, derived_k_d
from hamrgen.ident.fits import sensing_limit
from hamrgen.ident.identification import identify
from hamrgen.robot.load import embedded_text, parse
from hamrgen.sil.experiments import channel_pair, cycle_metric, run_experiment
from hamrgen.tuning import (GATE_MARGIN, K_P_FACTORS, PROCESS_NOISE_GRID, SEARCH_MARGIN, tune,
                                 tuned_design)

REFS = ReferenceSet(gaits=("pronk",), freqs_Hz=(30.0,))


@pytest.fixture(scope="module")
def ident(default_ident):
    return default_ident


def test_a_coarse_adc_no_longer_drifts_the_estimate():
    """With a 10-bit ADC the rest record's mean is biased by up to half an LSB (noise below
    an LSB does not dither a constant input); integrated by the estimator, that offset
    drifted the estimate by 180 um (E_est 107 %). The moving record's constant term
    corrects it."""
    text = re.sub(r"(?m)^bits = 12", "bits = 10", embedded_text("hamr"))
    robot = parse(text, "10-bit hamr")
    ident10 = identify(robot)
    des = design(ident10, DesignOptions(), ReferenceSet(gaits=()))
    r = run_experiment(des, 10.0, False, None)
    e = channel_pair(cycle_metric(r.q_hat, r.q, r.q, r.t_s, 10.0))
    assert max(e.values()) < 20, e
    corr = [c.offset_vm_motion_V for c in ident10.calibration]
    assert max(abs(x) for x in corr) > 0.01   # the correction is real at 10 bits
    lim = sensing_limit(ident10, (10.0,))
    assert lim["adc_lsb_V"] == pytest.approx(250 / 1023) and lim["signal_to_noise"] > 1


def test_the_search_is_deterministic_and_recorded(ident):
    a_opts, a = tune(ident, DesignOptions(), REFS, workers=2)
    b_opts, b = tune(ident, DesignOptions(), REFS, workers=1)
    assert a_opts == b_opts
    # on 2 cores the k_p step's nominal-scale candidate runs ahead, in the process-noise
    # batch's idle slot; it is recorded apart when another scale is chosen
    steps = lambda t: [r for r in t["search"] if "ahead" not in r["searched"]]  # noqa: E731
    assert [r["objective"] for r in steps(a)] == [r["objective"] for r in steps(b)]
    assert len(steps(a)) == len(PROCESS_NOISE_GRID) + len(K_P_FACTORS) - 1
    assert len(a["search"]) <= len(steps(a)) + 1
    assert a_opts.process_noise_scale in PROCESS_NOISE_GRID
    assert a["sources"]["process_noise_scale"] == "search" and a["sources"]["k_p"] == "search"
    assert a["sources"]["innovation_gate_V"] == "derived"
    assert a_opts.innovation_gate_V == pytest.approx(GATE_MARGIN * a["gate"]["max_nominal_innovation_V"])
    assert a_opts.k_d == pytest.approx(derived_k_d(a_opts.k_p, ident.robot))
    best = min(r["objective"] for r in a["search"])
    assert best <= a["chosen_objective"] <= best / (1 - SEARCH_MARGIN)
    # the choice's drift window (issue 23) holds, and is recorded the same both ways
    assert [d["process_noise_scale"] for d in a["drift"]] == [a_opts.process_noise_scale]
    assert a["drift"] == b["drift"] and a["drift"][0]["ok"]
    assert a["drift"][0]["seconds"] >= 0.25 * a["drift"][0]["error_time_constant_s"] - 0.1


def test_the_drift_window_sees_an_estimate_that_drifts(ident):
    """Issue 23: the search's first-second metrics cannot tell an estimate that drifts over
    seconds from one that holds; the drift window (a quarter of the filter's slowest error
    mode) can. Without anchoring the estimate's offset walks away inside it; with it, it
    holds."""
    from hamrgen.tuning import drift_window
    refs = ReferenceSet(gaits=("trot",), freqs_Hz=(10.0,))
    held = drift_window(design(ident, DesignOptions(), refs))
    drifts = drift_window(design(ident, DesignOptions(anchor_fraction=0.0), refs))
    assert held["ok"] and held["freq_Hz"] == 10.0 and held["from_s"] >= 4.0
    assert not drifts["ok"] and "rose" in drifts["worst"]
    rise = max(w["last"][k] - w["first"][k] for w in drifts["windows"].values() for k in ("swing", "lift"))
    assert rise > 5.0, drifts["windows"]


def test_a_choice_whose_estimate_drifts_gives_way_to_the_next_best(ident, monkeypatch):
    """The search's choice is run over the drift window; when it fails there, the next best
    candidate that holds is taken (and both are recorded)."""
    import hamrgen.tuning as tuning
    grid = tuning.PROCESS_NOISE_GRID
    scores = dict(zip(grid, (0.50, 0.40, 0.45, 0.60, 0.70)))       # 1e7 best, then 1e8

    def fake_run(jobs, workers):
        return [{"objective": scores.get(o.process_noise_scale, 0.5) * (1 if o.k_p >= 1e10 else 2),
                 "worst": "E_est.air.30.swing = 1 %", "max_innovation_V": 10.0, "metrics": {}}
                for _, o, _, _ in jobs]

    def fake_drift(des):
        ok = des.options.process_noise_scale != 1e7
        return {"freq_Hz": 30.0, "seconds": 5.5, "error_time_constant_s": 22.0, "from_s": 4.0,
                "windows": {}, "objective": 0.5 if ok else 3.0, "ok": ok,
                "worst": "" if ok else "E_est.air.30.lift rose +6.00 points by 4 s"}
    monkeypatch.setattr(tuning, "_run", fake_run)
    monkeypatch.setattr(tuning, "drift_window", fake_drift)
    opts, rec = tuning.tune(ident, DesignOptions(), REFS, workers=1)
    assert opts.process_noise_scale == 1e8
    assert [(d["process_noise_scale"], d["ok"]) for d in rec["drift"]] == [(1e7, False), (1e8, True)]


def test_explicit_options_override_and_skip_the_search(ident):
    given = DesignOptions(k_p=2e11, process_noise_scale=1e9, innovation_gate_V=25.0)
    opts, rec = tune(ident, given, REFS, workers=1)
    assert (opts.k_p, opts.process_noise_scale, opts.innovation_gate_V) == (2e11, 1e9, 25.0)
    assert rec["search"] == []
    des = tuned_design(ident, replace(given, recovery_s=0.2, k_d=1e3), REFS)
    assert des.options.recovery_s == 0.2 and des.tuning["sources"]["k_p"] == "option"
    assert np.all(np.isfinite(des.controllers[0].L))


def test_recovery_duration_is_derived_from_the_recovery_filter_and_the_gate(ident):
    """recovery_s = tau ln(gate / LSB) in whole ticks: the recovery filter's slowest error
    mode brings the largest error the gate admits down to one ADC LSB."""
    from hamrgen.design.pipeline import derived_recovery_s, recovery_time_constants_s
    h, lsb = ident.robot.period_s, ident.board.adc_lsb_V
    tau = recovery_time_constants_s(ident, 1.0).max()
    assert 1e-3 < tau < 20e-3            # milliseconds, where the nominal filter takes ~20 s
    rec_s, rec = derived_recovery_s(ident, 30.0, 1.0)
    assert rec["ticks"] == int(np.ceil(tau / h * np.log(30.0 / lsb)))
    assert rec_s == pytest.approx(rec["ticks"] * h)
    # a lower gate lets less through: a shorter recovery; an open gate: the ADC's full scale
    assert derived_recovery_s(ident, 3.0, 1.0)[0] < rec_s < derived_recovery_s(ident, np.inf, 1.0)[0]
    des = design(ident, DesignOptions(innovation_gate_V=30.0), ReferenceSet(gaits=()))
    assert des.options.recovery_s == pytest.approx(rec_s)
    assert des.tuning["sources"]["recovery_s"] == "derived"
    assert design(ident, DesignOptions(innovation_gate_V=30.0, recovery_s=0.1),
                  ReferenceSet(gaits=())).tuning["sources"]["recovery_s"] == "option"


def test_the_recovery_check_tells_a_broken_hand_back_from_a_good_one(tmp_path):
    """The tuning's guard on stiffer gains: the compiled core's fault recovery at every
    stride phase. A 1-tick recovery hands back before the recovery filter removed the
    fault's error (seconds to recover); the derived duration recovers in milliseconds.
    Anchoring is off in both, so that the check is of the recovery alone: with the
    latched anchoring the anchor's windows finish a 1-tick hand-back's work too (137 ms
    on this design, measured)."""
    from hamrgen.codegen.firmware import generate
    from hamrgen.sil import faults
    from hamrgen.design.pipeline import derived_recovery_s
    from hamrgen.checks.fuzz import load_design
    des0 = load_design()
    derived = derived_recovery_s(des0.identification, des0.options.innovation_gate_V, 1.0)[0]
    res = {}
    for name, rec_s in (("derived", derived), ("one-tick", des0.robot.period_s)):
        des = design(des0.identification, replace(des0.options, recovery_s=rec_s,
                                                  anchor_fraction=0.0),
                     des0.reference_set, reuse=des0)
        fw = generate(des, tmp_path / name).compile()
        res[name] = faults.recovery_check(des, fw.core, fw.library)
    assert res["derived"]["ok"] and res["derived"]["worst_ms"] < 100, res
    assert not res["one-tick"]["ok"], res
