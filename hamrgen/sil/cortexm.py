"""Emulated Cortex-M cost of one control tick: hamrgen's fixed-point core against
CasADi-generated floating-point C of the same per-tick computation.

:func:`benchmark` builds, for a design and its generated firmware folder:

1. the fixed-point core's benchmark images for Cortex-M3 (mps2-an385) and Cortex-M4
   (mps2-an386);
2. the same tick IR evaluated in floating point (sensor features, estimator update with
   the innovation gate, control law, DAC rounding and clamping, for all 4 transmissions)
   as one CasADi function (:mod:`hamrgen.codegen.casadi_tick`), code-generated in single
   and double precision, for the hard-float Cortex-M4F and the soft-float Cortex-M3;

runs each under QEMU (``-icount shift=6``, SysTick timing of every tick, method in
shared/reference/emulated-cortex-m.md: these are instruction counts, not cycles) and sizes
the objects with ``arm-none-eabi-size`` (the core's tables apart). Used by
``hamrgen build`` and ``benchmarks/cortex_m_bench.py``.
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from hamrgen.codegen.casadi_tick import casadi_tick, ref_size, state_size
from hamrgen.codegen.render import build_core, core_sources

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
static casadi_real vm[BENCH_TICKS][8], v[BENCH_TICKS][8], st[N_STATE], st2[N_STATE], ref[N_REF], dac[8];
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
        for (c = 0; c < N_STATE; ++c) st[c] = st2[c];  /* the state copy is part of the tick */
        t1 = systick_now();
        counts += ((t0 - t1) & 0x00FFFFFFu) - base;
    }
    printf("ticks %lu systick_counts %lu instructions_per_tick %lu dac0 %d\n", (unsigned long)BENCH_TICKS,
           (unsigned long)counts, (unsigned long)((counts * 40u / 64u) / BENCH_TICKS), (int)dac[0]);
    return 0;
}
"""


def run(cmd: list[str], **kw) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def qemu(elf: Path, board: str) -> int:
    out = run(["qemu-system-arm", "-M", board, *QFLAGS, "-kernel", str(elf)], timeout=300)
    return int(re.search(r"instructions_per_tick (\d+)", out).group(1))


def size_of(obj: Path) -> dict[str, int]:
    """``arm-none-eabi-size`` of one object: text, data and bss bytes."""
    text, data, bss = (int(x) for x in run(["arm-none-eabi-size", str(obj)]).splitlines()[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


def size(objs: list[Path]) -> tuple[int, int]:
    """(flash, RAM) bytes of objects: text + data, data + bss."""
    parts = [size_of(o) for o in objs]
    return (sum(p["text"] + p["data"] for p in parts), sum(p["data"] + p["bss"] for p in parts))




def benchmark(des, fw: Path, ticks: int = 500) -> list[dict]:
    """Rows {name, target, instructions_per_tick, flash_bytes, ram_bytes, tables_bytes}."""
    fw = Path(fw)
    rows: list[dict] = []
    bt = f"-DBENCH_TICKS={ticks}u"
    warn = "-std=c99 -Wall -Wextra -Wconversion -Wsign-conversion -Wshadow -pedantic -Werror".split()
    ld = ["-T", str(fw / "cortex_m/link.ld"), "--specs=rdimon.specs", "-lc", "-lrdimon", "-lm"]
    ctrl_c, tables_c = core_sources(fw)
    with tempfile.TemporaryDirectory(prefix="hamr-bench-") as tmp:
        work = Path(tmp)
        for tgt, (flags, board) in TARGETS.items():
            elf = work / f"core_{tgt}.elf"
            run(["arm-none-eabi-gcc", *warn, "-O2", *flags, bt, f"-I{fw}", f"-I{fw}/cortex_m", "-o", str(elf),
                 str(ctrl_c), str(tables_c), str(fw / "cortex_m/bench_main.c"),
                 str(fw / "cortex_m/startup.c"), *ld])
            core_o, tab_o = work / f"ctrl_{tgt}.o", work / f"tab_{tgt}.o"
            run(["arm-none-eabi-gcc", *warn, "-O2", *flags, "-c", "-o", str(core_o), str(ctrl_c)])
            run(["arm-none-eabi-gcc", *warn, "-O2", *flags, "-c", "-o", str(tab_o), str(tables_c)])
            fl, ram = size([core_o])
            rows.append({"name": "hamrgen fixed-point", "target": tgt, "instructions_per_tick": qemu(elf, board),
                         "flash_bytes": fl, "ram_bytes": ram, "tables_bytes": size([tab_o])[0]})
        progs = build_core(des).programs
        fn = casadi_tick(progs)
        for prec in ("float", "double"):
            d = work / f"casadi_{prec}"
            d.mkdir()
            cg = ca.CodeGenerator("tick.c", {"casadi_real": prec, "with_header": True, "casadi_int": "int"})
            cg.add(fn)
            cg.generate(str(d) + "/")
            (d / "main.c").write_text(f"#define N_STATE {state_size(progs)}u\n"
                                      f"#define N_REF {ref_size(progs)}u\n" + CASADI_MAIN)
            for tgt, (flags, board) in TARGETS.items():
                elf = d / f"{tgt}.elf"
                run(["arm-none-eabi-gcc", "-O2", *flags, bt, f"-I{d}", f"-I{fw}/cortex_m", "-o", str(elf),
                     str(d / "tick.c"), str(d / "main.c"), str(fw / "cortex_m/startup.c"), *ld])
                obj = d / f"{tgt}.o"
                run(["arm-none-eabi-gcc", "-O2", *flags, "-c", "-o", str(obj), str(d / "tick.c")])
                fpu = "hard-float M4F" if tgt == "cortex-m4" else "soft-float"
                fl, ram = size([obj])
                rows.append({"name": f"CasADi {prec} ({fpu})", "target": tgt,
                             "instructions_per_tick": qemu(elf, board), "flash_bytes": fl,
                             "ram_bytes": ram, "tables_bytes": 0})
    return rows


def format_rows(rows: list[dict], ticks: int = 500) -> str:
    lines = [f"# one control tick, all 8 actuators; {ticks} ticks per measurement; "
             "emulated instructions (QEMU -icount shift=6), not cycles",
             f"{'implementation':34} {'target':10} {'instr/tick':>10} {'flash B':>8} {'RAM B':>7} {'tables B':>9}"]
    for r in rows:
        lines.append(f"{r['name']:34} {r['target']:10} {r['instructions_per_tick']:10d} "
                     f"{r['flash_bytes']:8d} {r['ram_bytes']:7d} {r['tables_bytes']:9d}")
    get = {(r["name"].split(" (")[0], r["target"]): r["instructions_per_tick"] for r in rows}
    m3, m4 = get[("hamrgen fixed-point", "cortex-m3")], get[("hamrgen fixed-point", "cortex-m4")]
    lines.append(f"# Cortex-M3: CasADi float (soft-float) / hamrgen = {get[('CasADi float', 'cortex-m3')] / m3:.1f}x")
    lines.append(f"# Cortex-M4: hamrgen / CasADi float (hard-float M4F) = {m4 / get[('CasADi float', 'cortex-m4')]:.2f}")
    return "\n".join(lines)
