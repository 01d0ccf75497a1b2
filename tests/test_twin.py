"""The stacked twin (all legs in one evaluation, what CoreTwin runs) computes the very
integers of the per-leg reference twin: every signal and residual of every tick, on inputs
that reach every 16-bit count, close the gate, count the recovery down, miss ticks and
change the command; and on programs whose legs differ in shifts, clamps, terms and carry.
(tests/test_codegen.py and tests/test_sil.py compare CoreTwin with the compiled C.)"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from hamrgen.codegen.render import build_core
from hamrgen.codegen.twin import CoreTwin
from hamrgen.checks.fuzz import load_design


@pytest.fixture(scope="module")
def core():
    return build_core(load_design())


def _inputs(k: int, n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    kind = (k // 60) % 5
    if kind == 0:     # quiet, near the operating point: the gate opens, recovery counts down
        vm = 1843 + rng.integers(-2, 3, (n, 8))
        return vm, vm + rng.integers(-1, 2, (n, 8))
    if kind == 1:     # any 16-bit count (saturated at the ADC full scale)
        return rng.integers(0, 2 ** 16, (n, 8)), rng.integers(0, 2 ** 16, (n, 8))
    if kind == 2:     # rails, alternating
        vm = np.where((np.arange(8) + k) % 2, 4095, 0) * np.ones((n, 1), int)
        return vm, 4095 - vm
    if kind == 3:
        return rng.integers(0, 4096, (n, 8)), rng.integers(0, 4096, (n, 8))
    vm = 1843 + rng.integers(-400, 400, (n, 8))
    return vm, np.clip(vm + rng.integers(-30, 30, (n, 8)), 0, 4095)


def _run_both(core, n: int, ticks: int, seed: int) -> dict:
    """Steps a stacked and a per-leg twin side by side, asserting equal state every tick;
    returns what the inputs reached (so the comparison is known not to be blind)."""
    fast, ref = CoreTwin(core, n), CoreTwin(core, n, per_leg=True)
    rng = np.random.default_rng(seed)
    seen = {"gate": set(), "rec": set(), "in": set(), "dac": set()}
    n_refs = len(core.refs)
    for k in range(ticks):
        if k % 150 == 7:   # command changes, to some instances only, enable and disable
            which = rng.random(n) < 0.6
            r, en = int(rng.integers(0, n_refs)), bool(k % 450 != 7)
            assert fast.command(r, en, which) == ref.command(r, en, which)
        if k % 97 == 40:   # missed ticks (resync), including the wrapping report
            fast.missed(3)
            ref.missed(3)
        if k % 311 == 100:
            fast.missed(2 ** 32 - 1, slice(0, 1))
            ref.missed(2 ** 32 - 1, slice(0, 1))
        if k == ticks // 2:   # reset in the middle: the first-tick rule once more
            fast.init()
            ref.init()
            fast.command(0, True)
            ref.command(0, True)
        vm, v = _inputs(k, n, rng)
        seen["in"].update(np.unique(vm).tolist())
        a, b = fast.step(vm, v), ref.step(vm, v)
        assert a.dtype == b.dtype and np.array_equal(a, b), k
        assert np.array_equal(fast.telemetry(), ref.telemetry()), k
        st = fast.legs
        for name, row in st.rows.items():
            if name and name in ref.tx[0].sig:
                assert np.array_equal(st.S[:, row].T, ref.signal(name)), (k, name)
        for key, r in st.res_rows.items():
            # a leg that does not carry has no residual there (the stacked one: 0)
            want = np.stack([t.resid.get(key, np.zeros(n, np.int64)) for t in ref.tx])
            assert np.array_equal(st.R[:, r], want), (k, key)
        seen["gate"].update(np.unique(fast.gate_open).tolist())
        seen["rec"].update(np.unique(fast.signal("rec_p0")).tolist())
        seen["dac"].update(np.unique(a).tolist())
    return seen


def test_stacked_twin_equals_the_per_leg_twin(core):
    seen = _run_both(core, n=6, ticks=900, seed=3)
    reload = core.programs[0].stmts[[s.kind for s in core.programs[0].stmts].index("count")].const
    assert seen["gate"] == {0, 1}
    assert 0 in seen["rec"] and reload in seen["rec"] and any(0 < r < reload for r in seen["rec"])
    assert max(seen["in"]) > 60000 and min(seen["in"]) == 0      # beyond the ADC full scale
    lo, hi = core.programs[0].dac_limits
    assert {lo, hi, core.u0_counts} <= seen["dac"]                # clamps and disabled output


def test_stacked_twin_handles_legs_that_differ(core):
    """Per-leg shifts (one leg's carried statement at shift 0, hence no residual), per-leg
    clamps and reloads, terms one leg has and another lacks, a product's shift."""
    c = copy.deepcopy(core)
    progs = c.programs

    def edit(leg: int, key: str, **kw) -> None:
        sts = progs[leg].stmts
        i = next(i for i, s in enumerate(sts) if s.key == key)
        sts[i] = replace(sts[i], **kw)

    def stmt(leg: int, key: str):
        return next(s for s in progs[leg].stmts if s.key == key)

    xa5 = stmt(3, "xa5")
    edit(3, "xa5", shift=0, carry=False, const=xa5.const >> xa5.shift,
         terms=[(int(round(k / 2 ** xa5.shift)), s) for k, s in xa5.terms])
    xp2 = stmt(1, "xp2")
    assert xp2.carry
    edit(1, "xp2", shift=xp2.shift - 1, terms=[(k // 2, s) for k, s in xp2.terms])
    edit(2, "cmd0", clamp=(100, 3000))
    edit(1, "cmd1", terms=[t for t in stmt(1, "cmd1").terms if t[1] != "e3"])
    edit(0, "inn0", terms=list(stmt(0, "inn0").terms) + [(5, "f_mv1")])
    edit(2, "dd0", shift=stmt(2, "dd0").shift + 1)
    rec = stmt(3, "rec0")
    edit(3, "rec0", const=rec.const // 2)
    st = CoreTwin(c, 1).legs
    assert any(g.cmask is not None for g in st.groups)   # the shift-0 leg is masked
    _run_both(c, n=3, ticks=400, seed=5)


def test_stacked_twin_refuses_legs_of_different_structure(core):
    c = copy.deepcopy(core)
    c.programs[2].stmts = c.programs[2].stmts[:-1]
    with pytest.raises(ValueError, match="statement structure"):
        CoreTwin(c, 1)


@pytest.mark.parametrize("key", ["vm0", "xb0"])
def test_stacked_twin_asserts_the_int32_range_like_the_per_leg_twin(core, key):
    """A statement whose shift is taken away overflows int32: both twins raise, also for a
    guarded statement (xb0: the recovery branch) on a tick where its guard discards it."""
    c = copy.deepcopy(core)
    for p in c.programs:
        i = next(i for i, s in enumerate(p.stmts) if s.key == key)
        p.stmts[i] = replace(p.stmts[i], shift=0, carry=False)
    vm = np.full((1, 8), 4000)
    for per_leg in (True, False):
        twin = CoreTwin(c, 1, per_leg=per_leg)
        with pytest.raises(OverflowError, match="outside int32"):
            for _ in range(3):
                twin.step(vm, vm)


def _integrator_run(core, xr_m: float, run: list[bool]) -> tuple[list[int], list[int]]:
    """One transmission at rest counts, a constant swing reference ``xr_m``: its
    integrator zi0 and command cmd0, tick by tick, with the run flag as given."""
    from hamrgen.codegen.twin import TransmissionTwin
    prog = core.programs[0]
    t = TransmissionTwin(prog, 1)
    xr = np.zeros((1, 4), np.int64)
    xr[0, 0] = round(xr_m / prog.signals["xr0"].scale)
    uf = np.full((1, 2), round(112.5 / prog.signals["uf0"].scale))
    rest = np.full((1, 2), 1843)
    zi, cmd = [], []
    for r in run:
        out = t.step(rest, rest, xr, uf, None, np.array([r]))
        zi.append(int(t.sig["zi0"][0]))
        cmd.append(int(out[0, 0]))
    return zi, cmd


@pytest.fixture(scope="module")
def core_i():
    """The checked-in design with integral action (k_i derived; the gains only)."""
    from hamrgen.design.pipeline import design
    d = load_design()
    return build_core(design(d.identification, replace(d.options, k_i=None, integral="both"),
                             d.reference_set, reuse=d))


def test_stacked_twin_equals_the_per_leg_twin_with_integral_action(core_i):
    seen = _run_both(core_i, 6, 700, 3)
    assert {0, 1} <= seen["gate"] and len(seen["dac"]) > 100


def test_integrator_integrates_resets_when_disabled_and_holds_on_a_rail(core_i):
    """Integral action in the tick: the integrated error grows while the loop runs, is 0 on
    a tick the core does not drive (no wound-up integral when it is enabled again), and
    does not grow while the command sits on a drive rail (anti-windup)."""
    core = core_i
    assert "zi0" in core.programs[0].signals
    lo, hi = core.programs[0].dac_limits
    zi, cmd = _integrator_run(core, 5e-6, [True] * 20 + [False] + [True] * 3)
    assert all(lo < c < hi for c in cmd[:20])
    assert zi[2] > 0 and all(b > a for a, b in zip(zi[2:20], zi[3:20]))
    assert zi[20] == 0 and 0 < zi[22]
    zi, cmd = _integrator_run(core, 3e-3, [True] * 20)   # far off: the drive saturates
    assert all(c == hi for c in cmd[1:])
    assert all(z == 0 for z in zi)
