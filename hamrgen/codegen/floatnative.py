"""The float loop's tick compiled to native code: the same statements, the same order.

:func:`hamrgen.codegen.realtick.evaluate` on numpy arrays spends its time in numpy's
per-operation overhead: a tick of 72 statements costs ~0.6 ms whatever the batch, and
the float loop is what the tuning search and the SIL's float runs spend most of their
time in. Here the same ``evaluate`` runs once on CasADi symbols, for one leg, with every
real coefficient of the statements a *parameter* (a symbol) rather than a number. CasADi
prints that graph as C; it is compiled once and cached (``hamrgen.plant.compiled``)
keyed by its source, which holds the program's structure only: every design of one
structure (each candidate of the tuning search, every test's design) shares one library
and passes its coefficients as a vector. Within a process the library is also kept by
that structure (:func:`_structure`), so a loop made again does not print it again.

Bit for bit the numpy path's results: the terms are summed in the stacked statements'
order (a coefficient a leg lacks is a zero it multiplies, as numpy does), no contraction
(``-ffp-contract=off``), and the symbols keep CasADi from folding any coefficient.
``tests/test_floatnative.py`` holds the two equal on a design's own closed-loop streams;
numpy stays the specification (``FloatLoop(native=False)``).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from hamrgen.codegen.plan import Stmt
from hamrgen.codegen.realtick import CASADI, evaluate
from hamrgen.plant.compiled import casadi_source, load_cached

NAME = "hamr_ftick"
#: the loop behind the firmware core's step interface, for the SIL's native lockstep
#: (hamrgen.sil.float_lockstep); appended to every tick's source
SEGMENT_C = Path(__file__).with_name("float_segment.c")
#: the compiled tick of each program structure this process has loaded
_LIBS: dict[tuple, ctypes.CDLL] = {}


def _reads(st: Stmt) -> list[str]:
    """Signals ``evaluate`` reads for ``st`` (its own target too when it is guarded: a
    guarded statement keeps its target where the guard does not hold)."""
    if st.kind == "lin":
        names = [src for _, src in st.real_terms]
    elif st.kind == "mul":
        names = list(st.operands[:2])
    elif st.kind == "mac":
        names = [n for _, a, b in st.pairs for n in (a, b)] + [o for o in st.operands if o]
    elif st.kind == "flag":
        names = [g for g, _ in st.real_gate] + list(st.operands or ())
    elif st.kind in ("pick", "count"):
        names = [o for o in st.operands if o is not None]
    else:
        raise ValueError(f"statement kind {st.kind!r}")
    if st.guard is not None:
        names += [st.guard[0], st.target]
    return names


def _param_slots(st: Stmt) -> list[tuple[str, int | None]]:
    """The real coefficients of ``st`` in parameter order: (field, index or None)."""
    slots: list[tuple[str, int | None]] = []
    if st.kind == "lin":
        slots.append(("real_const", None))
        slots += [("real_terms", j) for j in range(len(st.real_terms))]
        if st.real_clamp is not None:
            slots += [("real_clamp", 0), ("real_clamp", 1)]
    elif st.kind == "mul":
        slots.append(("coef", None))
    elif st.kind == "mac":
        slots.append(("real_limit", None))
    elif st.kind == "flag":
        slots += [("real_gate", j) for j in range(len(st.real_gate))]
    return slots


def _slot_value(st: Stmt, field: str, j: int | None, n_legs: int) -> np.ndarray:
    if field == "real_terms":
        v = st.real_terms[j][0]
    elif field == "real_gate":
        v = st.real_gate[j][1]
    elif field == "real_clamp":
        v = st.real_clamp[j]
    else:
        v = getattr(st, field)
    return np.broadcast_to(np.asarray(v, float), (n_legs,))


def _structure(stmts: list[Stmt], first_tick: dict[str, tuple[str, ...]],
               feedback: tuple[str, ...]) -> tuple:
    """What the printed tick depends on besides the coefficients: every field ``evaluate``
    reads that is not a parameter slot (:func:`_param_slots`)."""
    return (tuple((st.target, st.kind, st.operands, st.guard, st.pairs,
                   tuple(src for _, src in st.real_terms), st.real_clamp is None,
                   tuple(g for g, _ in st.real_gate), st.const if st.kind == "count" else None)
                  for st in stmts),
            tuple(sorted(first_tick.items())), tuple(feedback))


def _symbolic(st: Stmt, p: list) -> Stmt:
    """``st`` with its real coefficients replaced by the parameters ``p`` (slot order)."""
    it = iter(p)
    changes: dict[str, Any] = {}
    for field, j in _param_slots(st):
        if field == "real_terms":
            changes.setdefault("real_terms", [])
            changes["real_terms"].append((next(it), st.real_terms[j][1]))
        elif field == "real_gate":
            changes.setdefault("real_gate", [])
            changes["real_gate"].append((st.real_gate[j][0], next(it)))
        elif field == "real_clamp":
            changes.setdefault("real_clamp", [])
            changes["real_clamp"].append(next(it))
        else:
            changes[field] = next(it)
    return replace(st, **{k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()})


class NativeTick:
    """``evaluate(stmts, sig, NUMPY, first, first_tick, gain)`` of stacked statements
    (:func:`hamrgen.codegen.floatloop.stack`) on (batch, legs) signals, natively."""

    def __init__(self, stmts: list[Stmt], first_tick: dict[str, tuple[str, ...]],
                 feedback: tuple[str, ...], n_legs: int):
        self.n_legs = n_legs
        written: set[str] = set()
        free: list[str] = []
        self.optional: set[str] = set()   # guarded targets: absent before their first run
        for st in stmts:
            for n in _reads(st):
                if n not in written and n not in free:
                    free.append(n)
            if st.guard is not None and st.target not in written:
                self.optional.add(st.target)
            written.add(st.target)
        prevs = [n for v in first_tick.values() for n in v]
        free += [n for n in dict.fromkeys(prevs) if n not in free and n not in written]
        self.free = free
        self.outputs = list(dict.fromkeys([st.target for st in stmts] + prevs))
        slots = [(st, s) for st in stmts for s in _param_slots(st)]
        self.params = np.ascontiguousarray(np.stack(
            [_slot_value(st, f, j, n_legs) for st, (f, j) in slots], axis=1))   # (legs, P)
        key = _structure(stmts, first_tick, feedback)
        if key not in _LIBS:
            _LIBS[key] = _compile(stmts, first_tick, feedback, free, self.outputs, len(slots))
        lib = _LIBS[key]
        #: the compiled library: the tick, and the segment's step and record functions
        #: (hamr_fseg_step, hamr_fseg_tel: hamrgen.sil.float_lockstep)
        self.lib = lib
        self._batch = lib[f"{NAME}_batch"]
        self._batch.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 4
        self._batch.restype = ctypes.c_int
        self._p_addr = self.params.ctypes.data

    def run(self, sig: dict[str, Any], batch: int, first: bool,
            gain: np.ndarray | None) -> None:
        """One tick on ``sig`` (inputs and carried state set; results added), as
        ``evaluate``; ``gain`` (batch, 1): the feedback terms' factor (None: 1)."""
        zero = np.zeros((batch, self.n_legs))
        x = np.stack([sig[n] if n in sig or n not in self.optional else zero
                      for n in self.free], axis=2)
        g = np.ones(batch) if gain is None else np.ascontiguousarray(
            np.broadcast_to(np.asarray(gain, float).reshape(-1), (batch,)))
        y = np.empty((batch, self.n_legs, len(self.outputs)))
        if self._batch(batch * self.n_legs, self.n_legs, int(first), x.ctypes.data,
                       self._p_addr, g.ctypes.data, y.ctypes.data):
            raise RuntimeError("the float loop's native tick failed")
        sig.update(zip(self.outputs, y.transpose(2, 0, 1)))


def _compile(stmts: list[Stmt], first_tick: dict[str, tuple[str, ...]],
             feedback: tuple[str, ...], free: list[str], outputs: list[str],
             n_params: int) -> ctypes.CDLL:
    """The two ticks (steady, first) of ``stmts`` on CasADi symbols, printed, compiled and
    loaded (cached on disk by their source)."""
    x = ca.SX.sym("x", len(free))
    p = ca.SX.sym("p", n_params)
    g = ca.SX.sym("g", 1)
    fns = []
    for first in (False, True):
        sym, k = [], 0
        for st in stmts:
            n = len(_param_slots(st))
            sym.append(_symbolic(st, [p[k + i] for i in range(n)]))
            k += n
        sig = {name: x[i] for i, name in enumerate(free)}
        evaluate(sym, sig, CASADI, first, first_tick, dict.fromkeys(feedback, g))
        fns.append(ca.Function(f"{NAME}{int(first)}", [x, p, g],
                               [ca.vertcat(*[sig[n] for n in outputs])]))
    return load_cached(_source(fns, len(free), n_params, len(outputs)), NAME,
                       what="the float loop's tick", libs=("-lm",))

def _source(fns: list[ca.Function], n_x: int, n_p: int, n_y: int) -> str:
    """CasADi's C for the two ticks (steady, first) and the loop over (robot, leg) rows:
    row i is leg i % legs of robot i / legs, whose parameters are its leg's row."""
    text = casadi_source(fns, f"{NAME}.c")
    sz_w = max(max(fn.sz_w() for fn in fns), 1)
    sz_iw = max(fn.sz_iw() for fn in fns) + 1
    return text + _batch_source(n_x, n_p, n_y, sz_w, sz_iw) + SEGMENT_C.read_text()


def _batch_source(n_x: int, n_p: int, n_y: int, sz_w: int, sz_iw: int) -> str:
    return f"""
/* Added by hamrgen.codegen.floatnative: the tick on n (robot, leg) rows, row-major. */
static casadi_real {NAME}_w[{sz_w}];
static casadi_int {NAME}_iw[{sz_iw}];
int {NAME}_batch(int n, int legs, int first, const casadi_real* x, const casadi_real* p,
                 const casadi_real* g, casadi_real* y) {{
  int i;
  const casadi_real* arg[3];
  casadi_real* res[1];
  for (i = 0; i < n; ++i) {{
    arg[0] = x + {n_x} * i;
    arg[1] = p + {n_p} * (i % legs);
    arg[2] = g + i / legs;
    res[0] = y + {n_y} * i;
    if ((first ? {NAME}1 : {NAME}0)(arg, res, {NAME}_iw, {NAME}_w, 0)) return 1;
  }}
  return 0;
}}
"""

