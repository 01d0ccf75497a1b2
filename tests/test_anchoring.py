"""Anchoring (docs/design.md, "Anchoring"): the estimate is pulled back to the model where
the leg is in the air, so it holds over long runs.

Each test fails without the mechanism it names: the long leakage run with anchoring off
(``anchor_fraction = 0``, the filter of before) drifts far past the bound; the flag test
fails if the flag ignores the drive threshold or the innovations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import hamrgen.sil.experiments as ex
from hamrgen.checks.fuzz import load_design
from hamrgen.codegen.render import build_core
from hamrgen.codegen.twin import TransmissionTwin
from hamrgen.whole.locomotion import window_cycle_metric

LEAK_OHM = 1e15   # the description's 2 GOhm, changed after calibration (56 nA less at u_0)


@pytest.fixture(scope="module")
def des():
    return load_design()


def _with(des, **options):
    return dataclasses.replace(des, options=dataclasses.replace(des.options, **options))


def test_leakage_change_after_calibration_keeps_the_rig_estimate(des):
    """The rig's estimator experiment in air at 30 Hz on a plant whose leakage changed
    after calibration: E_est over 15 strides from 19 s <= 8 % with anchoring, and within
    2 points of the first window; the filter of before walks away (16 % from 5 % on this
    checked-in design; 105 % on the default build's, docs/design.md)."""
    f = 30.0
    leak = {"swing_leak_ohm": LEAK_OHM, "lift_leak_ohm": LEAK_OHM}
    out = {}
    for name, d in (("anchored", des), ("before", _with(des, anchor_fraction=0.0))):
        r, = ex.run_experiments(d, f, [(False, None)], seed=11, settle_cycles=int(19 * f),
                                plant_overrides=leak)
        out[name] = [float(window_cycle_metric(r.q_hat, r.q, r.q, r.t_s, f, s0, 15).max())
                     for s0 in (0.2, 19.0)]
    assert des.anchoring and out["anchored"][1] <= 8.0, out
    assert out["anchored"][1] - out["anchored"][0] <= 2.0, out   # it holds, not only fits
    assert out["before"][1] > 8.0, out        # without anchoring it fails (15.9 % measured)


def _flag_run(core, v_lift_counts: int, vm_jump_counts: int, ath, ticks: int = 40) -> list[int]:
    """One transmission at rest, then its lift's V held at ``v_lift_counts`` from tick 5
    (the step's transient settles by tick 25), and one tick (30) whose V^m jumps by
    ``vm_jump_counts``; ``ath(k)``: the anchor threshold on tick k. The anchor flag of
    each tick."""
    prog = core.programs[0]
    t = TransmissionTwin(prog, 1)
    xr = np.zeros((1, 4), np.int64)
    uf = np.full((1, 2), round(112.5 / prog.signals["uf0"].scale))
    rest = 1843
    flags = []
    for k in range(ticks):
        v = np.array([[rest, rest if k < 5 else v_lift_counts]])
        vm = v.copy()
        if k == 30:
            vm[0, 1] += vm_jump_counts
        t.step(vm, v, xr, uf, None, np.array([False]), np.array([ath(k)]))
        flags.append(int(t.sig["anc"][0]))
    return flags


def test_anchor_flag_needs_the_drive_in_its_window_and_the_model_holding(des):
    """The tick's anchor flag: set while the lift's voltage is at or above the threshold
    and no innovation since the window began has exceeded the model-trusting filter's
    spread; cleared below the threshold; and from the tick a V^m jump (a foot meeting the
    floor, say) makes the innovation exceed the spread (though not the innovation gate)
    to the end of the window: the veto is latched, and leaving the window releases it."""
    core = build_core(des)
    prog = core.programs[0]
    vs = prog.signals["ath"].scale
    lsb = des.board.adc_lsb_V
    up = 1843 + int(round(30.0 / lsb))            # the lift driven 30 V up
    low_ath = int(round((1843 * lsb) / vs))       # threshold at the rest voltage
    high_ath = int(round(((1843 + 2 * int(round(30.0 / lsb))) * lsb) / vs))
    lim_V = float(des.anchor_innovation_V[0, 1])
    assert 0.5 < lim_V < des.options.innovation_gate_V / 4
    assert des.anchor_latch_ticks > 0
    jump = int(round(3 * lim_V / lsb))            # 3x the spread: vetoed, not gated
    # the window opens at tick 25, after the drive step's transient (itself a veto)
    opens = lambda k: low_ath if k >= 25 else high_ath
    anchored = _flag_run(core, up, 0, opens)
    assert not any(anchored[:25]) and all(anchored[25:]), anchored
    vetoed = _flag_run(core, up, jump, opens)
    assert all(vetoed[25:30]) and not any(vetoed[30:]), vetoed   # latched to the window's end
    # leaving the window (ticks 34-35) releases the latch
    again = _flag_run(core, up, jump, lambda k: high_ath if k < 25 or 34 <= k < 36 else low_ath, 45)
    assert not any(again[30:36]) and all(again[36:]), again
    # entering the window on the step's transient latches the veto at once
    latched = _flag_run(core, up, 0, lambda k: low_ath)
    assert not any(latched[5:]), latched
    below = _flag_run(core, up, 0, lambda k: high_ath)
    assert not any(below[5:]), below              # below the threshold: never
    # without the latch (anchor_latch=False) the veto acts on its own tick only
    unlatched = build_core(_with(des, anchor_latch=False))
    assert "hl0" not in unlatched.programs[0].signals
    vetoed = _flag_run(unlatched, up, jump, opens)
    assert vetoed[30] == 0 and all(vetoed[25:30]) and all(vetoed[32:]), vetoed


def test_a_latched_veto_keeps_the_whole_robots_in_phase_sine_on_its_estimate(des):
    """The whole robot's estimator experiment at 10 Hz: all four legs in phase, so the body
    rides on its feet and they stay loaded while retracted (no air phase). The per-tick
    veto sees the landing and then anchors the loaded leg to the in-air model (13-14 %
    measured); latched to the window's end it does not (compiled firmware in charge)."""
    from hamrgen.whole.run import RunSpec, run
    out = {}
    for name, d in (("latched", des), ("per tick", _with(des, anchor_latch=False))):
        r = run(d, RunSpec("sine", 10.0, seconds=4.0, seed=0), allow_hard_stop=True,
                check_twin=False)
        tr = r.trajectory
        out[name] = [float(window_cycle_metric(tr["q_hat_m"], tr["q_m"], tr["q_m"], tr["t_s"],
                                               10.0, s0, 15).max()) for s0 in (0.2, 2.4)]
    # measured on the checked-in design: 6.5 / 7.9 % latched, 13.5 / 14.4 % per tick
    # (the default build's design: 5.3 % from 0.2 s, 4.6 % over the last strides of 30 s)
    assert max(out["latched"]) < 9.0, out
    assert min(out["per tick"]) > 12.0, out   # the mechanism's own figure: it fails without
