"""The tick IR's statements in real arithmetic, for any array type: numpy (the float loop,
:mod:`hamrgen.codegen.floatloop`) or CasADi symbols (the CasADi tick,
:mod:`hamrgen.codegen.casadi_tick`, and the float loop's native tick,
:mod:`hamrgen.codegen.floatnative`). One function, so the three cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import casadi as ca
import numpy as np

from hamrgen.codegen.plan import Stmt


@dataclass(frozen=True)
class Ops:
    """The few operations whose spelling differs between numpy and CasADi."""

    abs: Callable[[Any], Any]
    and_: Callable[[Any, Any], Any]
    not_: Callable[[Any], Any]
    where: Callable[[Any, Any, Any], Any]
    maximum: Callable[[Any, Any], Any]
    clip: Callable[[Any, float, float], Any]


NUMPY = Ops(np.abs, np.logical_and, np.logical_not, np.where, np.maximum, np.clip)


def evaluate(stmts: list[Stmt], sig: dict[str, Any], ops: Ops, first: bool = False,
             first_tick: dict[str, tuple[str, ...]] | None = None,
             gain: dict[str, Any] | None = None) -> None:
    """Run ``stmts`` in real arithmetic on the signals ``sig`` (inputs and carried state
    set, results added). ``first``: apply the first-tick rule; ``gain``: factors applied
    to signals as they are computed (0 on the feedback terms: a feed-forward-only run)."""
    for st in stmts:
        if st.kind == "lin":
            v = st.real_const + sum(c * sig[src] for c, src in st.real_terms)
            if st.real_clamp is not None:
                v = ops.clip(v, st.real_clamp[0], st.real_clamp[1])
        elif st.kind == "mul":
            v = st.coef * sig[st.operands[0]] * sig[st.operands[1]]
        elif st.kind == "mac":
            base, reset = st.operands
            v = sum(sg * sig[a] * sig[b] for sg, a, b in st.pairs)
            if base is not None:
                v = v + (sig[base] if reset is None else ops.where(sig[reset] != 0, 0.0, sig[base]))
            v = ops.clip(v, -st.real_limit, st.real_limit)
        elif st.kind == "flag":
            ok = None
            for g, t in st.real_gate:
                c = ops.abs(sig[g]) <= t
                ok = c if ok is None else ops.and_(ok, c)
            if st.operands:
                ok = ops.and_(ok, sig[st.operands[0]] == 0)
            v = ops.where(ok, 1.0, 0.0)
        elif st.kind == "pick":
            cond, a, b = st.operands
            v = ops.where(sig[cond] != 0, sig[a], 0.0 if b is None else sig[b])
        elif st.kind == "count":
            cond, prev = st.operands
            v = ops.where(sig[cond] != 0, ops.maximum(sig[prev] - 1, 0), float(st.const))
        else:
            raise ValueError(f"statement kind {st.kind!r}")
        if gain and st.target in gain:
            v = gain[st.target] * v
        if st.guard is not None:  # runs where the guard holds; elsewhere the target stays
            holds = sig[st.guard[0]] != 0
            v = ops.where(holds if st.guard[1] else ops.not_(holds), v, sig.get(st.target, 0.0))
        sig[st.target] = v
        if first and first_tick:
            for prev in first_tick.get(st.target, ()):
                sig[prev] = v


CASADI = Ops(ca.fabs, ca.logic_and, ca.logic_not, ca.if_else, ca.fmax,
             lambda x, lo, hi: ca.fmin(ca.fmax(x, lo), hi))
