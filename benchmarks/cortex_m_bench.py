"""Emulated Cortex-M cost of one control tick: hamrgen's fixed-point core against
CasADi-generated floating-point C of the same per-tick computation (prints a table).

For one design (default: the embedded robot's, designed on the fly) this:
1. generates the fixed-point core (``hamrgen codegen``), builds the QEMU benchmark images
   for Cortex-M3 (mps2-an385) and Cortex-M4 (mps2-an386) and runs them;
2. writes the float loop's tick (sensor features, estimator update, control law, DAC
   rounding and clamping, for all 4 transmissions) as one CasADi function with the same
   matrices, code-generates it in single and double precision, and builds each for the
   hard-float Cortex-M4F and the soft-float Cortex-M3, run the same way;
3. reports emulated instructions per tick (SysTick under ``-icount shift=6``, method in
   shared/reference/emulated-cortex-m.md; these are instruction counts, not cycles) and
   flash/RAM from arm-none-eabi-size, the core's tables apart.

Run: python benchmarks/cortex_m_bench.py [--design D.json] [--ticks 500]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from hamrgen.codegen.render import build_core, write
from hamrgen.design import artifact
from hamrgen.design.pipeline import DesignOptions, design
from hamrgen.robot.load import load

QFLAGS = ["-nographic", "-semihosting-config", "enable=on,target=native", "-icount", "shift=6,sleep=off"]
TARGETS = {"cortex-m3": (["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"], "mps2-an385"),
           "cortex-m4": (["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"], "mps2-an386")}

CASADI_MAIN = r"""
#include <stdio.h>
#include <stdint.h>
#include "systick.h"
#include "tick.h"
#ifndef BENCH_TICKS
#define BENCH_TICKS 500u
#endif
static casadi_real vm[BENCH_TICKS][8], v[BENCH_TICKS][8], st[56], st2[56], ref[24], dac[8];
static casadi_real w[tick_SZ_W > 0 ? tick_SZ_W : 1];
static casadi_int iw[tick_SZ_IW > 0 ? tick_SZ_IW : 1];
int main(void) {
    uint32_t k, c, s = 1u, t0, t1, base;
    uint64_t counts = 0;
    const casadi_real *arg[4]; casadi_real *res[2];
    for (k = 0; k < BENCH_TICKS; ++k) for (c = 0; c < 8u; ++c) {
        s = s * 1664525u + 1013904223u;
        vm[k][c] = (casadi_real)(1700u + (s >> 22)); v[k][c] = (casadi_real)(1700u + ((s >> 12) & 0x3FFu));
    }
    systick_start(); t0 = systick_now(); t1 = systick_now(); base = (t0 - t1) & 0x00FFFFFFu;
    for (k = 0; k < BENCH_TICKS; ++k) {
        arg[0] = vm[k]; arg[1] = v[k]; arg[2] = st; arg[3] = ref; res[0] = dac; res[1] = st2;
        t0 = systick_now();
        tick(arg, res, iw, w, 0);
        for (c = 0; c < 56u; ++c) st[c] = st2[c];  /* the state copy is part of the tick */
        t1 = systick_now();
        counts += ((t0 - t1) & 0x00FFFFFFu) - base;
    }
    printf("ticks %lu systick_counts %lu instructions_per_tick %lu dac0 %d\n", (unsigned long)BENCH_TICKS,
           (unsigned long)counts, (unsigned long)((counts * 40u / 64u) / BENCH_TICKS), (int)dac[0]);
    return 0;
}
"""


def casadi_tick(des) -> ca.Function:
    """The float loop's tick for all transmissions as one CasADi function (same matrices)."""
    m = des.loop_matrices()
    vm_c, v_c = ca.SX.sym("vm", 8), ca.SX.sym("v", 8)
    st = ca.SX.sym("state", 56)   # per leg: x 6, vm_p 2, v_p 2, vlp_p 2, cb_p 2
    ref = ca.SX.sym("ref", 24)    # per leg: x_ref 4, u_f 2
    u0 = m.u0_V
    dac, new = [], []
    for leg in range(4):
        s = st[14 * leg:14 * (leg + 1)]
        x, vm_p, v_p, vlp_p, cb_p = s[0:6], s[6:8], s[8:10], s[10:12], s[12:14]
        vm = vm_c[2 * leg:2 * leg + 2] * m.adc_lsb_V - m.offset_vm_V[2 * leg:2 * leg + 2]
        v = v_c[2 * leg:2 * leg + 2] * m.adc_lsb_V - m.offset_v_V[2 * leg:2 * leg + 2]
        a = m.diel_a[2 * leg:2 * leg + 2]
        vlp = a * vlp_p + (1 - a) * v
        cb = u0 * ((v - u0) / u0) ** 3
        u = ca.vertcat(v, v_p, vm_p, vlp - vlp_p, cb - cb_p)
        xp = ca.mtimes(ca.DM(m.A[leg]), x) + ca.mtimes(ca.DM(m.B[leg]), 0.5 * (v + v_p) - u0)
        inn = vm - ca.mtimes(ca.DM(m.H[leg]), xp) - ca.mtimes(ca.DM(m.D[leg]), u)
        xn = xp + ca.mtimes(ca.DM(m.K[leg]), inn)
        r = ref[6 * leg:6 * (leg + 1)]
        cmd = r[4:6] + ca.mtimes(ca.DM(m.L[leg]), r[0:4] - xn[0:4])
        cmd = ca.fmin(ca.fmax(cmd, m.v_min_V), m.v_max_V)
        dac.append(ca.floor(cmd / m.dac_lsb_V + 0.5))
        new.append(ca.vertcat(xn, vm, v, vlp, cb))
    return ca.Function("tick", [vm_c, v_c, st, ref], [ca.vertcat(*dac), ca.vertcat(*new)])


def run(cmd: list[str], **kw) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def qemu(elf: Path, board: str) -> int:
    out = run(["qemu-system-arm", "-M", board, *QFLAGS, "-kernel", str(elf)], timeout=300)
    return int(re.search(r"instructions_per_tick (\d+)", out).group(1))


def size(objs: list[Path]) -> tuple[int, int]:
    out = run(["arm-none-eabi-size", *map(str, objs)])
    flash = ram = 0
    for line in out.splitlines()[1:]:
        text, data, bss = (int(x) for x in line.split()[:3])
        flash += text + data
        ram += data + bss
    return flash, ram


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default=None)
    ap.add_argument("--ticks", type=int, default=500)
    args = ap.parse_args()
    des = artifact.load(args.design)[0] if args.design else design(
        load(), DesignOptions(freqs_Hz=(20.0,), gaits=("trot",)))
    work = Path(tempfile.mkdtemp(prefix="hamr-bench-"))
    fw = work / "fw"
    write(build_core(des), des, fw)
    rows = []
    bt = f"-DBENCH_TICKS={args.ticks}u"
    warn = "-std=c99 -Wall -Wextra -Wconversion -Wsign-conversion -Wshadow -pedantic -Werror".split()
    ld = ["-T", str(fw / "cortex_m/link.ld"), "--specs=rdimon.specs", "-lc", "-lrdimon", "-lm"]
    for tgt, (flags, board) in TARGETS.items():
        elf = work / f"core_{tgt}.elf"
        run(["arm-none-eabi-gcc", *warn, "-O2", *flags, bt, f"-I{fw}", f"-I{fw}/cortex_m", "-o", str(elf),
             str(fw / "hamr_ctrl.c"), str(fw / "hamr_tables.c"), str(fw / "cortex_m/bench_main.c"),
             str(fw / "cortex_m/startup.c"), *ld])
        core_o, tab_o = work / f"ctrl_{tgt}.o", work / f"tab_{tgt}.o"
        run(["arm-none-eabi-gcc", *warn, "-O2", *flags, "-c", "-o", str(core_o), str(fw / "hamr_ctrl.c")])
        run(["arm-none-eabi-gcc", *warn, "-O2", *flags, "-c", "-o", str(tab_o), str(fw / "hamr_tables.c")])
        rows.append((f"hamrgen fixed-point ({tgt})", qemu(elf, board), *size([core_o]), size([tab_o])[0]))
    fn = casadi_tick(des)
    for prec in ("float", "double"):
        d = work / f"casadi_{prec}"
        d.mkdir()
        cg = ca.CodeGenerator("tick.c", {"casadi_real": prec, "with_header": True, "casadi_int": "int"})
        cg.add(fn)
        cg.generate(str(d) + "/")
        (d / "main.c").write_text(CASADI_MAIN)
        for tgt, (flags, board) in TARGETS.items():
            elf = d / f"{tgt}.elf"
            run(["arm-none-eabi-gcc", "-O2", *flags, bt, f"-I{d}", f"-I{fw}/cortex_m", "-o", str(elf),
                 str(d / "tick.c"), str(d / "main.c"), str(fw / "cortex_m/startup.c"), *ld])
            obj = d / f"{tgt}.o"
            run(["arm-none-eabi-gcc", "-O2", *flags, "-c", "-o", str(obj), str(d / "tick.c")])
            fpu = "hard-float M4F" if tgt == "cortex-m4" else "soft-float"
            rows.append((f"CasADi {prec} ({tgt}, {fpu})", qemu(elf, board), *size([obj]), 0))
    print(f"# one control tick, all 8 actuators; {args.ticks} ticks per measurement; "
          "emulated instructions (QEMU -icount shift=6), not cycles")
    print(f"{'implementation':42} {'instr/tick':>10} {'flash B':>8} {'RAM B':>7} {'tables B':>9}")
    for name, ins, fl, ram, tab in rows:
        print(f"{name:42} {ins:10d} {fl:8d} {ram:7d} {tab:9d}")
    base = {r[0]: r[1] for r in rows}
    m3 = base["hamrgen fixed-point (cortex-m3)"]
    m4 = base["hamrgen fixed-point (cortex-m4)"]
    print(f"# Cortex-M3: CasADi float soft-float / hamrgen = {base['CasADi float (cortex-m3, soft-float)'] / m3:.1f}x "
          f"(target >= 10x)")
    print(f"# Cortex-M4: hamrgen / CasADi float hard-float = {m4 / base['CasADi float (cortex-m4, hard-float M4F)']:.2f} "
          f"(target <= 1)")
    print(f"# RAM of the core struct: sizeof(hamr_ctrl_t) is in the .bss of the image; the "
          f"core object itself holds {rows[1][3]} B of static data")


if __name__ == "__main__":
    main()
