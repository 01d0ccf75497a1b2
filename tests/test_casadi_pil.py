"""The CasADi comparison on the PIL's recorded streams (hamrgen.targets.cortex_m.casadi_pil): CasADi's
C of the same tick replayed with the float core's sequencer inputs; its host double build
matches the float core (and stops matching when an input is wrong); one short QEMU run."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from hamrgen.codegen.casadi_tick import ref_size, casadi_first_state, casadi_tick, state_size
from hamrgen.report.build import casadi_lines
from hamrgen.targets.cortex_m import casadi_pil as cp
from hamrgen.targets.cortex_m import pil
from pil_fixtures import trot30  # noqa: F401  (session fixture shared with test_pil.py)

pytestmark = pytest.mark.skipif(bool(pil.tools_missing()), reason="needs gcc, arm-none-eabi-gcc, qemu")


@pytest.fixture(scope="module")
def streams(trot30):
    des, core, fw, lib = trot30
    return (pil.nominal_streams(des, core, lib, replicas=1)
            + pil.fault_streams(des, core, lib, ["dropped-ticks", "noise-burst"], after_s=0.2))


def test_tick_init_then_tick_is_the_first_tick_rule(trot30):
    """The reset state tick_init gives, then the steady tick == the first tick with the rule."""
    _, core, _, _ = trot30
    progs = core.programs
    rng = np.random.default_rng(3)
    vm, v = rng.integers(1700, 2400, 8).astype(float), rng.integers(1700, 2400, 8).astype(float)
    ref = rng.normal(0, 1e-5, ref_size(progs))
    first = casadi_tick(progs, first=True)(vm, v, np.zeros(state_size(progs)), ref, 0)
    steady = casadi_tick(progs)(vm, v, casadi_first_state(progs)(vm, v), ref, 0)
    for a, b in zip(first, steady):
        np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-12, atol=1e-12)
    # without the reset state the first tick differs (the check above can fail)
    plain = casadi_tick(progs)(vm, v, np.zeros(state_size(progs)), ref, 0)
    assert not np.allclose(np.array(plain[0]), np.array(first[0]))


def test_host_double_build_matches_the_float_core_and_fails_on_wrong_inputs(trot30, streams, tmp_path):
    des, core, fw, lib = trot30
    # the dropped-ticks fault's resync tick is gated anyway (50 stale ticks): one stream more
    # with single missed ticks, where the resync veto decides the correction
    trot = next(s for s in streams if s.name.startswith("trot") and "air" in s.name)
    ops = trot.ops.copy()
    ops[[300, 900, 901]] = pil.OP_MISSED
    streams = [*streams, dataclasses.replace(trot, name="trot with missed ticks", ops=ops)]
    inputs = cp.reference_inputs(des, core, streams)
    n = sum(s.steps for s in streams)
    assert inputs.ref.shape == (n, ref_size(core.programs)) and inputs.float_dac.shape == (n, 8)
    assert np.count_nonzero(inputs.flags & cp.FIRST) == len(streams)
    assert np.count_nonzero(inputs.flags & cp.RESYNC) == 3     # after the dropped ticks, 300, 901
    assert 0 < np.count_nonzero(inputs.flags & cp.ENABLED) < n          # estimator streams: u_0
    exe = cp.build_host(core, cp.generate(core, tmp_path / "d", "double"), fw)

    def host_diff(inp: cp.Inputs) -> tuple[int, int, str | None]:
        f = tmp_path / "in.bin"
        f.write_bytes(inp.records())
        out = pil.run_host(exe, f, tmp_path / "h")
        assert len(out.dac) == n
        return cp._compare(streams, out.dac, inputs.float_dac)

    n_bad, max_bad, _ = host_diff(inputs)
    assert max_bad <= cp.HOST_MAX_DIFF_COUNTS and n_bad <= cp.HOST_MAX_DIFF_FRACTION * n
    # each input the harness takes from Python matters: a wrong one is caught and named
    no_resync = dataclasses.replace(inputs, flags=inputs.flags & ~np.uint8(cp.RESYNC))
    no_reset = dataclasses.replace(inputs, flags=inputs.flags & ~np.uint8(cp.FIRST))
    ref = inputs.ref.copy()
    ref[500:, 0] += 2e-5                                 # a shifted swing reference of leg 0
    for bad in (no_resync, no_reset, dataclasses.replace(inputs, ref=ref)):
        n_bad, max_bad, first = host_diff(bad)
        assert n_bad > cp.HOST_MAX_DIFF_FRACTION * n or max_bad > cp.HOST_MAX_DIFF_COUNTS, first
        assert "DAC channel" in first


def test_casadi_on_cortex_m4_beside_the_fixed_point_core_on_the_same_ticks(trot30, streams):
    des, core, fw, lib = trot30
    # the build's subset: prefixes of the streams, whose fixed-point counts are the full run's
    subset = [(i, min(len(s.ops), 600)) for i, s in enumerate(streams)]
    short = cp.take(streams, subset)
    assert all(s.steps <= 600 for s in short) and short[-1].fault_end == streams[-1].fault_end
    full = pil.run(des, core, lib, fw, streams=streams, targets=("cortex-m4",), opts=("-O2",))
    part = pil.run(des, core, lib, fw, streams=short, targets=("cortex-m4",), opts=("-O2",),
                   adversarial=False)
    assert full.ok and part.ok
    at = cp.positions(streams, subset)
    assert np.array_equal(part.recorded("cortex-m4 -O2"), full.recorded("cortex-m4 -O2")[at])
    res = cp.run(des, core, fw, short, fixed={"cortex-m4": part.recorded("cortex-m4 -O2")},
                 targets=("cortex-m4",), precisions=("float",), subsample="test prefixes")
    assert res.ok, res.first_failure()
    fixed, flt = res.row("fixed", "cortex-m4"), res.row("float", "cortex-m4")
    assert 1000 < fixed.median <= fixed.max < 20000
    assert 2000 < flt.median <= flt.max < 50000 and flt.flash_bytes > 1000
    assert flt.max_abs_vs_fixed <= 8       # fixed-point vs float arithmetic: a few counts at most
    assert res.ratios()["cortex-m4 hamrgen / CasADi float"] == pytest.approx(fixed.mean / flt.mean, abs=0.01)
    doc = res.document()
    json.dumps(doc)
    text = "\n".join(casadi_lines(doc))
    assert "same recorded streams" in text and "CasADi float (hard-float FPv4-SP) | cortex-m4" in text
    assert "not cycles" in text and "favours CasADi" in text
