"""Landings and the innovation gate (issue 23, hamrgen.design.landing): a closed tick no
later and no larger than a dead stop at the fastest reference velocity gives is a landing
(the innovation clipped to the gate, no recovery); any other is a fault. That a railed
channel still stays out entirely is tests/test_sil.py's fault test."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hamrgen.design.landing import closure_ticks, landing_ticks
from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, run


@pytest.fixture(scope="module")
def pronk50(default_ident):
    return design(default_ident, DesignOptions(), ReferenceSet(gaits=("pronk",), freqs_Hz=(50.0,)))


def test_the_landing_closure_is_derived_from_the_filter_and_the_references(pronk50):
    """A dead stop at the fastest reference velocity, through the nominal filter: the first
    innovation exceeds the 30 V gate and the filter has absorbed the step by the next tick;
    a slower leg never closes it; no gate, no closure."""
    des = pronk50
    assert des.landing_ticks == 1
    est, gate = des.estimators[0], des.options.innovation_gate_V
    v = max(np.abs(np.asarray(r.x_ref)[..., 3]).max() for r in des.references.values())
    step = np.zeros(6)
    step[3] = v
    assert closure_ticks(est, step, gate) == 1
    assert closure_ticks(est, step / 4, gate) == 0
    swing = np.roll(step, -2)                                # the swing's velocity state
    assert closure_ticks(est, 3 * swing, gate) >= 2          # a harder stop closes it longer
    assert landing_ticks(des.estimators, list(des.references.values()), float("inf")) == 0
    # the band a landing's closure lies in: above the gate, below a railed channel's
    peak = des.landing_innovation_V
    assert peak.shape == (4, 2) and np.all(peak > gate) and np.all(peak < 1.5 * gate)
    off = dataclasses.replace(des, options=dataclasses.replace(des.options, landing_clip=False))
    assert off.landing_ticks == 0


def test_the_clipped_innovation_is_a_plain_clamp_in_its_own_scale(pronk50):
    """No rescaling (the rescaled clip with its fed-back rounding cost ~10 % of the tick):
    the innovation's own integers, limited to each leg's gate."""
    from hamrgen.codegen.render import build_core
    core = build_core(pronk50)
    gate = pronk50.options.innovation_gate_V
    for prog in core.programs:
        st = next(s for s in prog.stmts if s.target == "inc1")
        inn = prog.signals["inn1"]
        assert st.kind == "mac" and not st.pairs and st.operands == ("inn1", None)
        assert not st.carry and st.shift == 0
        assert prog.signals["inc1"].scale == inn.scale
        assert st.limit == math.floor(gate / inn.scale)
        assert st.real_limit == pytest.approx(gate, rel=1e-6) and st.real_limit <= gate
    # the default learns only where the body never flies: a pronk-only design has no
    # learning code (no learning section, no learned drive in the law)
    assert pronk50.options.learning == "lift" and not pronk50.learning
    assert core.learn is None
    assert all(p.learn_from is None and "du1" not in p.signals for p in core.programs)


def test_the_whole_robots_pronk_at_50_hz_keeps_its_estimate_through_its_landings(pronk50):
    """Its four feet land together on retracted legs: the gate closes on a landing's first
    tick. Dropping that tick and recovering on the in-air model walked the estimate to
    20-27 %; clipped and not recovered, it holds (compiled firmware, twin-checked)."""
    def e_est(des):
        r = run(des, RunSpec("pronk", 50.0, seconds=3.0, seed=0), allow_hard_stop=True)
        assert r.metrics["bit_exact"]
        tr = r.trajectory
        return [float(window_cycle_metric(tr["q_hat_m"], tr["q_m"], tr["q_m"], tr["t_s"], 50.0,
                                          s0, 15).max()) for s0 in (0.2, 2.6)]
    held = e_est(pronk50)
    off = e_est(dataclasses.replace(pronk50, options=dataclasses.replace(
        pronk50.options, landing_clip=False)))
    assert max(held) <= 8.0, held
    assert max(off) > 15.0, off
