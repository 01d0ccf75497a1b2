"""Python twin of the generated firmware core: the same integers, computed with numpy.

Executes the transmissions' :class:`~hamrgen.codegen.plan.Program` with the arithmetic
rule of :mod:`hamrgen.codegen.fixedpoint`, vectorised over a batch of robots. Tests compare
it with the compiled C tick by tick.

Two executors of the same programs: :class:`StackedTwin` (what :class:`CoreTwin` uses) runs
all legs at once, as the C does (one routine, per-leg coefficient tables), and schedules
independent statements of a tick into one numpy operation each; :class:`TransmissionTwin`
runs one leg's statements one by one, the plain reading of the IR, kept as the reference
the stacked one is tested against (``CoreTwin(core, n, per_leg=True)``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hamrgen.codegen.fixedpoint import INT32_MAX, round_shift, to_int32
from hamrgen.codegen.plan import BASIS_BITS, LEARN_TAGS, Program
from hamrgen.design.learning import DECIMATION
from hamrgen.codegen.telemetry import TELEMETRY_DTYPE
from hamrgen.robot.shape import N_LEGS

INT32_MIN = -INT32_MAX - 1
INT64_MAX = np.iinfo(np.int64).max

class TransmissionTwin:
    """Integer state and tick of one transmission for a batch of ``n`` instances."""

    def __init__(self, prog: Program, n: int = 1):
        self.prog = prog
        self.n = n
        self.reset()

    def reset(self) -> None:
        self.sig: dict[str, np.ndarray] = {}
        for state in (*(st for st, _ in self.prog.carried), *self.prog.persistent):
            self.sig[state] = np.zeros(self.n, np.int32)
        self.resid: dict[str, np.ndarray] = {st.key: np.zeros(self.n, np.int64)
                                             for st in self.prog.stmts if st.carry}
        self.first = True

    def step(self, vm_raw: np.ndarray, v_raw: np.ndarray, xr: np.ndarray, uf: np.ndarray,
             resync: np.ndarray | None = None, run: np.ndarray | None = None,
             ath: np.ndarray | None = None, extra: dict | None = None,
             sgon: np.ndarray | None = None) -> np.ndarray:
        """One tick. ``vm_raw``, ``v_raw`` (n, 2) counts; ``xr`` (n, 4), ``uf`` (n, 2) table
        integers; ``resync`` (n,) bool: ticks were missed before this one; ``run`` (n,)
        bool: the core drives the actuators (None: all do); ``ath`` (n,) the anchor
        threshold's integer (programs that anchor); ``extra``: the learning term's inputs
        (name -> (n,) integers; missing ones 0); ``sgon`` (n,) bool: the stop guard acts
        on the running reference (programs that guard per reference; None: it does).
        Returns DAC counts (n, 2) int32."""
        s = self.sig
        for name in self.prog.c_inputs:
            s[name] = (np.zeros(self.n, np.int32) if not extra or name not in extra
                       else np.asarray(extra[name]).astype(np.int32))
        if "ath" in self.prog.inputs:   # None: at the signal's bound (no anchoring, in effect)
            s["ath"] = (np.full(self.n, self.prog.signals["ath"].int_bound, np.int32) if ath is None
                        else np.asarray(ath).astype(np.int32))
        if "sgon" in self.prog.inputs:
            s["sgon"] = (np.ones(self.n, np.int32) if sgon is None
                         else np.asarray(sgon).astype(np.int32))
        s["resync"] = (np.zeros(self.n, np.int32) if resync is None
                       else np.asarray(resync).astype(np.int32))
        s["run"] = (np.ones(self.n, np.int32) if run is None
                    else np.asarray(run).astype(np.int32))
        for a in range(2):
            s[f"vm_raw{a}"] = vm_raw[:, a].astype(np.int32)
            s[f"v_raw{a}"] = v_raw[:, a].astype(np.int32)
            s[f"uf{a}"] = uf[:, a].astype(np.int32)
        for i in range(4):
            s[f"xr{i}"] = xr[:, i].astype(np.int32)
        lf = self.prog.learn_from if self.prog.learn_from is not None else len(self.prog.stmts)
        for j, st in enumerate(self.prog.stmts):
            if st.guard is None:
                s[st.target] = self._eval(st)
            else:  # runs where the guard holds; elsewhere target and residual stay
                run = (s[st.guard[0]] != 0) == st.guard[1]
                old = s.get(st.target, np.zeros(self.n, np.int32))
                if j < lf or run.any():
                    s[st.target] = np.where(run, self._eval(st, run), old)
                else:   # the learning section, running nowhere: not computed, as in the C
                    s[st.target] = old
            if self.first:
                # first tick: the previous samples are taken equal to the current ones
                for prev in self.prog.first_tick.get(st.target, ()):
                    s[prev] = s[st.target].copy()
        for state, src in self.prog.carried:
            s[state] = s[src]
        self.first = False
        return np.stack([s[o] for o in self.prog.outputs], axis=1)

    def _eval(self, st, run: np.ndarray | None = None) -> np.ndarray:
        s = self.sig
        if st.kind == "flag":
            ok = np.ones(self.n, bool) if not st.operands else s[st.operands[0]] == 0
            for g, t in st.gate:
                ok &= np.abs(s[g].astype(np.int64)) <= t
            return ok.astype(np.int32)
        if st.kind == "pick":
            cond, a, b = st.operands
            other = 0 if b is None else s[b]
            return np.where(s[cond] != 0, s[a], other).astype(np.int32)
        if st.kind == "count":
            cond, prev = st.operands
            down = np.maximum(s[prev] - 1, 0)
            return np.where(s[cond] != 0, down, st.const).astype(np.int32)
        if st.kind == "mac":
            acc = np.zeros(self.n, np.int64)
            for sg, a, b in st.pairs:
                acc = acc + np.int64(sg) * (s[a].astype(np.int64) * s[b].astype(np.int64))
            out = round_shift(acc, st.shift)
            base, reset = st.operands
            if base is not None:
                b0 = s[base].astype(np.int64)
                out = out + (b0 if reset is None else np.where(s[reset] != 0, 0, b0))
            return to_int32(np.clip(out, -st.limit, st.limit))
        if st.kind == "mul":
            a, b = st.operands
            acc = s[a].astype(np.int64) * s[b].astype(np.int64)
        else:
            acc = np.full(self.n, st.const, np.int64)
            for k, src in st.terms:
                acc = acc + np.int64(k) * s[src].astype(np.int64)
        if st.carry:
            acc = acc + self.resid[st.key]
        out = round_shift(acc, st.shift)
        if st.carry:
            new = acc - (out << np.int64(st.shift))
            self.resid[st.key] = new if run is None else np.where(run, new, self.resid[st.key])
        if st.clamp is not None:
            out = np.clip(out, st.clamp[0], st.clamp[1])
        return to_int32(out)


@dataclass(frozen=True)
class _Group:
    """Statements of one tick evaluated as one numpy operation: same level (none reads
    what another writes), same kind, carry, guard and clamp presence. Arrays are indexed
    (leg, statement, 1) so they broadcast over the batch axis."""

    kind: str
    rows: np.ndarray                 # (g,) target rows of the signal array
    src: np.ndarray | None = None    # lin: (m,) source rows; mul: (2, g); flag: (m,) gate rows
    K: np.ndarray | None = None      # lin: (L, g, m) coefficients (0: not a term in that leg)
    const: np.ndarray | None = None  # lin, count: (L, g, 1)
    shift: np.ndarray | None = None  # (L, g, 1)
    half: np.ndarray | None = None   # (L, g, 1): 2^(shift-1), 0 for shift 0
    res: np.ndarray | None = None    # (g,) residual rows (carry)
    cmask: np.ndarray | None = None  # (L, g, 1) 1 where that leg carries; None: all do
    lo: np.ndarray | None = None     # (L, g, 1) clamp limits
    hi: np.ndarray | None = None
    gate_T: np.ndarray | None = None  # flag: (L, m, 1)
    ops: np.ndarray | None = None    # flag: veto row (1,) or empty; pick: (3, g); count: (2, g)
    guard: tuple[int, bool] | None = None
    alias_dst: np.ndarray | None = None  # first tick: rows set to ...
    alias_src: np.ndarray | None = None  # ... these rows, right after the group
    check: bool = False              # range-check here (else once per tick, from S)
    #: the learning section's (one tick in DECIMATION per leg): not computed on a tick
    #: where its guard holds on no instance, as the C does not compute it
    sparse: bool = False
    msign: np.ndarray | None = None  # mac: (P, g, 1) signs of the products (src: (P, 2, g))
    base: np.ndarray | None = None   # mac: (g,) base rows, None: no base
    reset: int | None = None         # mac: row of the reset flag


class StackedTwin:
    """Integer state and tick of all transmissions for a batch of ``n`` instances,
    evaluated on (legs, signals, n) int64 arrays.

    The programs share their statement structure (the C core is one routine for all
    transmissions); the per-leg coefficients, constants, shifts, clamps and gate limits
    become vectors over the legs. A source that is a term of one leg's statement and not
    of another's gets coefficient 0 there: an exact no-op, since integer sums do not round.
    Statements are grouped by dependency level (a statement's level is above that of every
    earlier statement whose target or first-tick copy it reads, and of every earlier one
    that reads or writes its target), so the 54 statements of the default robot's tick run
    as 16 grouped evaluations instead of 54 per leg. Integer sums are exact (and, were a
    bound wrong, wrap modulo 2^64 in any order alike), so the grouping cannot change a
    result: this computes what :class:`TransmissionTwin` computes leg by leg, including its
    int32 range assertion on every rounded value (before a guard discards it; a learning
    section's statement whose guard holds on no instance is not computed, as in the C; an
    OverflowError is raised at the end of the tick rather than at the statement) and its
    guard semantics.
    """

    def __init__(self, progs: list[Program], n: int = 1):
        self.progs = list(progs)
        self.n = n
        self.legs = len(self.progs)
        p0 = self.progs[0]
        _check_same_structure(self.progs)
        rows: dict[str, int] = {"": 0}   # row 0: constant 0 (the pick's missing operand)

        def row(name: str) -> int:
            return rows.setdefault(name, len(rows))

        self.anchoring = "ath" in p0.inputs
        self.guard_refs = "sgon" in p0.inputs
        self.extra_names = tuple(p0.c_inputs)
        self.in_names = (*(f"vm_raw{a}" for a in range(2)), *(f"v_raw{a}" for a in range(2)),
                         *(f"xr{i}" for i in range(4)), *(f"uf{a}" for a in range(2)),
                         *(("ath",) if self.anchoring else ()), *self.extra_names,
                         *(("sgon",) if self.guard_refs else ()), "resync", "run")
        self.in_rows = np.array([row(s) for s in self.in_names])
        for state, src in p0.carried:
            row(state), row(src)
        res_rows: dict[str, int] = {}
        levels = _levels(p0)
        groups: dict[tuple, list[int]] = {}
        for j, st in enumerate(p0.stmts):
            row(st.target)
            carry = any(p.stmts[j].carry for p in self.progs)
            if carry:
                if st.key in res_rows:
                    raise ValueError(f"two statements share the residual {st.key!r}")
                res_rows[st.key] = len(res_rows)
            clamp = any(p.stmts[j].clamp is not None for p in self.progs)
            key = (levels[j], st.kind, carry, st.guard, clamp,
                   j if st.kind == "flag" else -1,   # flags: one each (own gate lists)
                   (len(st.pairs), st.operands[0] is None, st.operands[1])
                   if st.kind == "mac" else None)
            groups.setdefault(key, []).append(j)
        self.groups = []
        for key in sorted(groups, key=lambda k: (k[0], min(groups[k]))):
            self.groups.append(self._group(groups[key], key[2], key[4], row, res_rows))
        self.rows = rows
        self.res_rows = res_rows   # residual key -> row of R
        self.n_res = len(res_rows)
        self.carried_dst = np.array([rows[s] for s, _ in p0.carried])
        self.carried_src = np.array([rows[s] for _, s in p0.carried])
        self.out_rows = np.array([rows[o] for o in p0.outputs])
        # Rounded results are range-checked once per tick from S where S still holds them
        # (a row no guard masks and nothing else writes), else in their group, before the
        # guard's mask: one check instead of one per statement.
        writers: dict[int, int] = {}
        for g in self.groups:
            for r in g.rows:
                writers[int(r)] = writers.get(int(r), 0) + 1
        checked = []
        for i, g in enumerate(self.groups):
            if g.kind not in ("lin", "mul"):
                continue
            if g.guard is None and all(writers[int(r)] == 1 for r in g.rows):
                checked += [int(r) for r in g.rows]
            else:
                self.groups[i] = replace(g, check=True)
        self.checked_rows = np.array(checked, np.intp)
        self.reset()

    def _group(self, idx: list[int], carry: bool, clamp: bool, row, res_rows) -> _Group:
        L = self.legs
        sts = [[p.stmts[j] for j in idx] for p in self.progs]   # [leg][g]
        st0s = sts[0]
        kind = st0s[0].kind
        kw: dict = {"kind": kind, "rows": np.array([row(st.target) for st in st0s])}
        if st0s[0].guard is not None:
            kw["guard"] = (row(st0s[0].guard[0]), bool(st0s[0].guard[1]))
            lf = self.progs[0].learn_from
            kw["sparse"] = lf is not None and min(idx) >= lf
        first = self.progs[0].first_tick
        dst = [row(prev) for st in st0s for prev in first.get(st.target, ())]
        src = [row(st.target) for st in st0s for _ in first.get(st.target, ())]
        if dst:
            kw["alias_dst"], kw["alias_src"] = np.array(dst), np.array(src)
        col = (L, len(idx), 1)
        if kind in ("lin", "mul", "mac"):
            shift = np.array([[st.shift for st in leg] for leg in sts], np.int64).reshape(col)
            if shift.min() < 0:
                raise ValueError("negative shift")
            kw["shift"] = shift
            kw["half"] = np.where(shift > 0, np.int64(1) << np.maximum(shift - 1, 0), 0)
            if carry:
                kw["res"] = np.array([res_rows[st.key] for st in st0s])
                cm = np.array([[st.carry for st in leg] for leg in sts], np.int64).reshape(col)
                kw["cmask"] = None if cm.all() else cm
            if clamp:
                kw["lo"] = np.array([[st.clamp[0] if st.clamp else -INT64_MAX - 1 for st in leg]
                                     for leg in sts], np.int64).reshape(col)
                kw["hi"] = np.array([[st.clamp[1] if st.clamp else INT64_MAX for st in leg]
                                     for leg in sts], np.int64).reshape(col)
        if kind == "lin":
            srcs = list(dict.fromkeys(s for leg in sts for st in leg for _, s in st.terms))
            K = np.zeros((L, len(idx), len(srcs)), np.int64)
            for l, leg in enumerate(sts):
                for g, st in enumerate(leg):
                    for k, s in st.terms:
                        K[l, g, srcs.index(s)] += np.int64(k)
            kw["src"], kw["K"] = np.array([row(s) for s in srcs], np.intp), K
            kw["const"] = np.array([[st.const for st in leg] for leg in sts], np.int64).reshape(col)
        elif kind == "mul":
            kw["src"] = np.array([[row(st.operands[0]) for st in st0s],
                                  [row(st.operands[1]) for st in st0s]])
        elif kind == "mac":
            P = len(st0s[0].pairs)
            kw["src"] = np.array([[[row(st.pairs[q][1]) for st in st0s],
                                   [row(st.pairs[q][2]) for st in st0s]] for q in range(P)])
            kw["msign"] = np.array([[st.pairs[q][0] for st in st0s] for q in range(P)],
                                   np.int64).reshape(P, len(idx), 1)
            base, reset = st0s[0].operands
            if base is not None:
                kw["base"] = np.array([row(st.operands[0]) for st in st0s])
            if reset is not None:
                kw["reset"] = row(reset)
            lim = np.array([[st.limit for st in leg] for leg in sts], np.int64).reshape(col)
            kw["lo"], kw["hi"] = -lim, lim
        elif kind == "flag":
            (st,) = st0s
            kw["src"] = np.array([row(g) for g, _ in st.gate], np.intp)
            kw["gate_T"] = np.array([[t for _, t in leg[0].gate] for leg in sts],
                                    np.int64).reshape(L, len(st.gate), 1)
            kw["ops"] = np.array([row(st.operands[0])] if st.operands else [], np.intp)
        elif kind == "pick":
            kw["ops"] = np.array([[row(st.operands[0]) for st in st0s],
                                  [row(st.operands[1]) for st in st0s],
                                  [0 if st.operands[2] is None else row(st.operands[2])
                                   for st in st0s]])
        elif kind == "count":
            kw["ops"] = np.array([[row(st.operands[0]) for st in st0s],
                                  [row(st.operands[1]) for st in st0s]])
            const = np.array([[st.const for st in leg] for leg in sts], np.int64)
            if const.max() > INT32_MAX or const.min() < INT32_MIN:
                raise ValueError("count reload outside int32")
            kw["const"] = const.reshape(col)
        else:
            raise ValueError(f"statement kind {kind!r}")
        return _Group(**kw)

    def reset(self) -> None:
        # every signal starts at 0: the carried states as in the C, and a guarded target's
        # "previous value" before it was ever computed, as the per-leg twin takes it
        self.S = np.zeros((self.legs, len(self.rows), self.n), np.int64)
        self.R = np.zeros((self.legs, self.n_res, self.n), np.int64)
        # per instance: one set from a core's state (hamrgen.sil.snapshot) is past its first tick
        self.first = np.ones(self.n, bool)

    def signal(self, name: str) -> np.ndarray:
        """The signal ``name`` of every leg, (n, legs) int32."""
        return self.S[:, self.rows[name]].T.astype(np.int32)

    def step(self, vm_raw: np.ndarray, v_raw: np.ndarray, xr: np.ndarray, uf: np.ndarray,
             resync: np.ndarray | None = None, run: np.ndarray | None = None,
             ath: np.ndarray | None = None, extra: np.ndarray | None = None,
             sgon: np.ndarray | None = None) -> np.ndarray:
        """One tick. ``extra`` (n, legs, len(extra_names)): the learning term's inputs;
        ``sgon`` (n,) bool: the stop guard acts on the running reference (None: it does).
        ``vm_raw``, ``v_raw`` (n, legs, 2) counts; ``xr`` (n, legs, 4),
        ``uf`` (n, legs, 2) table integers; ``resync`` (n,) bool: ticks were missed before
        this one; ``run`` (n,) bool: the core drives the actuators (None: all do); ``ath``
        (n, legs) the anchor thresholds' integers (programs that anchor). Returns DAC
        counts (n, legs, 2) int32."""
        S, R = self.S, self.R
        # inputs pass through int32 as in the per-leg twin
        if self.anchoring and ath is None:   # at the signal's bound (no anchoring, in effect)
            ath = np.broadcast_to([p.signals["ath"].int_bound for p in self.progs], (len(xr), self.legs))
        parts = [vm_raw, v_raw, xr, uf] + ([np.asarray(ath)[..., None]] if self.anchoring else [])
        if self.extra_names:
            parts.append(np.zeros((len(xr), self.legs, len(self.extra_names)), np.int64)
                         if extra is None else np.asarray(extra))
        if self.guard_refs:
            on = np.ones(len(xr), np.int64) if sgon is None else np.asarray(sgon).astype(np.int64)
            parts.append(np.broadcast_to(on[:, None, None], (len(xr), self.legs, 1)))
        block = np.concatenate(parts, axis=2).astype(np.int32)
        S[:, self.in_rows[:-2]] = block.transpose(1, 2, 0)
        S[:, self.in_rows[-2]] = 0 if resync is None else np.asarray(resync).astype(np.int32)
        S[:, self.in_rows[-1]] = 1 if run is None else np.asarray(run).astype(np.int32)
        first = self.first if self.first.any() else None
        for g in self.groups:
            kind = g.kind
            if g.guard is not None:
                run = ((S[:, g.guard[0]] != 0) == g.guard[1])[:, None, :]
                if g.sparse and g.alias_dst is None and not run.any():
                    continue   # runs nowhere: targets and residuals stay, as the mask keeps them
            if kind == "lin" or kind == "mul":
                if kind == "lin":
                    acc = np.matmul(g.K, S.take(g.src, axis=1)) + g.const
                else:
                    acc = S.take(g.src[0], axis=1) * S.take(g.src[1], axis=1)
                if g.res is not None:
                    acc = acc + R.take(g.res, axis=1)
                out = (acc + g.half) >> g.shift
                if g.res is not None:
                    resid = acc - (out << g.shift)
                    if g.cmask is not None:
                        resid = resid * g.cmask
                if g.lo is not None:
                    out = np.clip(out, g.lo, g.hi)
                if g.check:
                    _check_int32(out)
            elif kind == "mac":
                acc = 0
                for q in range(len(g.src)):
                    acc = acc + g.msign[q] * (S.take(g.src[q, 0], axis=1) * S.take(g.src[q, 1], axis=1))
                out = (acc + g.half) >> g.shift
                if g.base is not None:
                    b0 = S.take(g.base, axis=1)
                    if g.reset is not None:
                        b0 = np.where(S[:, g.reset][:, None, :] != 0, 0, b0)
                    out = out + b0
                out = np.clip(out, g.lo, g.hi)
            elif kind == "flag":
                ok = np.all(np.abs(S.take(g.src, axis=1)) <= g.gate_T, axis=1, keepdims=True)
                if len(g.ops):
                    ok &= S.take(g.ops, axis=1) == 0
                out = ok.astype(np.int64)
            elif kind == "pick":
                out = np.where(S.take(g.ops[0], axis=1) != 0, S.take(g.ops[1], axis=1),
                               S.take(g.ops[2], axis=1))
            else:  # count
                down = np.maximum(S.take(g.ops[1], axis=1) - 1, 0)
                out = np.where(S.take(g.ops[0], axis=1) != 0, down, g.const)
            if g.guard is not None:  # runs where the guard holds; elsewhere target and residual stay
                out = np.where(run, out, S.take(g.rows, axis=1))
                if g.res is not None:
                    resid = np.where(run, resid, R.take(g.res, axis=1))
            S[:, g.rows] = out
            if g.res is not None:
                R[:, g.res] = resid
            if first is not None and g.alias_dst is not None:
                # first tick: the previous samples are taken equal to the current ones
                S[:, g.alias_dst] = np.where(first, S.take(g.alias_src, axis=1), S[:, g.alias_dst])
        # the rounded values no guard masks: each row has one writer, so it still holds them
        _check_int32(S.take(self.checked_rows, axis=1))
        S[:, self.carried_dst] = S.take(self.carried_src, axis=1)
        self.first = np.zeros(self.n, bool)
        return S.take(self.out_rows, axis=1).transpose(2, 0, 1).astype(np.int32)


def _check_int32(x: np.ndarray) -> None:
    """:func:`~hamrgen.codegen.fixedpoint.to_int32`'s assertion (a failure is a generator bug)."""
    if x.size and (x.max() > INT32_MAX or x.min() < INT32_MIN):
        raise OverflowError("fixed-point value outside int32: the bound analysis is wrong")


def _check_same_structure(progs: list[Program]) -> None:
    p0 = progs[0]
    for p in progs[1:]:
        same = (len(p.stmts) == len(p0.stmts) and p.carried == p0.carried
                and p.first_tick == p0.first_tick and p.outputs == p0.outputs)
        for a, b in zip(p0.stmts, p.stmts):
            same = same and (a.target, a.kind, a.key, a.guard, a.operands,
                             tuple(g for g, _ in a.gate), a.pairs) == \
                (b.target, b.kind, b.key, b.guard, b.operands, tuple(g for g, _ in b.gate), b.pairs)
        if not same:
            raise ValueError(f"transmissions {p0.leg} and {p.leg} differ in statement "
                             "structure; the stacked twin needs one shared structure")


def _levels(prog: Program) -> list[int]:
    """Dependency level of each statement (1-based): above the last writer of everything
    it reads or writes and above every earlier reader of what it writes; a statement's
    writes include its first-tick copies and its residual."""
    last_write: dict[str, int] = {}
    last_read: dict[str, int] = {}
    out = []
    for st in prog.stmts:
        reads = [s for _, s in st.terms] + [g for g, _ in st.gate]
        reads += [x for _, a, b in st.pairs for x in (a, b)]
        reads += [o for o in (st.operands or ()) if o is not None]
        writes = [st.target, *prog.first_tick.get(st.target, ())]
        if st.guard is not None:
            reads += [st.guard[0], st.target]   # the guard keeps the old target elsewhere
        if st.carry:
            reads.append("resid:" + st.key)
            writes.append("resid:" + st.key)
        lvl = 1 + max([last_write.get(s, 0) for s in reads + writes]
                      + [last_read.get(s, 0) for s in writes])
        for s in reads:
            last_read[s] = max(last_read.get(s, 0), lvl)
        for s in writes:
            last_write[s] = lvl
        out.append(lvl)
    return out


class Sequencer:
    """The core's reference sequencing (``<prefix>_ctrl_step``'s mailbox, missed-tick
    counter, phase and table index logic) for ``n`` instances: shared by the twin and the
    float core."""

    def __init__(self, dphase: np.ndarray, offsets: np.ndarray, table_points: int, n: int):
        self.dphase = np.asarray(dphase, np.uint64)       # (R,)
        self.offsets = np.asarray(offsets, np.uint64)     # (R, 4)
        self.shift = np.uint64(32 - int(np.log2(table_points)))
        self.n_refs = len(self.dphase)
        self.n = n
        self.init()

    def init(self) -> None:
        n = self.n
        self.phase = np.zeros(n, np.uint64)
        self.ref = np.zeros(n, np.int64)
        self.enabled = np.zeros(n, bool)
        # the mailbox word: ref | enable << 8 | disable count << 9 | sequence << 16
        self.next_ref = np.zeros(n, np.int64)
        self.next_enabled = np.zeros(n, bool)
        self.next_stops = np.zeros(n, np.int64)     # disables commanded, modulo 128
        self.next_seq = np.zeros(n, np.int64)
        self.stops_seen = np.zeros(n, np.int64)     # the count as the last tick read it
        self.cmd_seq = np.zeros(n, np.int64)        # sequence of the word last taken
        self.missed_pending = np.zeros(n, np.uint64)  # missed_in - missed_seen, mod 2^32
        self.resync = np.zeros(n, bool)             # this tick was preceded by missed ticks
        self.integral = np.ones(n, bool)            # integral action on (<prefix>_ctrl_integral)

    def command(self, ref: int, enable: bool, which=slice(None)) -> int:
        if not 0 <= ref < self.n_refs:
            return -1
        self.next_ref[which] = ref
        self.next_enabled[which] = bool(enable)
        # the C adds 1 << 16 (and 1 << 9 for a disable) to the old word: the count's wrap
        # from 127 carries into the sequence
        carry = 0
        if not enable:
            carry = (self.next_stops[which] + 1) >> 7
            self.next_stops[which] = (self.next_stops[which] + 1) & 0x7F
        self.next_seq[which] = (self.next_seq[which] + 1 + carry) & 0xFFFF
        return 0

    def set_integral(self, on: bool, which=slice(None)) -> None:
        """``<prefix>_ctrl_integral``: integral action on, or off (a rig's fixed floor)."""
        self.integral[which] = bool(on)

    @property
    def run(self) -> np.ndarray:
        """(n,) the integrators run this tick: driving, with integral action on."""
        return self.enabled & self.integral

    def advance(self) -> None:
        """The start of a tick: take the missed ticks reported since the last one, advance
        the phase (noting a stride boundary crossed inside them), apply a disable at once
        (one stored since the last tick, or the word's own), else take the mailbox's
        command at a boundary."""
        mask = np.uint64(2 ** 32 - 1)
        stop = (self.next_stops != self.stops_seen) | ~self.next_enabled
        self.stops_seen = self.next_stops.copy()
        m = self.missed_pending
        self.resync = m != 0
        adv = self.resync & self.enabled
        # m dphase + phase <= (2^32 - 1)^2 + 2^32 - 1 < 2^64: exact in uint64, as in the C
        total = m * self.dphase[self.ref] + self.phase
        crossed = adv & ((total >> np.uint64(32)) != 0)
        self.phase = np.where(adv, total & mask, self.phase)
        self.missed_pending = np.zeros(self.n, np.uint64)
        nxt = (self.phase + self.dphase[self.ref]) & mask
        # a disable: the word's reference and sequence when the word is the disable itself
        own = stop & ~self.next_enabled
        stop_ref = np.where(own, self.next_ref, self.ref)
        stop_change = stop & ((stop_ref != self.ref) | self.enabled)
        boundary = ~stop & (crossed | (nxt < self.phase) | ~self.enabled)
        change = boundary & ((self.next_ref != self.ref) | (self.next_enabled != self.enabled))
        self.cmd_seq = np.where(boundary | own, self.next_seq, self.cmd_seq)
        self.ref = np.where(change, self.next_ref, stop_ref)
        self.enabled = np.where(change, self.next_enabled, self.enabled & ~stop)
        self.phase = np.where(change | stop_change, np.uint64(0), nxt)

    def missed(self, n_ticks: int, which=slice(None)) -> None:
        """``<prefix>_ctrl_missed``: ``n_ticks`` more for the next tick to take (mod 2^32)."""
        mask = np.uint64(2 ** 32 - 1)
        self.missed_pending[which] = (self.missed_pending[which] + np.uint64(n_ticks)) & mask

    def index(self, leg: int) -> np.ndarray:
        """Table index of ``leg`` at the current phase, (n,) int64."""
        mask = np.uint64(2 ** 32 - 1)
        return (((self.phase + self.offsets[self.ref, leg]) & mask) >> self.shift).astype(np.int64)

    def indices(self) -> np.ndarray:
        """Table indices of all legs at the current phase, (n, legs) int64."""
        mask = np.uint64(2 ** 32 - 1)
        return (((self.phase[:, None] + self.offsets[self.ref]) & mask) >> self.shift).astype(np.int64)


def learning_basis(phase: np.ndarray, H: int) -> dict[str, np.ndarray]:
    """The learning basis in real units at stride phase ``phase`` (fraction): cos and sin of
    h 2 pi phase for h = 1 .. H (a reference with fewer harmonics has zero gains and
    weights above its own, so its basis need not end)."""
    out = {}
    for h in range(1, H + 1):
        out[f"lb{2 * h - 1}"] = np.cos(2 * np.pi * h * phase)
        out[f"lb{2 * h}"] = np.sin(2 * np.pi * h * phase)
    return out


def learning_ticks(ticks: np.ndarray, legs: int) -> np.ndarray:
    """(n, legs) bool: each leg's learning tick, one in DECIMATION round robin over the legs
    (``(ticks + leg) mod DECIMATION == 0``, ``ticks`` the core's count before this tick)."""
    t = np.asarray(ticks).astype(np.int64).reshape(-1, 1)
    return ((t + np.arange(legs)[None, :]) % DECIMATION) == 0


def restart_flags(pending: np.ndarray, wrap: np.ndarray, enabled: np.ndarray,
                  la: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A wrap (or the core disabled) restarts a leg's stride sums on its next learning tick:
    (this tick's restart flags, the pending restarts after it)."""
    pending = pending | wrap | ~enabled
    return la & pending, pending & ~la


def learning_gain_inputs(g: np.ndarray, tags: list[str], H: int) -> dict[str, np.ndarray]:
    """``g`` (..., learned, 2H + 1) [Re G_0..G_H, Im G_1..G_H] -> the gain inputs by name."""
    out = {}
    for i, tag in enumerate(tags):
        for h in range(H + 1):
            out[f"lgc{tag}{h}"] = g[..., i, h]
            if h:
                out[f"lgs{tag}{h}"] = g[..., i, H + h]
    return out


class LearnSeq:
    """The learning term's per-leg inputs as ``<prefix>_ctrl_step`` forms them, for ``n``
    instances: the stride basis at the leg's table index (cos and sin of h times its
    phase, 0 above the running reference's harmonics), the stride-wrap flags and the
    running reference's gains; and the reference the weights were learned for (a new
    reference starts from zero weights). ``real``: the basis and the gains in real units
    (the float loop's), else the core's integers."""

    def __init__(self, core, n: int, real: bool = False, gains_real: np.ndarray | None = None):
        lrn = core.learn
        self.H = int(lrn["H"])
        self.cos = np.array(lrn["cos"], np.int64)
        self.P = len(self.cos)
        self.bits = int(np.log2(self.P))
        self.gain = (np.array([r["lgain"] for r in core.refs], np.int64) if gains_real is None
                     else np.asarray(gains_real))          # (R, legs, learned, 2H + 1)
        self.tags = [LEARN_TAGS[a] for a in lrn["actuators"]]
        self.weights = [f"lw{t}{k}" for t in self.tags for k in range(2 * self.H + 1)]
        self.real = real
        self.n = n
        self.init()

    def init(self) -> None:
        self.lph = np.zeros((self.n, N_LEGS), np.uint64)
        self.pending = np.zeros((self.n, N_LEGS), bool)
        self.lref = np.zeros(self.n, np.int64)
        self._gains: tuple[np.ndarray, dict] | None = None
        self._idle: tuple[np.ndarray, dict] | None = None

    def inputs(self, seq: "Sequencer", ticks: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """(name -> (n, legs) values, (n,) instances whose weights restart at zero);
        ``ticks`` (n,): the core's tick count before this tick."""
        en = seq.enabled[:, None]
        la = learning_ticks(ticks, N_LEGS)
        # the running references' gains (formed again only when a reference changes)
        if self._gains is None or not np.array_equal(self._gains[0], seq.ref):
            self._gains = (seq.ref.copy(), learning_gain_inputs(self.gain[seq.ref], self.tags, self.H))
        changed = seq.ref != self.lref
        self.lref = seq.ref.copy()
        if not la.any():
            # no leg's learning tick: every flag and the basis are 0; a disabled core's
            # restart waits for the leg's next learning tick (restart_flags)
            self.pending |= ~en
            if self._idle is None or self._idle[0].shape != la.shape:
                z = np.zeros(la.shape, float if self.real else np.int64)
                z.setflags(write=False)   # shared by every input: read only
                self._idle = (z, {n: z for n in ("lb0", "lu", "la", "lw",
                                                  *(f"lb{k}" for k in range(1, 2 * self.H + 1)))})
            return {**self._idle[1], **self._gains[1]}, changed
        mask = np.uint64(2 ** 32 - 1)
        ph = (seq.phase[:, None] + seq.offsets[seq.ref]) & mask
        idx = (ph >> np.uint64(32 - self.bits)).astype(np.int64)
        # a wrap: the phase fell since the leg's last learning tick
        wrap = la & (ph < self.lph)
        self.lph = np.where(la, ph, self.lph)
        lw, self.pending = restart_flags(self.pending, wrap, en, la)
        one = 1.0 if self.real else 2 ** BASIS_BITS
        out: dict[str, np.ndarray] = {"lb0": np.where(la, one, 0), "lu": (wrap & en).astype(np.int64),
                                      "la": la.astype(np.int64), "lw": lw.astype(np.int64)}
        P = self.P
        if self.real:
            out.update({k: np.where(la, v, 0.0) for k, v in learning_basis(idx / P, self.H).items()})
        else:
            for h in range(1, self.H + 1):
                j = (h * idx) & (P - 1)
                out[f"lb{2 * h - 1}"] = np.where(la, self.cos[j], 0)
                out[f"lb{2 * h}"] = np.where(la, self.cos[(j + 3 * P // 4) & (P - 1)], 0)
        out.update(self._gains[1])
        return out, changed


def anchor_tables(core) -> tuple[np.ndarray, np.ndarray]:
    """The anchor thresholds' integers: per reference and leg (R, legs), and idle (legs,)
    (zeros when the design does not anchor: the input is then not read)."""
    legs = len(core.programs)
    table = np.array([r.get("ath", [0] * legs) for r in core.refs], np.int64).reshape(-1, legs)
    return table, np.array(core.ath_idle or [0] * legs, np.int64)


def guard_table(core) -> np.ndarray | None:
    """(R,): 1 where the stop guard acts on the reference (None: the core does not select
    it per reference)."""
    if "sgon" not in core.programs[0].inputs:
        return None
    return np.array([r["sgon"] for r in core.refs], np.int64)


class CoreTwin:
    """The whole generated core (4 transmissions, phase, references, mailbox, input
    saturation, telemetry) in numpy, for ``n`` independent instances; mirrors
    ``<prefix>_ctrl_step`` of the generated C.

    ``per_leg``: run each transmission's program on its own (:class:`TransmissionTwin`,
    the reference; ~10x slower for one instance) instead of all legs stacked
    (:class:`StackedTwin`); both give the same integers."""

    def __init__(self, core, n: int = 1, per_leg: bool = False):
        self.core = core
        self.n = n
        self.per_leg = per_leg
        self.xr_table = np.array([r["xr"] for r in core.refs], np.int64)   # (R, 4, P, 4)
        self.uf_table = np.array([r["uf"] for r in core.refs], np.int64)   # (R, 4, P, 2)
        self.ath_table, self.ath_idle = anchor_tables(core)                # (R, 4), (4,)
        self.guard_table = guard_table(core)                               # (R,) or None
        self.seq = Sequencer([r["dphase"] for r in core.refs], [r["offsets"] for r in core.refs],
                             self.xr_table.shape[2], n)
        self.n_legs = len(core.programs)
        self._legs = np.arange(self.n_legs)[None, :]
        if per_leg:
            self.tx = [TransmissionTwin(p, n) for p in core.programs]
        else:
            self.legs = StackedTwin(core.programs, n)
        self.gate_flag = next(st.target for st in core.programs[0].stmts if st.kind == "flag")
        self.learn = LearnSeq(core, n) if core.learn else None
        self.init()

    def init(self) -> None:
        if self.per_leg:
            for t in self.tx:
                t.reset()
        else:
            self.legs.reset()
        self.seq.init()
        if self.learn is not None:
            self.learn.init()
        self.xr = np.zeros((self.n, self.n_legs, 4), np.int64)
        self.ticks = np.zeros(self.n, np.uint64)
        self.clamped = np.zeros(self.n, np.uint64)
        self.gate_open = np.ones((self.n, self.n_legs), np.uint8)

    def missed(self, n_ticks: int, which=slice(None)) -> None:
        """Mirror of ``<prefix>_ctrl_missed``."""
        self.seq.missed(n_ticks, which)

    def command(self, ref: int, enable: bool, which=slice(None)) -> int:
        return self.seq.command(ref, enable, which)

    def integral(self, on: bool, which=slice(None)) -> None:
        """Mirror of ``<prefix>_ctrl_integral``."""
        self.seq.set_integral(on, which)

    def signal(self, name: str) -> np.ndarray:
        """Signal ``name`` of the last tick (or a carried state), (n, legs) int32."""
        if self.per_leg:
            return np.stack([t.sig[name] for t in self.tx], axis=1).astype(np.int32)
        return self.legs.signal(name)

    def step(self, vm: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``vm``, ``v`` (n, 8) ADC counts (as the C's uint16_t: taken modulo 2^16) ->
        DAC counts (n, 8)."""
        adc_max = self.core.adc_max
        vm16 = np.asarray(vm).astype(np.uint16)
        v16 = np.asarray(v).astype(np.uint16)
        over = (vm16 > adc_max).sum(axis=1) + (v16 > adc_max).sum(axis=1)
        self.clamped = np.minimum(self.clamped + over.astype(np.uint64), np.uint64(2 ** 32 - 1))
        vm_c = np.minimum(vm16, adc_max).astype(np.int32)
        v_c = np.minimum(v16, adc_max).astype(np.int32)
        seq = self.seq
        seq.advance()
        self.extra = None
        if self.learn is not None:
            self.extra, changed = self.learn.inputs(seq, self.ticks)
            if changed.any():
                self._zero_weights(changed)
        if self.per_leg:
            return self._step_per_leg(vm_c, v_c)
        n, L = self.n, self.n_legs
        idx = seq.indices()
        ref = seq.ref[:, None]
        self.xr = self.xr_table[ref, self._legs, idx]                        # (n, L, 4)
        uf = self.uf_table[ref, self._legs, idx]                             # (n, L, 2)
        ath = np.where(seq.enabled[:, None], self.ath_table[seq.ref], self.ath_idle[None, :])
        extra = None
        if self.extra is not None:
            extra = np.stack([self.extra[name] for name in self.legs.extra_names], axis=2)
        sgon = None if self.guard_table is None else self.guard_table[seq.ref]
        out = self.legs.step(vm_c.reshape(n, L, 2), v_c.reshape(n, L, 2), self.xr, uf, seq.resync,
                             seq.run, ath, extra, sgon)
        self.gate_open = (self.legs.S[:, self.legs.rows[self.gate_flag]] != 0).T.astype(np.uint8)
        self.ticks = (self.ticks + np.uint64(1)) & np.uint64(2 ** 32 - 1)
        return np.where(seq.enabled[:, None], out.reshape(n, 2 * L),
                        self.core.u0_counts).astype(np.int32)

    def _step_per_leg(self, vm_c: np.ndarray, v_c: np.ndarray) -> np.ndarray:
        seq = self.seq
        dac = np.empty((self.n, 2 * self.n_legs), np.int32)
        sgon = None if self.guard_table is None else self.guard_table[seq.ref]
        for leg, t in enumerate(self.tx):
            idx = seq.index(leg)
            xr = self.xr_table[seq.ref, leg, idx]
            uf = self.uf_table[seq.ref, leg, idx]
            self.xr[:, leg] = xr
            ath = np.where(seq.enabled, self.ath_table[seq.ref, leg], self.ath_idle[leg])
            extra = None if self.extra is None else {k: v[:, leg] for k, v in self.extra.items()}
            out = t.step(vm_c[:, 2 * leg:2 * leg + 2], v_c[:, 2 * leg:2 * leg + 2], xr, uf,
                         seq.resync, seq.run, ath, extra, sgon)
            self.gate_open[:, leg] = (t.sig[self.gate_flag] != 0)
            dac[:, 2 * leg:2 * leg + 2] = np.where(seq.enabled[:, None], out,
                                                    self.core.u0_counts)
        self.ticks = (self.ticks + np.uint64(1)) & np.uint64(2 ** 32 - 1)
        return dac

    def _zero_weights(self, which: np.ndarray) -> None:
        """A new reference: its learned weights start at zero (the C zeroes them too)."""
        for name in self.learn.weights:
            if self.per_leg:
                for t in self.tx:
                    t.sig[name] = np.where(which, 0, t.sig[name]).astype(np.int32)
            else:
                r = self.legs.rows[name]
                self.legs.S[:, r, which] = 0

    def x_hat(self) -> np.ndarray:
        """Estimates (n, 4, 6) as integers."""
        if self.per_leg:
            return np.stack([np.stack([t.sig[f"x{i}"] for i in range(6)], axis=1) for t in self.tx],
                            axis=1)
        s = self.legs
        return s.S[:, [s.rows[f"x{i}"] for i in range(6)]].transpose(2, 0, 1).astype(np.int32)

    def telemetry(self) -> np.ndarray:
        """The telemetry records (n,) of :data:`~hamrgen.codegen.telemetry.TELEMETRY_DTYPE`
        the C core gives after the same ticks."""
        out = np.zeros(self.n, TELEMETRY_DTYPE)
        out["tick"] = self.ticks
        out["clamped"] = self.clamped
        out["phase"] = self.seq.phase
        out["x_hat"] = self.x_hat()
        out["x_ref"] = self.xr
        out["rec_left"] = self.signal("rec_p0")
        out["gate_open"] = self.gate_open
        out["ref"] = self.seq.ref
        out["enabled"] = self.seq.enabled
        out["cmd_seq"] = self.seq.cmd_seq
        return out
