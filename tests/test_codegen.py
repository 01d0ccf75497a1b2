"""Fixed-point C core: strict builds, bit-exact twin, bounds, determinism, bad input."""

from __future__ import annotations

import copy
import json
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from conftest import adc_counts, run_main
from hamrgen.codegen.firmware import build_host
from hamrgen.sil.host import HostCore, as_records
from hamrgen.codegen.casadi_tick import casadi_tick, ref_size, state_size
from hamrgen.codegen.render import build_core, render, write
from hamrgen.codegen.twin import CoreTwin
from hamrgen.design import artifact
from hamrgen.design.pipeline import DesignOptions, ReferenceSet, derived_k_i, design
from hamrgen.errors import UserError
from hamrgen.codegen.floatloop import FloatCore, FloatLoop
from hamrgen.plant.drives import small_signal_drive_V
from hamrgen.plant.rig import RobotPlant

REPO = Path(__file__).resolve().parents[1]
STRICT = "-std=c99 -Wall -Wextra -Wconversion -Wsign-conversion -Wshadow -pedantic -Werror"


@pytest.fixture(scope="module")
def des(default_ident):
    """The paper's law (k_i = 0, no learned term); built_i and built_l add integral action."""
    return design(default_ident, DesignOptions(k_i=0.0, learning="off"),
                  ReferenceSet(freqs_Hz=(20.0, 50.0), gaits=("trot", "pronk")))


@pytest.fixture(scope="module")
def built(des, tmp_path_factory):
    out = tmp_path_factory.mktemp("fw") / "firmware"
    core = build_core(des)
    write(core, des, out)
    return core, out, build_host(out)


@pytest.fixture(scope="module")
def built_i(des, tmp_path_factory):
    """The same design with integral action (k_i derived): the integrators, their reset
    and anti-windup in the tick."""
    des_i = design(des.identification, replace(des.options, k_i=None, integral="both"),
                   des.reference_set, reuse=des)
    out = tmp_path_factory.mktemp("fw_i") / "firmware"
    core = build_core(des_i)
    assert "zi0" in core.programs[0].signals
    write(core, des_i, out)
    return core, out, build_host(out)


@pytest.fixture(scope="module")
def built_l(des, tmp_path_factory):
    """Integral action on the lifts alone (the option's default): no swing integrator."""
    des_l = design(des.identification, replace(des.options, k_i=None), des.reference_set, reuse=des)
    out = tmp_path_factory.mktemp("fw_l") / "firmware"
    core = build_core(des_l)
    sig = core.programs[0].signals
    assert "zi1" in sig and "zi0" not in sig and "free_p1" in sig and "free_p0" not in sig
    write(core, des_l, out)
    return core, out, build_host(out)


@pytest.fixture(scope="module")
def built_g(des, tmp_path_factory):
    """The lift integral and the stop guard on one of the references (pronk 20 Hz): the
    per-reference flag, the guard's per-leg envelope centre and its push in 32 bits."""
    des_g = design(des.identification, replace(des.options, k_i=None, stop_guard="lift",
                                               stop_guard_refs=("pronk-20Hz",)),
                   des.reference_set, reuse=des)
    out = tmp_path_factory.mktemp("fw_g") / "firmware"
    core = build_core(des_g)
    assert "sgp1" in core.programs[0].signals and "sgon" in core.programs[0].inputs
    write(core, des_g, out)
    return core, out, build_host(out)


@pytest.fixture(scope="module")
def built_slow(des, tmp_path_factory):
    """A slow lift integral (k_i a 25th of the derived one: T_i 5 times longer). Its L_i
    is so small that the error's own integers cannot hold the integral's limit in 32
    bits, so every leg integrates in a coarser scale, its rounding fed back."""
    o = des.options
    k_i = derived_k_i(des.identification, o.k_p, o.k_d, o.k_u, des.reference_set)[0] / 25
    des_s = design(des.identification, replace(o, k_i=k_i), des.reference_set, reuse=des)
    out = tmp_path_factory.mktemp("fw_s") / "firmware"
    core = build_core(des_s)
    write(core, des_s, out)
    return core, out, build_host(out), des_s


def test_a_slow_integral_keeps_its_whole_limit_in_a_coarser_scale(built_slow):
    """The exact integrator (the error's own integers) would cap this integral at a
    fraction of the drive headroom; the rescaled one reaches it on every leg."""
    core, _, _, des_s = built_slow
    for p, ctl in zip(core.programs, des_s.controllers):
        zi, e = p.signals["zi1"], p.signals["e2"]
        assert zi.scale > e.scale                       # coarser than the error's
        zmax = des_s.board.headroom_V / np.abs(ctl.Li[:, 1]).max()
        assert zi.bound == pytest.approx(zmax * 1.02, rel=1e-6)  # the whole headroom
        assert (2 ** 31 - 1) * e.scale < zmax           # which the error's scale cannot hold


def test_generated_c_is_integer_only_and_headed(built):
    core, out, _ = built
    for name in ("hamr_ctrl.c", "hamr_ctrl.h", "hamr_ctrl_host.h", "hamr_meta.h", "hamr_tables.c"):
        text = (out / name).read_text()
        assert text.startswith("/* Generated by hamrgen ") and core.design_hash[:16] in text
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        for bad in ("float", "double", "malloc", "math.h", "<stdlib.h>"):
            assert bad not in code, (name, bad)


@pytest.mark.parametrize("which", ["built", "built_i", "built_l", "built_slow", "built_g"])
def test_twin_and_compiled_c_agree_on_every_tick(which, request):
    """>= 1e5 ticks of random, rail/alternating and realistic inputs, with command changes
    (enable and disable: the integrators' reset; integral action off and on), on the
    proportional and the integral cores."""
    core, out, lib = request.getfixturevalue(which)[:3]
    n, ticks = 64, 1600
    host, twin = HostCore(lib, n), CoreTwin(core, n)
    rng = np.random.default_rng(7)
    for k in range(ticks):
        if k % 400 == 5:
            ref, en = int(rng.integers(0, len(core.refs))), bool(k % 800 != 5)
            assert host.command(ref, en) == 0 and twin.command(ref, en) == 0
        if k % 400 == 205:   # an overrun reported by the HAL
            host.missed(3)
            twin.missed(3)
        if k % 400 in (105, 255):   # integral action off (a rig's floor), then on again
            host.integral(k % 400 == 255)
            twin.integral(k % 400 == 255)
        if k % 400 == 305:   # nothing, and the largest report (wraps the phase)
            host.missed(0)
            twin.missed(0)
            host.missed(2 ** 32 - 1)
            twin.missed(2 ** 32 - 1)
        vm, v = adc_counts(rng, k, n)
        a, b = host.step(vm, v), twin.step(vm, v)
        assert np.array_equal(a, b), k
        assert np.all((a >= 0) & (a <= 4095))
        if k % 97 == 0:
            assert np.array_equal(as_records(host.telemetry()), twin.telemetry()), k
    assert host.command(len(core.refs), True) == -1 and twin.command(len(core.refs), True) == -1
    tel = as_records(host.telemetry())
    assert np.all(tel["clamped"] > 0) and np.all(tel["tick"] == ticks)


def test_integral_action_off_holds_the_integrators_at_zero_in_the_c_too(built_l):
    """<prefix>_ctrl_integral(c, 0), as the rig's firmware calls it on its fixed floor: the
    lift integrators stay at zero while it is off and run again once it is on, and the C
    gives the twin's DAC counts on every tick, so the C honours the call too (an integrator
    the C kept running would move its drive away from the twin's within ticks)."""
    core, _, lib = built_l
    n = 8
    host, twin = HostCore(lib, n), CoreTwin(core, n)
    rng = np.random.default_rng(3)
    for c in (host, twin):
        c.integral(False, which=list(range(n // 2)))
        assert c.command(0, True) == 0
    seen_on, seen_off = 0, 0
    for k in range(1200):
        if k == 800:   # on again for every instance
            host.integral(True)
            twin.integral(True)
        vm, v = adc_counts(rng, k, n)
        a, b = host.step(vm, v), twin.step(vm, v)
        assert np.array_equal(a, b), k
        zi = twin.signal("zi_p1")
        if k < 800:
            assert np.all(zi[:n // 2] == 0), k
        seen_off += int(np.any(zi[n // 2:] != 0))
        seen_on += int(k > 850 and np.any(zi[:n // 2] != 0))
    assert seen_off > 0 and seen_on > 0


def test_fixed_point_estimate_tracks_float_within_half_a_percent(des, built):
    core, _, _ = built
    for f in (10.0, 50.0):
        for contact in (False, True):
            plant = RobotPlant(des.robot, contact=contact, seed=3)
            loop, twin = FloatLoop(core.programs), CoreTwin(core, 1)
            idle_V = FloatCore(des, core).ath_idle_m   # disabled: the idle anchor thresholds
            amp = small_signal_drive_V(plant.params, f, 150e-6).reshape(1, 4, 2)
            s = plant.reset()
            dq, q = [], []
            for k in range(int(12 / f * 2500)):
                u = 112.5 + amp * np.sin(2 * np.pi * f * k / 2500 + np.array([0, np.pi / 2]))
                dac = loop.step(s.vm_counts, s.v_counts, np.zeros((1, 4, 4)), u, feedback=False,
                                anchor_m=idle_V)
                twin.step(s.vm_counts, s.v_counts)
                xi = twin.x_hat()[0]
                qi = np.array([[xi[leg, j] * core.programs[leg].signals[f"x{j}"].scale
                                for j in (0, 2)] for leg in range(4)])
                dq.append(qi - loop.x_hat[0][:, [0, 2]])
                q.append(plant.truth().q_m[0].reshape(4, 2))
                s = plant.step(dac)
            pct = 100 * np.abs(dq).max(axis=0) / np.ptp(np.array(q), axis=0)
            assert pct.max() <= 0.5, (f, contact, pct)


def test_strict_cross_builds_and_no_runtime_calls(built, tmp_path):
    _, out, _ = built
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc not installed (.ci/run installs it)")
    for cpu in ("cortex-m3", "cortex-m4"):
        objs = []
        for src in ("hamr_ctrl.c", "hamr_tables.c"):
            obj = tmp_path / f"{cpu}-{src}.o"
            proc = subprocess.run(["arm-none-eabi-gcc", *STRICT.split(), "-O2", f"-mcpu={cpu}",
                                   "-mthumb", "-c", str(out / src), "-o", str(obj)],
                                  capture_output=True, text=True)
            assert proc.returncode == 0, proc.stderr
            objs.append(obj)
        und = subprocess.run(["arm-none-eabi-nm", "-u", *map(str, objs)], capture_output=True,
                             text=True).stdout
        assert not re.search(r"__aeabi_(l|ul)div|__aeabi_[fd]|__(add|sub|mul|div)[sd]f3", und), und


def test_sanitizer_run_and_cppcheck(built):
    _, out, _ = built
    proc = subprocess.run(["make", "-s", "-C", str(out), "sanitize"], capture_output=True, text=True)
    assert proc.returncode == 0 and "ok 200000 ticks" in proc.stdout, proc.stdout + proc.stderr
    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck not installed (.ci/run installs it)")
    proc = subprocess.run(["cppcheck", "--quiet", "--error-exitcode=1", "--std=c99",
                           "--enable=warning,style,performance,portability",
                           str(out / "hamr_ctrl.c"), str(out / "hamr_tables.c")],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_generation_is_deterministic(des, built, tmp_path):
    core, out, _ = built
    again = tmp_path / "again"
    write(build_core(des), des, again)
    for name in ("hamr_ctrl.c", "hamr_ctrl.h", "hamr_tables.c", "Makefile"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name


def test_every_statement_is_provably_in_range(built):
    core, _, _ = built
    for p in core.programs:
        for st in p.stmts:
            assert st.acc_bound < 2 ** 62, (p.leg, st.target)
            assert all(abs(k) < 2 ** 31 for k, _ in st.terms)
        for s in p.signals.values():
            assert s.int_bound < 2 ** 31, (p.leg, s.name)


def test_sums_proven_below_2_31_are_printed_in_32_bits(built_g, tmp_path):
    """The stop guard's push (one product, bounded by the drive range) takes the largest
    shift whose sum, rounding half included, stays below 2^31, and C prints it with 32-bit
    products; the estimate about the envelope's centre is a 32-bit sum with a per-leg
    constant. The same integers as the 64-bit rule (the twin test above runs this core);
    on Cortex-M the push has no 64-bit multiply (smull / smlal)."""
    core, out, _ = built_g
    push = [next(s for s in prog.stmts if s.target == "sgp1") for prog in core.programs]
    for st in push:
        half = 1 << (st.shift - 1)
        assert st.shift > 0 and st.acc_bound + half < 2 ** 31
        assert max(abs(k) for k, _ in st.terms) >= 256   # NARROW_MIN_COEF steps kept
    # the legs' shared shift is the largest such: one more would overflow some leg's sum
    assert len({st.shift for st in push}) == 1
    assert any(2 * st.acc_bound + (1 << st.shift) >= 2 ** 31 - 2 ** 20 for st in push)
    code = (out / "hamr_ctrl.c").read_text()
    push = re.search(r"/\* sgp1 \[V\][^\n]*\n(.*?)/\* cmd1 \[V\]", code, re.S).group(1)
    assert "int32_t a32 = (k->k[" in push and "int64_t" not in push and "_rnd32(" in push
    centre = re.search(r"\n\s*sgs1 = xn2 \+ k->k\[\d+\];", code)
    assert centre, "the envelope centre is a 32-bit sum with its per-leg constant"
    assert re.search(r"\n\s*cmd1 = cml1 - sgp1;", code)


def test_a_narrow_sum_keeps_its_coefficient_or_takes_64_bits():
    """Program.lin(narrow=True): a coefficient that would keep fewer than NARROW_MIN_COEF
    steps in 32 bits takes the 64-bit shift instead (no silent loss of a gain)."""
    from hamrgen.codegen.plan import NARROW_MIN_COEF, Program, Signal
    # a 3700-count push from a source of 2^20 / 2^26 integers: about 2^31 / 2^20 = 2048
    # steps of coefficient in 32 bits (kept), or 32 (too coarse: 64 bits, 2^29 and more)
    for x_bits, want32 in ((20, True), (26, False)):
        p = Program("FL")
        p.signals["x"] = Signal("x", 1.0, 2.0 ** x_bits, "m")
        p.signals["y"] = Signal("y", 1.0, 3700.0, "V")
        p.lin("y", [(3700.0 / 2.0 ** x_bits, "x")], narrow=True)
        st = p.stmts[-1]
        half = 1 << (st.shift - 1) if st.shift else 0
        assert (st.acc_bound + half < 2 ** 31) == want32, (x_bits, st.shift)
        assert abs(st.terms[0][0]) >= (NARROW_MIN_COEF if want32 else 2 ** 29)


def test_a_shared_shift_that_would_coarsen_one_leg_takes_64_bits_on_every_leg():
    """The legs share one shift (the smallest of their own). Two legs whose pushes differ
    64-fold (3700 and 236,800 counts from 2^20 integers): their own 32-bit shifts are 19
    and 13, and at 13 the first leg's coefficient would keep 1850 / 64 = 29 steps. So the
    statement is marked WIDE and both legs take their 64-bit shift (the shared one, 33:
    coefficients of 2^24 steps and more). The same when one leg took its 64-bit shift alone
    (its own check failed) and the other's 32-bit shift would be the shared one. Two equal
    legs keep their shared 32-bit shift."""
    from hamrgen.codegen.plan import NARROW_MIN_COEF, WIDE, Program, Signal, shared_shifts

    def leg(push: float, forced: dict, x_bits: int = 20) -> Program:
        p = Program("FL", forced=dict(forced))
        p.signals["x"] = Signal("x", 1.0, 2.0 ** x_bits, "m")
        p.signals["y"] = Signal("y", 1.0, push, "V")
        p.lin("y", [(push / 2.0 ** x_bits, "x")], narrow=True)
        return p

    def settle(legs: tuple[tuple[float, int], ...]) -> list[Program]:
        forced: dict = {}
        for _ in range(6):
            progs = [leg(b, forced, x) for b, x in legs]
            new = shared_shifts(progs, forced)
            if "y" in new and all(p.stmts[0].shift == new["y"] for p in progs) and new == forced:
                return progs
            forced = new
        raise AssertionError("did not settle")
    alone = [leg(b, {}, x).stmts[0] for b, x in ((3700.0, 20), (3700.0 * 64, 20), (3700.0, 25))]
    assert [st.shift for st in alone[:2]] == [19, 13] and all(st.narrow for st in alone[:2])
    assert not alone[2].narrow           # 3700 / 2^25 at 19: 58 steps, so 64 bits alone
    both = settle(((3700.0, 20), (3700.0, 20)))
    assert all(p.stmts[0].narrow and p.stmts[0].acc_bound < 2 ** 31 for p in both)
    # a 64-fold push, and a leg that took its 64-bit shift alone (at the other's 13 it would
    # keep 1.8 steps): both mixes take the 64-bit shift on every leg
    for mix in (((3700.0, 20), (3700.0 * 64, 20)), ((3700.0 * 64, 20), (3700.0, 25))):
        mixed = settle(mix)
        assert all(not p.stmts[0].narrow and p.stmts[0].acc_bound >= 2 ** 31 for p in mixed), mix
        assert len({p.stmts[0].shift for p in mixed}) == 1
        assert all(abs(p.stmts[0].terms[0][0]) >= 2 ** 19 > NARROW_MIN_COEF for p in mixed)
        assert ("y" + WIDE) in mixed[0].forced


def test_bounds_that_do_not_fit_32_bits_are_refused(des):
    huge = [replace(c, L=c.L * 1e12) for c in des.controllers]
    with pytest.raises(UserError, match=r"signal FL\.cmd0: bound .* does not fit a 32-bit word"):
        build_core(replace(des, controllers=huge))


def cli(*args):
    return subprocess.run([sys.executable, "-m", "hamrgen", *args], capture_output=True,
                          text=True, cwd=REPO)


def test_codegen_cli_bad_input_leaves_the_folder_alone(des, tmp_path):
    good = tmp_path / "d.json"
    artifact.save(des, good)
    out = tmp_path / "fw"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    doc = json.loads(good.read_text())
    doc["format"] = "hamrgen.design/0"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(doc))
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text(good.read_text()[:5000])
    # the refusals in-process (conftest.run_main), the CLI process itself below
    for args, words in (((other,), "is not 'hamrgen.design/1'"), ((corrupt,), "not a readable"),
                        ((good, "--gait", "sine"), "no references for gait(s) sine")):
        proc = run_main("codegen", "--design", *map(str, args), "--out", str(out))
        assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    (out / "hamr_ctrl.c").write_text("/* mine */")   # a name the generator would write
    proc = cli("codegen", "--design", str(good), "--out", str(out))
    assert proc.returncode == 2 and "did not generate" in proc.stderr and "hamr_ctrl.c" in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["hamr_ctrl.c", "keep.txt"]
    for bad, words in (("9lives", "not a usable C symbol prefix"), ("Hamr", "not a usable"),
                       ("a__b", "not a usable"), ("hal", "collides")):
        proc = run_main("codegen", "--design", str(good), "--out", str(tmp_path / "p"), "--prefix", bad)
        assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "p").exists()
    fresh = tmp_path / "fresh"
    proc = cli("codegen", "--design", str(good), "--out", str(fresh), "--explain")
    assert proc.returncode == 0, proc.stderr
    assert "headroom" in proc.stdout and (fresh / "hamr_ctrl.c").exists()
    proc = cli("codegen", "--design", str(good), "--out", str(fresh), "--quiet")  # regenerate
    assert proc.returncode == 0 and (fresh / "core.json").exists()


def test_cortex_m_images_run_under_qemu_with_repeatable_counts(built):
    _, out, _ = built
    if shutil.which("qemu-system-arm") is None or shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("QEMU or arm-none-eabi-gcc not installed (.ci/run installs them)")
    proc = subprocess.run(["make", "-s", "-C", str(out), "m3", "m4"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    counts = []
    for _ in range(2):
        proc = subprocess.run(["make", "-s", "-C", str(out), "bench"], capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr
        counts.append(re.findall(r"(cortex-m\d) ticks \d+ systick_counts \d+ instructions_per_tick (\d+)",
                                 proc.stdout))
    assert counts[0] == counts[1] and len(counts[0]) == 2, counts
    assert all(1000 < int(n) < 100000 for _, n in counts[0])


def test_one_statement_of_the_ir_drives_c_twin_float_and_casadi(des, built):
    """The tick is written once: doubling one coefficient of one IR statement (the LQR
    weight of the swing-position error in cmd0, integer and real alike) changes the
    printed C, the integer twin, the float loop and the CasADi tick."""
    core, _, _ = built
    mutated = copy.deepcopy(core)
    for p in mutated.programs:
        st = next(s for s in p.stmts if s.target == "cmd0")
        st.terms = [(2 * k if src == "e0" else k, src) for k, src in st.terms]
        st.real_terms = tuple((2 * c if src == "e0" else c, src) for c, src in st.real_terms)
    assert render(mutated, des)["hamr_ctrl.c"] != render(core, des)["hamr_ctrl.c"]

    rng = np.random.default_rng(0)
    vm = rng.integers(1800, 2300, (40, 1, 8))
    v = rng.integers(1800, 2300, (40, 1, 8))

    def twin_out(c):
        t = CoreTwin(c, 1)
        t.command(0, True)
        return np.array([t.step(vm[k], v[k]) for k in range(len(vm))])

    def float_out(progs):
        loop = FloatLoop(progs, 1)
        xr = np.full((1, 4, 4), 5e-5)
        uf = np.full((1, 4, 2), des.u0_V)
        ath = FloatCore(des, core).ath_table_m[0]
        return np.array([loop.step(vm[k], v[k], xr, uf, anchor_m=ath) for k in range(len(vm))])

    def casadi_out(progs):
        fn = casadi_tick(progs)
        ref = np.tile(np.r_[np.full(4, 5e-5), [des.u0_V] * 2, [5e-5] * des.anchoring], 4)
        return np.array(fn(vm[5, 0], v[5, 0], np.zeros(state_size(progs)), ref, 0)[0]).ravel()

    assert ref_size(core.programs) == 24 + 4 * des.anchoring
    assert not np.array_equal(twin_out(mutated), twin_out(core))
    assert not np.array_equal(float_out(mutated.programs), float_out(core.programs))
    assert not np.array_equal(casadi_out(mutated.programs), casadi_out(core.programs))
    assert isinstance(casadi_tick(core.programs), ca.Function)


# ---- the interface a firmware tree integrates (issue 12) ----

UBSAN = ["-fsanitize=undefined,signed-integer-overflow", "-fno-sanitize-recover=all"]

OUT_OF_RANGE_MAIN = r"""
#include <stdio.h>
#include "hamr_ctrl.h"
static hamr_ctrl_t c;
int main(void) {
    uint16_t vm[8], v[8], dac[8];
    hamr_ctrl_init(&c);
    (void)hamr_ctrl_command(&c, 0, 1);
    while (fread(vm, sizeof vm, 1, stdin) == 1 && fread(v, sizeof v, 1, stdin) == 1) {
        hamr_ctrl_step(&c, vm, v, dac);
        if (fwrite(dac, sizeof dac, 1, stdout) != 1) return 2;
    }
    return 0;
}
"""


def out_of_range_stream(ticks: int = 300, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The issue's case (FL.swing V = 9216 then 10240 right after init), then the same on
    every channel, then any 16-bit counts mixed with realistic ones."""
    rng = np.random.default_rng(seed)
    vm = np.full((ticks, 8), 2048, np.uint16)
    v = np.full((ticks, 8), 2048, np.uint16)
    v[0, 0], v[1, 0] = 9216, 10240
    for ch in range(8):
        v[2 + 2 * ch, ch], v[3 + 2 * ch, ch] = 9216, 10240
        vm[40 + 2 * ch, ch], vm[41 + 2 * ch, ch] = 65535, 4096
    wild = rng.integers(0, 2 ** 16, (ticks - 80, 8))
    tame = rng.integers(1800, 2300, (ticks - 80, 8))
    mix = rng.random((ticks - 80, 8)) < 0.3
    vm[80:] = np.where(mix, wild, tame)
    v[80:] = np.where(mix[:, ::-1], wild[:, ::-1], tame)
    return vm, v


def run_ubsan(folder: Path, tmp: Path, vm: np.ndarray, v: np.ndarray):
    src = tmp / "oor_main.c"
    src.write_text(OUT_OF_RANGE_MAIN)
    exe = tmp / "oor"
    proc = subprocess.run(["gcc", *STRICT.split(), "-O1", "-g", *UBSAN, f"-I{folder}", "-o", str(exe),
                           str(folder / "hamr_ctrl.c"), str(folder / "hamr_tables.c"), str(src)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    data = b"".join(vm[k].astype("<u2").tobytes() + v[k].astype("<u2").tobytes() for k in range(len(vm)))
    return subprocess.run([str(exe)], input=data, capture_output=True)


@pytest.mark.parametrize("which", ["built", "built_i", "built_g"])
def test_out_of_range_counts_are_ubsan_clean_and_the_twin_agrees(which, request, tmp_path):
    """Any uint16_t count: the core saturates it at the ADC full scale first (UBSan finds
    nothing, the DAC stays in its limits, the twin gives the same counts and telemetry);
    the same program on the core with the saturation taken out overflows int32."""
    core, out, lib = request.getfixturevalue(which)
    vm, v = out_of_range_stream()
    proc = run_ubsan(out, tmp_path, vm, v)
    assert proc.returncode == 0 and proc.stderr == b"", proc.stderr.decode()[-800:]
    dac_c = np.frombuffer(proc.stdout, "<u2").reshape(-1, 8)
    lo, hi = core.programs[0].dac_limits
    assert len(dac_c) == len(vm) and np.all(((dac_c >= lo) & (dac_c <= hi)) | (dac_c == core.u0_counts))
    twin, host = CoreTwin(core, 1), HostCore(lib, 1)
    twin.command(0, True)
    host.command(0, True)
    for k in range(len(vm)):
        d = twin.step(vm[k][None], v[k][None])
        assert np.array_equal(d[0], dac_c[k]) and np.array_equal(host.step(vm[k][None], v[k][None]), d), k
    tel = as_records(host.telemetry())
    assert np.array_equal(tel, twin.telemetry())
    assert tel["clamped"][0] == int((vm > 4095).sum() + (v > 4095).sum()) > 0
    # the test is not blind: without the saturation the overflow comes back
    bare = tmp_path / "bare"
    shutil.copytree(out, bare)
    text = (bare / "hamr_ctrl.c").read_text()
    text, n = re.subn(r"if \(\(\(\(uint32_t\)vm_raw\[0\][^\n]*?\) > HAMR_ADC_MAX\)", "if (0)", text)
    assert n == 1
    (bare / "hamr_ctrl.c").write_text(text)
    proc = run_ubsan(bare, tmp_path, vm[:4], v[:4])
    assert proc.returncode != 0 and b"signed integer overflow" in proc.stderr, proc.stderr.decode()[-800:]


def _function_asm(objdump: str, name: str) -> list[str]:
    m = re.search(rf"<{name}>:\n(.*?)(?:\n\n|\Z)", objdump, re.S)
    assert m, name
    return ["\t".join(ln.split("\t")[1:]) for ln in m.group(1).splitlines() if "\t" in ln]


def test_command_and_missed_are_one_word_store_on_cortex_m(built, tmp_path):
    """The tear is impossible by construction: hamr_ctrl_command and hamr_ctrl_missed each
    make exactly one store, a 32-bit STR, at -O2 and -Os for M3 and M4."""
    _, out, _ = built
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc not installed (.ci/run installs it)")
    for cpu in ("cortex-m3", "cortex-m4"):
        for opt in ("-O2", "-Os"):
            obj = tmp_path / f"{cpu}{opt}.o"
            proc = subprocess.run(["arm-none-eabi-gcc", *STRICT.split(), opt, f"-mcpu={cpu}", "-mthumb",
                                   "-c", str(out / "hamr_ctrl.c"), "-o", str(obj)], capture_output=True, text=True)
            assert proc.returncode == 0, proc.stderr
            dump = subprocess.run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", str(obj)],
                                  capture_output=True, text=True).stdout
            for fn in ("hamr_ctrl_command", "hamr_ctrl_missed"):
                stores = [i for i in _function_asm(dump, fn) if re.match(r"(str|stm|push)", i)]
                assert len(stores) == 1 and re.match(r"str(\.w)?\s", stores[0]), (cpu, opt, fn, stores)


def test_tick_landing_anywhere_in_the_command_never_tears(built):
    """firmware/host/test_command.c: the tick before and after the store from every tick of a
    stride (the old two-store protocol replayed the same way tears), and the tick in a
    timer signal preempting a main loop of commands and telemetry reads."""
    _, out, _ = built
    proc = subprocess.run(["make", "-s", "-C", str(out), "test_command"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("ok"), proc.stdout + proc.stderr
    assert "two-store protocol torn: 1" in proc.stdout


def test_meta_header_and_header_split(built, des):
    core, out, _ = built
    meta = (out / "hamr_meta.h").read_text()

    def macro(name):
        return re.search(rf"#define HAMR_{name} (.*)", meta).group(1).strip()

    assert macro("ADC_MAX") == f"{des.board.adc_max}u" and macro("LOOP_HZ") == f"{int(des.robot.loop_hz)}u"
    assert macro("DESIGN_SHA256") == f'"{core.design_hash}"'
    assert re.findall(r'"([^"]+)"', macro("REF_NAMES")) == [r["key"] for r in core.refs]
    nums = [[int(x) for x in re.findall(r"\d+", row)] for row in re.findall(r"\{([^{}]*)\}", macro("X_SCALE_NUM"))]
    shifts = [[int(x) for x in re.findall(r"\d+", row)] for row in re.findall(r"\{([^{}]*)\}", macro("X_SCALE_SHIFT"))]
    for leg, p in enumerate(core.programs):
        for i in range(6):
            assert nums[leg][i] < 2 ** 31
            assert abs(nums[leg][i] * 2.0 ** -shifts[leg][i] / p.signals[f"x{i}"].scale - 1) < 2 ** -30
    dac = int(macro("DAC_LSB_NUM")[:-1]) * 2.0 ** -int(macro("DAC_LSB_SHIFT"))
    assert abs(dac / des.board.dac_lsb_V - 1) < 2 ** -30
    onboard, host = (out / "hamr_ctrl.h").read_text(), (out / "hamr_ctrl_host.h").read_text()
    for fn in ("step_batch", "_sizeof"):
        assert fn not in re.sub(r"/\*.*?\*/", "", onboard, flags=re.S) and fn in host
    for h in (onboard, host, meta):
        assert 'extern "C" {' in h
    if shutil.which("g++"):   # the headers are valid C++ too
        proc = subprocess.run(["g++", "-fsyntax-only", "-Wall", "-Werror", "-x", "c++", "-", f"-I{out}"],
                              input='#include "hamr_ctrl_host.h"\nint main() { return HAMR_N_REFS; }\n',
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    # every documented function has [in]/[out] parameters; fixed-point ones the paragraph
    assert onboard.count("Scaling and Overflow Behavior") >= 1
    for fn in ("ctrl_init", "ctrl_command", "ctrl_missed", "ctrl_step", "ctrl_telemetry"):
        doc = onboard[:re.search(rf"^(void|int) hamr_{fn}\(", onboard, re.M).start()]
        assert "@param[" in doc[doc.rindex("/**"):], fn


TWO_CORES_MAIN = r"""
#include <stdio.h>
#include "alpha_ctrl.h"
#include "beta_ctrl.h"
static alpha_ctrl_t a;
static beta_ctrl_t b;
int main(void) {
    uint16_t vm[8], v[8], da[8], db[8];
    unsigned k, ch;
    alpha_ctrl_init(&a);
    beta_ctrl_init(&b);
    (void)alpha_ctrl_command(&a, ALPHA_REF_TROT_20HZ, 1);
    (void)beta_ctrl_command(&b, BETA_REF_TROT_20HZ, 1);
    for (k = 0; k < 500u; ++k) {
        for (ch = 0; ch < 8u; ++ch) { vm[ch] = (uint16_t)(1900u + (k * 7u + ch * 13u) % 300u); v[ch] = vm[ch]; }
        alpha_ctrl_step(&a, vm, v, da);
        beta_ctrl_step(&b, vm, v, db);
        for (ch = 0; ch < 8u; ++ch) { if (da[ch] != db[ch]) { printf("differ %u\n", k); return 1; } }
    }
    printf("ok %08lx %08lx\n", (unsigned long)ALPHA_DESIGN_ID, (unsigned long)BETA_DESIGN_ID);
    return 0;
}
"""


def test_two_prefixed_cores_link_into_one_image(des, tmp_path):
    """Prefixes alpha and beta (CLI and Python API): one program links both cores; every
    global symbol an object defines carries its prefix."""
    from hamrgen.codegen.firmware import generate   # the public Python entry point
    fa, fb = tmp_path / "a", tmp_path / "b"
    generate(des, fa, prefix="alpha")
    good = tmp_path / "d.json"
    artifact.save(des, good)
    proc = cli("codegen", "--design", str(good), "--out", str(fb), "--prefix", "beta", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (fa / "alpha_ctrl.c").is_file() and (fb / "beta_meta.h").is_file()
    assert json.loads((fb / "core.json").read_text())["prefix"] == "beta"
    main = tmp_path / "main.c"
    main.write_text(TWO_CORES_MAIN)
    exe = tmp_path / "two"
    srcs = [fa / "alpha_ctrl.c", fa / "alpha_tables.c", fb / "beta_ctrl.c", fb / "beta_tables.c", main]
    proc = subprocess.run(["gcc", *STRICT.split(), "-O2", f"-I{fa}", f"-I{fb}", "-o", str(exe), *map(str, srcs)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    h8 = build_core(des).design_hash[:8]
    assert run.returncode == 0 and run.stdout.split() == ["ok", h8, h8], run.stdout
    for folder, p in ((fa, "alpha"), (fb, "beta")):
        for src in (f"{p}_ctrl.c", f"{p}_tables.c"):
            obj = tmp_path / f"{src}.o"
            subprocess.run(["gcc", "-std=c99", "-O2", "-c", str(folder / src), "-o", str(obj)], check=True)
            syms = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True,
                                  text=True).stdout.split()[2::3]
            assert syms and all(s.startswith(p + "_") for s in syms), syms
    # the folder's own Makefile and support code build with the other prefix too
    proc = subprocess.run(["make", "-s", "-C", str(fb), "libhamr_ctrl.so", "sanitize"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0 and "ok 200000 ticks" in proc.stdout, proc.stdout + proc.stderr
    h = HostCore(fb / "libhamr_ctrl.so", 2)
    assert h.prefix == "beta" and h.command(0, True) == 0


def test_regeneration_replaces_only_what_it_generated(des, tmp_path):
    out = tmp_path / "fw"
    write(build_core(des), des, out)
    (out / "hal_board.c").write_text("/* the lab's HAL */")
    (out / "cortex_m" / "board.ld").write_text("/* mine */")
    (out / "notes").mkdir()
    (out / "notes" / "todo.txt").write_text("x")
    (out / "hamr_ctrl.c").write_text("/* hand-edited generated file */")
    mine = {n: (out / n).read_bytes() for n in ("hal_board.c", "cortex_m/board.ld", "notes/todo.txt")}
    write(build_core(des, prefix="lab"), des, out)   # another prefix: the old core's files go
    names = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    assert {"lab_ctrl.c", "lab_tables.c", "hamr_ctrl.h", "core.json", "Makefile"} <= names
    assert "hamr_tables.c" not in names and "hamr_meta.h" not in names
    assert "hamr_ctrl.c" in names   # edited since it was generated: kept, no longer listed
    assert all((out / n).read_bytes() == b for n, b in mine.items())
    assert "hamr_ctrl.c" not in json.loads((out / "core.json").read_text())["files"]
    # a file the generator would write that it did not write: refused, nothing changes
    before = {n: (out / n).read_bytes() for n in names}
    (out / "hamr_ctrl.c").unlink()
    (out / "hamr_meta.h").write_text("/* someone else's */")
    with pytest.raises(UserError, match=r"hamr_meta\.h that hamrgen did not generate"):
        write(build_core(des), des, out)
    assert all((out / n).read_bytes() == b for n, b in before.items() if n != "hamr_ctrl.c")


@pytest.mark.parametrize("module", ["learning.py", "guard.py"])
def test_the_firmware_cache_key_sees_the_derivations_made_at_generation(module, monkeypatch):
    """The stop guard's envelope and gain and the learning term's constants are derived
    when the core is generated, not stored in the design: a change to either module must
    change the key under which compiled firmware is cached and a build folder reused."""
    from hamrgen.codegen import render as render_mod
    before = render_mod.sources_hash()
    real = Path.read_bytes

    def edited(self):
        data = real(self)
        return data + b"\n# edited\n" if self.name == module and self.parent.name == "design" else data

    monkeypatch.setattr(Path, "read_bytes", edited)
    assert render_mod.sources_hash() != before


def test_the_delayed_positions_are_integer_copies(des):
    """x4 = q_s(k-1) and x5 = q_l(k-1) take the scale of the position they copy, so their
    prediction is that integer (no product, no shift, no residual); an estimator whose rows
    are not those copies is refused rather than printed as one."""
    from hamrgen.errors import CodegenError
    core = build_core(des)
    for p in core.programs:
        for i, j in ((4, 0), (5, 2)):
            assert p.signals[f"x{i}"].scale == p.signals[f"x{j}"].scale
            (st,) = [s for s in p.stmts if s.target == f"xp{i}"]
            assert st.shift == 0 and not st.carry and [n for _, n in st.terms] == [f"x{j}"]
    est = des.estimators[0]
    A = est.A.copy()
    A[4, 0] = 0.999
    bad = replace(des, estimators=(replace(est, A=A), *des.estimators[1:]))
    with pytest.raises(CodegenError, match="not a copy"):
        build_core(bad)
