"""The tick IR as a CasADi function: the float loop's tick for all transmissions, with
the same statements, for the Cortex-M comparison of fixed-point against CasADi-generated
floating-point C (:mod:`hamrgen.targets.cortex_m.size`).

Arguments: ``vm`` (8), ``v`` (8) ADC counts; ``state`` (legs x carried state, in the
IR's carried order, then its in-place states); ``ref`` (legs x :func:`table_inputs`); ``flags``
(2): resync (1: ticks were missed before this one, as ``hamr_ctrl_missed`` tells the core)
and run (1: the core drives the actuators, else its integrators are held at 0). Results:
DAC counts (8, rounded half up, not yet clipped to the DAC range) and the next state.
The steady tick leaves out the IR's first-tick rule (after a reset the previous samples
start at the current ones): :func:`casadi_first_state` gives the state the first tick
starts from instead, so the caller resets with it. Enable (u_0 while disabled), the DAC
range clip and the reference sequencing are the caller's too (:mod:`hamrgen.targets.cortex_m.casadi_pil`).
"""

from __future__ import annotations

import casadi as ca

from hamrgen.codegen.plan import Program
from hamrgen.codegen.realtick import CASADI, evaluate


def state_size(progs: list[Program]) -> int:
    return sum(len(state_names(p)) for p in progs)


def state_names(p: Program) -> list[str]:
    """The state argument's entries of one transmission: its carried states, then the ones
    updated in place (the learned weights and sums)."""
    return [st for st, _ in p.carried] + list(p.persistent)


def ref_size(progs: list[Program]) -> int:
    return sum(len(table_inputs(p)) for p in progs)


def table_inputs(p: Program) -> list[str]:
    """Inputs the caller looks up per tick (the ``ref`` argument), in order: x_r, u_f, the
    anchor threshold, the stop guard's flag, the learning term's inputs and, when the design learns, ``lz`` (1:
    the learned weights restart from zero this tick, as the core does on a new reference)."""
    names = [n for n in p.inputs if is_table_input(n) or n in p.c_inputs]
    return names + (["lz"] if p.c_inputs else [])


def is_table_input(name: str) -> bool:
    """x_r, u_f, the anchor threshold and the stop guard's per-reference flag (see
    :func:`table_inputs` for the rest)."""
    return name[:2] in ("xr", "uf") or name in ("ath", "sgon")


def casadi_tick(progs: list[Program], first: bool = False, name: str = "tick") -> ca.Function:
    """One tick of every transmission of ``progs`` as a CasADi function ``name``;
    ``first``: with the first-tick rule (from a zero state)."""
    n = len(progs)
    vm_c, v_c = ca.SX.sym("vm", 2 * n), ca.SX.sym("v", 2 * n)
    st = ca.SX.sym("state", state_size(progs))
    ref = ca.SX.sym("ref", ref_size(progs))
    flags = ca.SX.sym("flags", 2)
    dac, new = [], []
    i_st = i_ref = 0
    for leg, p in enumerate(progs):
        sig: dict = {"resync": flags[0], "run": flags[1]}
        for a in range(2):
            sig[f"vm_raw{a}"], sig[f"v_raw{a}"] = vm_c[2 * leg + a], v_c[2 * leg + a]
        for inp in table_inputs(p):
            sig[inp] = ref[i_ref]
            i_ref += 1
        for state in state_names(p):
            sig[state] = st[i_st]
            i_st += 1
            if p.c_inputs and state.startswith("lw"):   # a new reference: weights from zero
                sig[state] = ca.if_else(sig["lz"] != 0, 0.0, sig[state])
        evaluate(p.stmts, sig, CASADI, first, p.first_tick)
        dac += [ca.floor(sig[o] / p.dac_lsb_V + 0.5) for o in p.outputs]
        new += [sig[src] for _, src in p.carried] + [sig[s_] for s_ in p.persistent]
    return ca.Function(name, [vm_c, v_c, st, ref, flags], [ca.vertcat(*dac), ca.vertcat(*new)],
                       ["vm", "v", "state", "ref", "flags"], ["dac", "state_next"])


def casadi_first_state(progs: list[Program], name: str = "tick_init") -> ca.Function:
    """``name(vm, v) -> state``: the carried state after a reset from which the steady tick
    on the first tick's ADC counts gives what the first tick with the first-tick rule gives
    (the rule's previous samples are the first tick's, every other state zero; the rule
    sets them as their sources are computed, before anything reads them)."""
    n = len(progs)
    vm_c, v_c = ca.SX.sym("vm", 2 * n), ca.SX.sym("v", 2 * n)
    out = []
    for leg, p in enumerate(progs):
        sig: dict = {name_: 0.0 for name_ in p.inputs}
        for a in range(2):
            sig[f"vm_raw{a}"], sig[f"v_raw{a}"] = vm_c[2 * leg + a], v_c[2 * leg + a]
        for state in state_names(p):
            sig[state] = 0.0
        evaluate(p.stmts, sig, CASADI, True, p.first_tick)
        prev = {s_ for sts in p.first_tick.values() for s_ in sts}
        out += [sig[state] if state in prev else ca.SX(0.0) for state in state_names(p)]
    return ca.Function(name, [vm_c, v_c], [ca.vertcat(*out)], ["vm", "v"], ["state"])
