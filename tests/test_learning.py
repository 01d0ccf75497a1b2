"""The stride-phase learning feed-forward (hamrgen.design.learning, docs/design.md): its
convergence check, its statements in the one tick (the compiled C, the stacked and the
per-leg twin agree on every tick, for any input), and that it learns: on the whole robot
the compiled firmware's weights move and its tracking error falls (trot 30 Hz: 35.9 % ->
10 % over 30 s on the default build, docs/design.md), bit-exact against the twin."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from conftest import adc_counts, run_main
from hamrgen.checks.fuzz import load_design
from hamrgen.codegen.firmware import LIBRARY, build_host
from hamrgen.codegen.floatloop import FloatCore
from hamrgen.codegen.render import _shared_context, build_core, c_names, learn_names, write
from hamrgen.codegen.twin import CoreTwin
from hamrgen.design.learning import DECIMATION, closed_loop_T
from hamrgen.design.pipeline import DesignOptions, slowest_body_mode_Hz
from hamrgen.design.references import GaitSpec, build_reference
from hamrgen.design.stance import supported_fraction
from hamrgen.errors import CodegenError, DesignError
from hamrgen.sil.host import HostCore, as_records
from hamrgen.sil.snapshot import CoreState
from hamrgen.whole.locomotion import window_cycle_metric
import hamrgen.whole.run as whole_run
import hamrgen.sil.twin_check as twin_check_mod
from hamrgen.whole.run import RunSpec, run


def _with(des, **options):
    return dataclasses.replace(des, options=dataclasses.replace(des.options, **options))


@pytest.fixture(scope="module")
def des():
    # the cut above the default (the body's slowest mode, 20.3 Hz): harmonics at 30 Hz
    return _with(load_design(), learning="lift", learn_cut_Hz=100.0)


@pytest.fixture(scope="module")
def built(des, tmp_path_factory):
    out = tmp_path_factory.mktemp("fw_learn") / "firmware"
    core = build_core(des)
    write(core, des, out)
    return core, build_host(out)


@pytest.fixture(scope="module")
def built_open(des, tmp_path_factory):
    """The same with an innovation gate no random count closes (2 kV): random inputs then
    reach the learning statements, which a closed gate (or its recovery) vetoes."""
    d = _with(des, innovation_gate_V=2000.0)
    out = tmp_path_factory.mktemp("fw_learn_open") / "firmware"
    core = build_core(d)
    write(core, d, out)
    return core, build_host(out)


def test_every_learned_harmonic_converges_on_every_checked_loop(des):
    """|1 - gamma e^{j theta} (T + c)| < 1 per harmonic on the in-air loop and the contact
    family; the ideal Q-filter ends below the first harmonic that would not (a cut far
    above the loop's bandwidth is trimmed, not obeyed)."""
    for key in des.references:
        plan = des.learning_plan(key)
        assert 0 <= plan.harmonics and plan.rho < 1.0, (key, plan.rho)
    wide = _with(des, learn_cut_Hz=2500.0)
    assert wide.learning_plan("trot-30Hz").harmonics < 2500.0 / 30.0   # trimmed by the check
    assert wide.learning_plan("trot-30Hz").rho < 1.0
    # the lead undoes the identified loop's phase at each learned harmonic
    plan = des.learning_plan("trot-30Hz")
    assert plan.harmonics == 3       # 100 Hz / 30 Hz, all convergent
    ffm = des.ff_models[0]
    w = 2 * np.pi * 30.0 * np.arange(plan.harmonics + 1) / des.robot.loop_hz
    T = closed_loop_T(des.models[0].A, des.models[0].B, des.controllers[0].L, ffm.lag_a, ffm.lag_b, w)
    # the drive, computed at the end of a learning tick, holds for the DECIMATION ticks after it
    hold = np.mean([np.exp(-1j * w * d) for d in range(1, DECIMATION + 1)], axis=0)
    assert np.allclose(np.angle(plan.gain[0, 1] * T[:, 1, 1] * hold), 0.0, atol=1e-9)


def test_the_default_learns_on_the_trot_cut_at_the_bodys_slowest_mode():
    """The default options learn on the lifts, their harmonics cut at the description's
    slowest floating-base mode; a reference whose body flies (the pronk) learns nothing."""
    assert DesignOptions().learning == "lift" and DesignOptions().learn_cut_Hz is None
    base = load_design()
    assert base.options.learning == "off"          # a design file from before the default
    d = _with(base, learning="lift", learn_cut_Hz=None)
    f_b = slowest_body_mode_Hz(d.robot)
    assert d.learning_cut_Hz == f_b and 15.0 < f_b < 30.0
    plan = d.learning_plan("trot-30Hz")
    assert plan.learned and plan.harmonics == int(f_b // 30.0) and plan.rho < 1.0
    pronk = build_reference(d.robot, GaitSpec("pronk", 30.0))
    assert supported_fraction(d.references["trot-30Hz"]) == 1.0
    assert supported_fraction(pronk) < 1.0


def test_bad_learning_option_is_refused():
    with pytest.raises(DesignError, match="learning"):
        DesignOptions(learning="legs")
    with pytest.raises(DesignError, match="learn_cut_Hz"):
        DesignOptions(learn_cut_Hz=-1.0)
    r = run_main("design", "--learning", "legs")
    assert r.returncode == 2 and "--learning" in r.stderr and "Traceback" not in r.stderr
    r = run_main("design", "--learn-cut", "-5", "--out", "x.json")
    assert r.returncode == 2 and "--learn-cut" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("which", ["built", "built_open"])
def test_c_and_both_twins_agree_on_any_input(which, request):
    """Random, railed and realistic counts with reference changes (the weights restart),
    disables (the sums restart) and missed ticks: the compiled core, the stacked twin and
    the per-leg twin give the same DAC counts and telemetry on every tick; with the gate
    open the weights move (the learning statements ran), with the default gate the random
    counts keep it closed and nothing is learned (the veto)."""
    core, lib = request.getfixturevalue(which)
    n = 8
    host, twin, per_leg = HostCore(lib, n), CoreTwin(core, n), CoreTwin(core, n, per_leg=True)
    rng = np.random.default_rng(3)
    moved = 0
    for k in range(2400):
        if k % 600 == 5:
            ref, en = int(rng.integers(0, len(core.refs))), bool(k % 1200 != 5)
            for c in (host, twin, per_leg):
                assert c.command(ref, en) == 0
        if k % 600 == 305:
            for c in (host, twin, per_leg):
                c.missed(3)
        vm, v = adc_counts(rng, k, n)
        a, b, c = host.step(vm, v), twin.step(vm, v), per_leg.step(vm, v)
        assert np.array_equal(a, b) and np.array_equal(b, c), k
        if k % 211 == 0:
            assert np.array_equal(as_records(host.telemetry()), twin.telemetry()), k
        moved = max(moved, int(np.abs(twin.signal("lwl1")).max()))
    assert (moved > 0) == (which == "built_open"), moved


def test_the_firmware_learns_on_the_running_robot_bit_exact(des):
    """trot 30 Hz, 6 s on the whole robot, the compiled firmware in the loop and every tick
    checked against the twin: the lift's error over the last 15 strides is well below the
    first 15 strides' and below the law without the learned term (measured on the default build's
    design: 35.9 % without; 10-11 % from 4 s with it)."""
    spec = RunSpec("trot", 30.0, seconds=6.0, seed=0)
    res = run(des, spec, allow_hard_stop=True)
    base = run(_with(des, learning="off"), spec, allow_hard_stop=True, check_twin=False)
    assert res.bit_exact
    tr, tb = res.trajectory, base.trajectory
    def worst(t, t0):
        return float(window_cycle_metric(t["q_m"], t["q_ref_m"], t["q_ref_m"], t["t_s"], 30.0,
                                         t0, 15).max())
    first, last, without = worst(tr, 0.2), worst(tr, 5.4), worst(tb, 5.4)
    assert last < 0.75 * without, (first, last, without)
    assert last < first, (first, last)


def test_float_loop_learns_the_same_term(des, built):
    """The float loop (the same statements in real arithmetic) on the fixed core's own
    closed-loop ADC counts: its learned drive follows the core's within 2 % of the drive
    range over 2.5 s (the same input, so only the arithmetic differs)."""
    core, lib = built
    spec = RunSpec("trot", 30.0, seconds=2.5, seed=1)
    res = run(des, spec, allow_hard_stop=True, check_twin=False)
    tr = res.trajectory
    fc = FloatCore(des, core, 1)
    twin = CoreTwin(core, 1)
    ref = [r["key"] for r in core.refs].index("trot-30Hz")
    fc.command(ref, True)
    twin.command(ref, True)
    vm, v = tr["vm_counts"], tr["v_counts"]
    scale = np.array([p.signals["du1"].scale for p in core.programs])
    du_f, du_x = [], []
    for k in range(len(vm)):
        fc.step(vm[k:k + 1], v[k:k + 1])
        twin.step(vm[k:k + 1], v[k:k + 1])
        du_f.append(fc.loop.sig["du1"][0].copy())
        du_x.append(twin.signal("du1")[0] * scale)
    du_f, du_x = np.array(du_f), np.array(du_x)
    assert np.abs(du_x).max() > 5.0                         # it learned something
    assert np.abs(du_f - du_x).max() < 0.02 * des.board.headroom_V * 2, np.abs(du_f - du_x).max()


def test_the_segmented_twin_check_sees_the_learning_state(des, tmp_path, monkeypatch):
    """The twin check in segments (each twin started from the compiled core's state) on a
    learning run: nothing on the run, and a learned weight or a leg's pending restart
    the twin does not reach (one bit of the C's image at a segment's start) is found at the
    end of the segment before it (or, once it moved the drive, at that tick)."""
    r = run(des, RunSpec("trot", 10.0, seconds=0.45), cache=tmp_path, check_twin=False)
    core, stream = r.stream
    lib = next(tmp_path.rglob(LIBRARY))
    assert whole_run.twin_check(core, [stream], lib, segment_ticks=128) == [(0, None)]
    real = twin_check_mod._c_images
    for field, where in (("lwl", "tx"), ("lpend", "ctrl")):
        def corrupted(host, streams, at, field=field, where=where):
            out = real(host, streams, at)
            cs = CoreState(core, host, lib.parent / f"{host.prefix}_ctrl.h")
            if where == "tx":
                off = cs.layout.ctrl.tx.offset + getattr(cs.layout.tx, field).offset
            else:
                off = getattr(cs.layout.ctrl, field).offset
            out[at.index((0, 768)), off] ^= 1
            return out

        monkeypatch.setattr(twin_check_mod, "_c_images", corrupted)
        bad = whole_run.twin_check(core, [stream], lib, segment_ticks=128)
        assert bad[0][0] >= 1, (field, bad)
        assert bad[0][1].startswith("tick 767: the twin's state after it differs") or \
            int(bad[0][1].split(":")[0].split()[1]) >= 768, (field, bad)


def test_the_learning_routine_reads_only_what_it_can_see(built):
    """The learning section prints as its own routine, after the tick stored its state: a
    carried state's source is read from that state (rec0 -> t->rec_p[0]), and a statement
    that reads a carried state itself (by then the next tick's) is refused."""
    core, _ = built
    p = core.programs[0]
    names = learn_names(p, c_names(p))
    assert names["rec0"] == "t->rec_p[0]" and names["du1"] == "t->du[1]"
    ctx = _shared_context(core.programs)
    assert ctx["learn_stmts"] and all("la != 0" not in e["guard"] for e in ctx["learn_stmts"])
    assert not any(e["dst"].startswith("t->lw") for e in ctx["stmts"])   # weights: in the routine
    bad = [copy.deepcopy(q) for q in core.programs]
    for q in bad:
        q.pick("lqp1", "free_p1", "lq1", None)
    with pytest.raises(CodegenError, match="free_p1"):
        _shared_context(bad)
