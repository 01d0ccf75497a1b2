"""The generated core's whole state, read from the compiled C and set into the Python twin.

A twin check steps the numpy twin once per tick whatever the batch size, so a 30 s run
costs 75,000 steps (~50 s) while 50 short runs together cost a few thousand. Cut into
segments, a long run checks as a batch of short ones: segment i's twin starts from the
C's state before its first tick and must end on the C's state before segment i + 1's
first tick. Both are states of the same full set of variables (everything the twin
carries from one tick to the next), so a chain of segments that each match the C's DAC
counts and telemetry and end on the next one's start state is the continuous check,
tick for tick.

The layout of ``<prefix>_ctrl_t`` is read from the generated header beside the library
(the template is its one source) and held to the compiled ``<prefix>_ctrl_sizeof()``.
"""

from __future__ import annotations

import ctypes
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hamrgen.codegen.render import Core, c_names, split_index
from hamrgen.codegen.twin import CoreTwin
from hamrgen.sil.host import HostCore

_CTYPES = {"int32_t": ctypes.c_int32, "int64_t": ctypes.c_int64, "uint32_t": ctypes.c_uint32,
           "uint16_t": ctypes.c_uint16, "uint8_t": ctypes.c_uint8}
_FIELD = re.compile(r"^\s*(?:volatile\s+)?(\w+)\s+(\w+)((?:\[\w+\])*)\s*;")

#: every variable the twin carries between ticks besides the transmissions' signals
SEQ_FIELDS = ("phase", "ref", "enabled", "next_ref", "next_enabled", "next_stops", "next_seq",
              "stops_seen", "cmd_seq", "missed_pending", "integral")


class SnapshotError(RuntimeError):
    """The generated header and the compiled core disagree, or the core has state the
    twin cannot be set to (a generator bug, not a user error)."""


def _struct_body(text: str, name: str) -> list[str]:
    m = re.search(r"\}\s*" + re.escape(name) + r"\s*;", text)
    start = text.rfind("typedef struct {", 0, m.start()) if m else -1
    if start < 0:
        raise SnapshotError(f"no struct {name} in the generated header")
    return [ln for ln in text[start:m.start()].splitlines() if _FIELD.match(ln)]


def _struct(lines: list[str], types: dict, consts: dict) -> type[ctypes.Structure]:
    fields = []
    for ln in lines:
        typ, name, dims = _FIELD.match(ln).groups()
        t = types.get(typ)
        if t is None:
            raise SnapshotError(f"field {name}: type {typ} not known to the snapshot reader")
        for d in reversed(re.findall(r"\[(\w+)\]", dims)):
            t = t * int(consts.get(d, d))
        fields.append((name, t))
    return type("S", (ctypes.Structure,), {"_fields_": fields})


@dataclass(frozen=True)
class CoreLayout:
    """``<prefix>_ctrl_t`` as ctypes structures (natural alignment, the host ABI the
    library was compiled for)."""

    ctrl: type[ctypes.Structure]
    tx: type[ctypes.Structure]

    @classmethod
    def read(cls, header: Path, prefix: str, sizeof: int) -> "CoreLayout":
        text = Path(header).read_text()
        consts = {m.group(1): m.group(2) for m in
                  re.finditer(r"#define\s+(\w+)\s+(\d+)u?\b", text)}
        tx = _struct(_struct_body(text, f"{prefix}_tx_state_t"), _CTYPES, consts)
        ctrl = _struct(_struct_body(text, f"{prefix}_ctrl_t"),
                       {**_CTYPES, f"{prefix}_tx_state_t": tx}, consts)
        if ctypes.sizeof(ctrl) != sizeof:
            raise SnapshotError(f"{header.name}: {prefix}_ctrl_t is {ctypes.sizeof(ctrl)} bytes "
                                f"as read, {sizeof} as compiled")
        return cls(ctrl, tx)


#: the learning term's variables of ``<prefix>_ctrl_t`` and of the twin's LearnSeq
LEARN_FIELDS = (("lph", "lph"), ("lpend", "pending"), ("lref", "lref"))


class CoreState:
    """Decodes raw ``<prefix>_ctrl_t`` images into the twin's variables, and reads and
    sets those variables in a :class:`CoreTwin` (stacked)."""

    def __init__(self, core: Core, host: HostCore, header: Path):
        self.core = core
        self.layout = CoreLayout.read(header, host.prefix, host.size)
        p = core.programs[0]
        names = c_names(p)
        # the carried states and those updated in place (the learning term's)
        self.carried = [s for s, _ in p.carried] + list(p.persistent)
        self.learn = bool(core.learn)
        self.res_keys = [st.key for st in p.stmts if st.carry]
        # (field, index) in hamr_tx_state_t of each carried signal and residual
        self.s_at = [self._at(names[s], "t->") for s in self.carried]
        self.r_at = [self._at("r_{}[{}]".format(*split_index(k)), "") for k in self.res_keys]

    def _at(self, expr: str, strip: str) -> tuple[str, int]:
        m = re.fullmatch(re.escape(strip) + r"(\w+)\[(\d+)\]", expr)
        if not m or m.group(1) not in dict(self.layout.tx._fields_):
            raise SnapshotError(f"{expr}: not a field of the transmission state")
        return m.group(1), int(m.group(2))

    def decode(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        """Raw images (m, sizeof) bytes -> the twin's variables, one entry per image."""
        recs = [self.layout.ctrl.from_buffer_copy(bytes(r)) for r in np.asarray(raw, np.uint8)]
        legs = len(self.core.programs)
        keys = ("S", "R", "ticks", "clamped", "first", *SEQ_FIELDS,
                *(f for f, _ in LEARN_FIELDS if self.learn))
        out: dict[str, list] = {k: [] for k in keys}
        for c in recs:
            if self.learn:
                for f, _ in LEARN_FIELDS:
                    v = getattr(c, f)
                    out[f].append(v[:] if isinstance(v, ctypes.Array) else v)
            out["S"].append([[getattr(c.tx[l], f)[i] for f, i in self.s_at] for l in range(legs)])
            out["R"].append([[getattr(c.tx[l], f)[i] for f, i in self.r_at] for l in range(legs)])
            word = int(c.mailbox)
            out["next_ref"].append(word & 0xFF)
            out["next_enabled"].append(bool(word & 0x100))
            out["next_stops"].append((word >> 9) & 0x7F)
            out["next_seq"].append(word >> 16)
            out["missed_pending"].append((int(c.missed_in) - int(c.missed_seen)) & 0xFFFFFFFF)
            for k, v in (("ticks", c.ticks), ("clamped", c.clamped), ("first", bool(c.first)),
                         ("phase", c.phase), ("ref", c.ref), ("enabled", bool(c.enabled)),
                         ("stops_seen", c.stops_seen), ("cmd_seq", c.cmd_seq),
                         ("integral", bool(c.integral_in))):
                out[k].append(v)
            if c.resync:
                raise SnapshotError("an image taken inside a tick (resync set)")
        return {k: np.array(v) for k, v in out.items()}

    def of_twin(self, twin: CoreTwin, which: np.ndarray) -> dict[str, np.ndarray]:
        """The same variables of ``twin``'s instances ``which``."""
        st = twin.legs
        out = {"S": st.S[:, [st.rows[s] for s in self.carried]][..., which].transpose(2, 0, 1),
               "R": st.R[:, [st.res_rows[k] for k in self.res_keys]][..., which].transpose(2, 0, 1),
               "ticks": twin.ticks[which], "clamped": twin.clamped[which],
               "first": st.first[which]}
        out.update({k: getattr(twin.seq, k)[which] for k in SEQ_FIELDS})
        if self.learn:
            out.update({f: getattr(twin.learn, a)[which] for f, a in LEARN_FIELDS})
        return out

    def set_twin(self, twin: CoreTwin, which: np.ndarray, state: dict[str, np.ndarray]) -> None:
        """Set ``twin``'s instances ``which`` to ``state`` (from :meth:`decode`)."""
        st = twin.legs
        for j, s in enumerate(self.carried):
            st.S[:, st.rows[s], which] = state["S"][:, :, j].T
        for j, k in enumerate(self.res_keys):
            st.R[:, st.res_rows[k], which] = state["R"][:, :, j].T
        st.first[which] = state["first"]
        twin.ticks[which] = state["ticks"].astype(np.uint64)
        twin.clamped[which] = state["clamped"].astype(np.uint64)
        for k in SEQ_FIELDS:
            arr = getattr(twin.seq, k)
            arr[which] = state[k].astype(arr.dtype)
        if self.learn:
            for f, a in LEARN_FIELDS:
                arr = getattr(twin.learn, a)
                arr[which] = state[f].astype(arr.dtype)


def differing(a: dict[str, np.ndarray], b: dict[str, np.ndarray], i: int, j: int) -> list[str]:
    """Names of the variables where entry ``i`` of ``a`` and entry ``j`` of ``b`` differ."""
    return [k for k in a if not np.array_equal(np.asarray(a[k][i]).astype(np.int64),
                                               np.asarray(b[k][j]).astype(np.int64))]

