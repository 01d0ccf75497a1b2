"""Anchoring (docs/design.md, "Anchoring"): the estimate is pulled back to the model where
the leg is in the air, so it holds over long runs.

Each test fails without the mechanism it names: the long leakage run with anchoring off
(``anchor_fraction = 0``, the filter of before) drifts far past the bound; the flag test
fails if the flag ignores the lift's window or the innovations."""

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
    2 points of the first window; the filter of before walks away (17.7 % from 5.5 % by 8 s
    on this checked-in design, so 8 s shows it at less than half the cost; 105 % at 19 s on
    the default build's, docs/design.md)."""
    f = 30.0
    leak = {"swing_leak_ohm": LEAK_OHM, "lift_leak_ohm": LEAK_OHM}
    out = {}
    for name, d, secs in (("anchored", des, 19.0), ("before", _with(des, anchor_fraction=0.0), 8.0)):
        r, = ex.run_experiments(d, f, [(False, None)], seed=11, settle_cycles=int(secs * f),
                                plant_overrides=leak)
        out[name] = [float(window_cycle_metric(r.q_hat, r.q, r.q, r.t_s, f, s0, 15).max())
                     for s0 in (0.2, secs)]
    assert des.anchoring and out["anchored"][1] <= 8.0, out
    assert out["anchored"][1] - out["anchored"][0] <= 2.0, out   # it holds, not only fits
    assert out["before"][1] > 8.0, out        # without anchoring it fails (17.7 % measured)


def _flag_run(core, v_lift_counts: int, vm_jump_counts: int, ath, ticks: int = 60,
              jump_at: int = 45) -> list[int]:
    """One transmission at rest, then its lift's V held at ``v_lift_counts`` from tick 5
    (the step's transient settles by tick 25), and one tick (``jump_at``) whose V^m jumps
    by ``vm_jump_counts``; ``ath(k)``: the anchor threshold on tick k. The anchor flag of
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
        if k == jump_at:
            vm[0, 1] += vm_jump_counts
        t.step(vm, v, xr, uf, None, np.array([False]), np.array([ath(k)]))
        flags.append(int(t.sig["anc"][0]))
    return flags


def test_anchor_flag_needs_the_lift_in_its_window_and_the_model_holding(des):
    """The tick's anchor flag: set while the lift's predicted position is at or above the
    threshold; cleared below it; and, once the anchored stretch has settled
    (``anchor_arm_ticks``, the model-trusting filter's time constant), cleared from the
    tick a V^m jump (a foot meeting the floor, say) makes the innovation exceed that
    filter's spread (though not the innovation gate) to the end of the window; leaving the
    window releases it. Within the stretch's first time constant the innovation is the
    estimate converging and vetoes nothing. Without the latch the veto acts on its own
    tick only."""
    core = build_core(des)
    prog = core.programs[0]
    xs = prog.signals["ath"].scale
    assert xs == prog.signals["xp2"].scale      # the window is on the lift's position
    lsb = des.board.adc_lsb_V
    up = 1843 + int(round(30.0 / lsb))            # the lift driven 30 V up
    m = des.models[0]
    dc_m = 30.0 * float(np.linalg.solve(np.eye(m.A.shape[0]) - m.A, m.B)[2, 1])
    assert dc_m > 5e-6                            # the step moves the lift several um
    low_ath = int(round(0.5 * dc_m / xs))         # half the step's deflection: inside
    high_ath = int(round(2.0 * dc_m / xs))        # twice it: outside
    lim_V = float(des.anchor_innovation_V[0, 1])
    assert 0.5 < lim_V < des.options.innovation_gate_V / 4
    arm = des.anchor_arm_ticks
    assert 2 <= arm < 20 and des.anchor_latch_ticks > 0
    jump = int(round(3.5 * lim_V / lsb))          # 3.5x the spread: vetoed, not gated
    # the window opens at tick 25, after the drive step's transient (itself a veto)
    opens = lambda k: low_ath if k >= 25 else high_ath
    anchored = _flag_run(core, up, 0, opens)
    assert not any(anchored[:25]) and all(anchored[25:]), anchored
    # a veto 20 ticks into the anchored stretch: latched to the window's end
    vetoed = _flag_run(core, up, jump, opens)
    assert all(vetoed[25:45]) and not any(vetoed[45:]), vetoed
    # leaving the window (ticks 50-51) releases the latch
    again = _flag_run(core, up, jump, lambda k: high_ath if k < 25 or 50 <= k < 52 else low_ath)
    assert not any(again[45:52]) and all(again[52:]), again
    # within the stretch's first time constant the innovation is the estimate converging
    # onto the model: no veto
    early = _flag_run(core, up, jump, opens, jump_at=25 + arm // 2)
    assert all(early[25:]), early
    below = _flag_run(core, up, 0, lambda k: high_ath)
    assert not any(below[5:]), below              # below the threshold: never
    # without the latch (anchor_latch=False) every veto acts on its own tick only
    unlatched = build_core(_with(des, anchor_latch=False))
    assert "hl0" not in unlatched.programs[0].signals
    vetoed = _flag_run(unlatched, up, jump, opens)
    assert vetoed[45] == 0 and all(vetoed[25:45]) and all(vetoed[47:]), vetoed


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
    # measured on the checked-in design: 3.9 / 4.0 % latched, 13.5 / 14.4 % per tick
    # (the default build's design over 60 s: 4.2 / 4.2 / 4.0 %, docs/design.md)
    assert max(out["latched"]) <= 8.0, out    # the long run's bound
    assert min(out["per tick"]) > 12.0, out   # the mechanism's own figure: it fails without
