"""The float loop's native tick (hamrgen.codegen.floatnative) gives numpy's results bit for
bit: on a design's own closed-loop experiments (first tick, feed-forward-only robots in
the batch, anchoring, the innovation gate) and on the learning term's statements driven
by any input (reference changes, disables, missed ticks), every signal on every tick."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import adc_counts
from hamrgen.checks.fuzz import load_design
from hamrgen.codegen.floatloop import FloatCore, FloatLoop
from hamrgen.codegen.render import build_core
from hamrgen.sil.experiments import run_experiments


def _same_signals(a: dict, b: dict, where) -> None:
    assert a.keys() == b.keys(), where
    for name in a:
        x, y = np.broadcast_arrays(a[name], b[name])
        assert np.array_equal(x, y), (where, name, float(np.max(np.abs(x - y))))


def test_native_and_numpy_float_loops_agree_on_closed_loop_experiments():
    des = load_design()
    conds = [(False, None), (True, None), (False, "trot"), (True, "trot")]
    native, spec = FloatLoop.of(des, len(conds)), FloatLoop.of(des, len(conds), native=False)
    assert native.native is not None and spec.native is None
    for feedback in (True, False):
        a = run_experiments(des, 30.0, conds, 11, native, feedback=feedback, settle_cycles=3)
        b = run_experiments(des, 30.0, conds, 11, spec, feedback=feedback, settle_cycles=3)
        for ra, rb in zip(a, b):
            assert np.array_equal(ra.q_hat, rb.q_hat) and np.array_equal(ra.dac, rb.dac)
        _same_signals(native.sig, spec.sig, feedback)
    # a batch whose robots differ in feedback (per-robot gain)
    loops = []
    for nat in (True, False):
        loop = FloatLoop.of(des, 2, native=nat)
        rng = np.random.default_rng(5)
        xr, uf = np.zeros((2, 4, 4)), np.full((2, 4, 2), 60.0)
        for k in range(300):
            vm, v = adc_counts(rng, k, 2)
            loop.step(vm, v, xr, uf, feedback=np.array([True, False]),
                      anchor_m=des.anchor_idle_m)
        loops.append(loop)
    _same_signals(loops[0].sig, loops[1].sig, "per-robot feedback")


def test_the_native_lockstep_runs_the_python_loops_experiments_bit_for_bit(monkeypatch):
    """run_experiments steps plant and float loop in C (hamrgen.sil.float_lockstep) on a
    design that learns, anchors and guards a reference: the truth, the estimate and the DAC
    counts of every tick, and the loop's signals after, are the Python loop's; the
    innovation a subclass records (the tuning search's) is the one its step sees; and a NaN
    command makes the Python loop run the experiment instead."""
    import hamrgen.sil.float_lockstep as fl
    from hamrgen.tuning import _InnovationLoop
    des = load_design()
    des = dataclasses.replace(des, options=dataclasses.replace(
        des.options, learning="lift", learn_cut_Hz=100.0, stop_guard="lift",
        stop_guard_refs=("trot-30Hz",)))
    conds = [(False, None), (True, None), (False, "trot"), (True, "trot")]
    calls = []
    real = fl.run_native
    monkeypatch.setattr("hamrgen.sil.experiments.run_native",
                        lambda *a, **k: calls.append(real(*a, **k)) or calls[-1])
    a_loop, b_loop = _InnovationLoop.of(des, len(conds)), _InnovationLoop.of(des, len(conds))
    a = run_experiments(des, 30.0, conds, 11, a_loop, settle_cycles=8)
    b = run_experiments(des, 30.0, conds, 11, b_loop, settle_cycles=8, native=False)
    assert len(calls) == 1 and calls[0] is not None   # the native run ran, and only once
    assert a_loop.max_innovation_V == b_loop.max_innovation_V > 0
    for ra, rb in zip(a, b):
        for x, y in ((ra.q, rb.q), (ra.q_hat, rb.q_hat), (ra.dac, rb.dac)):
            assert x.dtype == y.dtype and np.array_equal(x, y)
    _same_signals(a_loop.sig, b_loop.sig, "after the run")
    assert np.abs(a_loop.sig["lwl1"]).max() > 0     # the learning statements ran
    # a NaN command: the run starts again in Python, whose plant refuses the count it makes
    for native in (True, False):
        loop = FloatLoop.of(des, 2, native=native)
        loop.dac_lsb_V = float("nan")
        with np.errstate(invalid="ignore"), pytest.raises(ValueError, match="DAC counts must lie"):
            run_experiments(des, 30.0, conds[2:4], 11, loop, settle_cycles=3)


def test_native_and_numpy_agree_on_the_learning_terms_statements():
    des = load_design()
    des = dataclasses.replace(des, options=dataclasses.replace(
        des.options, learning="lift", learn_cut_Hz=100.0,        # harmonics at 30 Hz
        innovation_gate_V=2000.0))   # a gate random counts pass
    core = build_core(des)
    n = 4
    fa, fb = FloatCore(des, core, n), FloatCore(des, core, n)
    fb.loop = FloatLoop(core.programs, n, native=False)
    fb.init()
    rng = np.random.default_rng(3)
    moved = 0.0
    for k in range(1500):
        if k % 500 == 5:
            ref, en = int(rng.integers(0, len(core.refs))), bool(k % 1000 != 505)
            assert fa.command(ref, en) == fb.command(ref, en) == 0
        if k % 500 == 305:
            fa.seq.missed(3)
            fb.seq.missed(3)
        vm, v = adc_counts(rng, k, n)
        assert np.array_equal(fa.step(vm, v), fb.step(vm, v)), k
        if k % 97 == 0:
            _same_signals(fa.loop.sig, fb.loop.sig, k)
        moved = max(moved, float(np.abs(fa.loop.sig["lwl1"]).max()))
    _same_signals(fa.loop.sig, fb.loop.sig, "end")
    assert moved > 0   # the learning statements ran
