"""The tick IR as a CasADi function: the float loop's tick for all transmissions, with
the same statements, for the Cortex-M comparison of fixed-point against CasADi-generated
floating-point C (:mod:`hamrgen.sil.cortexm`).

Arguments: ``vm`` (8), ``v`` (8) ADC counts; ``state`` (legs x carried state, in the
IR's carried order); ``ref`` (legs x [xr (4), uf (2)]). Results: DAC counts (8) and the
next state. The first-tick rule is left out (the benchmark measures the steady tick).
"""

from __future__ import annotations

import casadi as ca

from hamrgen.codegen.floatloop import Ops, evaluate
from hamrgen.codegen.plan import Program

CASADI = Ops(ca.fabs, ca.logic_and, ca.logic_not, ca.if_else, ca.fmax,
             lambda x, lo, hi: ca.fmin(ca.fmax(x, lo), hi))


def state_size(progs: list[Program]) -> int:
    return sum(len(p.carried) for p in progs)


def ref_size(progs: list[Program]) -> int:
    return sum(len([n for n in p.inputs if n[:2] in ("xr", "uf")]) for p in progs)


def casadi_tick(progs: list[Program]) -> ca.Function:
    """One tick of every transmission of ``progs`` as a CasADi function."""
    n = len(progs)
    vm_c, v_c = ca.SX.sym("vm", 2 * n), ca.SX.sym("v", 2 * n)
    st = ca.SX.sym("state", state_size(progs))
    ref = ca.SX.sym("ref", ref_size(progs))
    dac, new = [], []
    i_st = i_ref = 0
    for leg, p in enumerate(progs):
        sig: dict = {"resync": 0.0}
        for a in range(2):
            sig[f"vm_raw{a}"], sig[f"v_raw{a}"] = vm_c[2 * leg + a], v_c[2 * leg + a]
        for name in p.inputs:
            if name[:2] in ("xr", "uf"):
                sig[name] = ref[i_ref]
                i_ref += 1
        for state, _ in p.carried:
            sig[state] = st[i_st]
            i_st += 1
        evaluate(p.stmts, sig, CASADI)
        dac += [ca.floor(sig[o] / p.dac_lsb_V + 0.5) for o in p.outputs]
        new += [sig[src] for _, src in p.carried]
    return ca.Function("tick", [vm_c, v_c, st, ref], [ca.vertcat(*dac), ca.vertcat(*new)])
