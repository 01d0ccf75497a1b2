"""Recorded input streams, the one input every target replays (``Target.replay``).

A stream is what the firmware read tick by tick (the ADC counts of V^m and V of the 8
channels) with the events around it (a command before a step, ticks the firmware
missed), however it was recorded: the SIL's experiments (:mod:`hamrgen.targets.cortex_m.pil`),
the fault campaign, a lab's log. :meth:`Stream.records` is its byte form for a replayer
on a device (``cortex_m/pil_main.c`` reads it); :func:`twin_output` is what the Python
twin gives on it, the expected output of every target.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hamrgen.codegen.twin import CoreTwin
from hamrgen.robot.shape import N_CHANNELS

#: one input record (pil_main.c's PIL_*): op, ref, enable, integral (OP_COMMAND: 0 on,
#: 1 off, <prefix>_ctrl_integral before the command), then the ADC counts of V^m and of V
#: (uint16, little endian)
REC_VM = 4
REC_V = REC_VM + 2 * N_CHANNELS
REC_BYTES = REC_V + 2 * N_CHANNELS
OP_STEP, OP_MISSED, OP_COMMAND, OP_RESET = 0, 1, 2, 3


@dataclass(frozen=True)
class Stream:
    """One recorded input stream: per tick ``ops`` (OP_STEP, OP_MISSED, OP_COMMAND), the
    ADC counts read ``vm``, ``v`` (n, 8) and, per stepped tick, the DAC counts the SIL
    run's firmware wrote ``sil_dac`` (steps, 8); ``ref``/``enable`` of OP_COMMAND, and
    ``integral``: integral action on (set with the command; off on a rig's fixed floor)."""

    name: str
    kind: str                  # "nominal", "fault" or "adversarial"
    ops: np.ndarray
    vm: np.ndarray
    v: np.ndarray
    sil_dac: np.ndarray
    ref: int = 0
    enable: int = 0
    replica: int = 0           # noise realisation of a nominal experiment (0 for a fault run)
    freq_Hz: float = 0.0       # stride frequency of the reference
    fault_end: int = 0         # a fault run: the tick after its fault window (0: no fault)
    #: per stepped tick the telemetry record the twin gives (steps, T) bytes, compared with
    #: the host replay's like sil_dac (an adversarial stream; None: not known)
    twin_tel: np.ndarray | None = None
    integral: bool = True

    def prefix(self, n: int) -> "Stream":
        """Its first ``n`` ticks (the same ticks: the state is carried from the start)."""
        keep = self.ops[:n]
        return dataclasses.replace(self, ops=keep, vm=self.vm[:n], v=self.v[:n],
                                   sil_dac=self.sil_dac[:int(np.count_nonzero(keep != OP_MISSED))],
                                   twin_tel=None if self.twin_tel is None
                                   else self.twin_tel[:int(np.count_nonzero(keep != OP_MISSED))])

    @property
    def steps(self) -> int:
        return int(np.count_nonzero(self.ops != OP_MISSED))

    def records(self) -> bytes:
        """OP_RESET, then one ``REC_BYTES`` record per tick (pil_main.c's format)."""
        n = len(self.ops)
        rec = np.zeros((n + 1, REC_BYTES), np.uint8)
        rec[0, 0] = OP_RESET
        rec[1:, 0] = self.ops
        rec[1:, 1] = self.ref
        rec[1:, 2] = self.enable
        rec[1:, 3] = 0 if self.integral else 1
        rec[1:, REC_VM:REC_V] = np.ascontiguousarray(self.vm, "<u2").view(np.uint8).reshape(n, -1)
        rec[1:, REC_V:REC_BYTES] = np.ascontiguousarray(self.v, "<u2").view(np.uint8).reshape(n, -1)
        return rec.tobytes()


def twin_output(core, ops: np.ndarray, vm: np.ndarray, v: np.ndarray, ref: int, enable: int,
                twin: CoreTwin | None = None, integral: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """DAC counts (steps, 8) and telemetry records (steps, T) bytes of the Python twin on a
    stream's records, as pil_main.c plays them from init: a missed tick is counted and
    reported before the next step, a command applies before its step."""
    twin = twin or CoreTwin(core, 1)
    twin.init()
    dac, tel, pending = [], [], 0
    for k, op in enumerate(ops):
        if op == OP_MISSED:
            pending += 1
            continue
        if op == OP_COMMAND:
            twin.integral(integral)
            twin.command(ref, bool(enable))
        if pending:
            twin.missed(pending)
            pending = 0
        dac.append(twin.step(vm[k][None].astype(np.int64), v[k][None].astype(np.int64))[0])
        tel.append(np.frombuffer(twin.telemetry().tobytes(), np.uint8))
    return np.array(dac, np.uint16).reshape(-1, N_CHANNELS), np.array(tel, np.uint8)


def twin_outputs(core, streams: list[tuple]) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`twin_output` of several streams, each given as ``(ops, vm, v, ref, enable,
    integral)``, side by side in one twin (one instance per stream, each from init): the
    j-th step of every stream is one batched step, with each stream's command and missed
    ticks applied to its own instance first, in :func:`twin_output`'s order. The same
    integers as one twin per stream, at the cost of the longest stream's steps: a twin
    step costs its per-call overhead, not its rows."""
    n = len(streams)
    if n == 0:
        return []
    plans = []
    for ops, vm, v, ref, enable, integral in streams:
        ops = np.asarray(ops)
        stepped = np.flatnonzero(ops != OP_MISSED)
        missed = np.cumsum(ops == OP_MISSED)[stepped]
        pending = np.diff(np.concatenate([[0], missed]))        # missed ticks before each step
        plans.append((stepped, pending, ops[stepped] == OP_COMMAND, np.asarray(vm), np.asarray(v),
                      ref, enable, integral))
    steps = max(len(pl[0]) for pl in plans)
    if steps == 0:      # nothing stepped: twin_output's empty arrays
        return [(np.zeros((0, N_CHANNELS), np.uint16), np.zeros(0, np.uint8)) for _ in plans]
    twin = CoreTwin(core, n)     # each instance from init
    dac = np.zeros((steps, n, N_CHANNELS), np.uint16)
    tel: list[np.ndarray] = []
    vm_j = np.zeros((n, N_CHANNELS), np.int64)
    v_j = np.zeros((n, N_CHANNELS), np.int64)
    for j in range(steps):
        by_pending: dict[int, list[int]] = {}
        for i, (stepped, pending, cmd, vm, v, ref, enable, integral) in enumerate(plans):
            if j >= len(stepped):
                continue        # past its end: its instance steps on, its outputs are not kept
            if cmd[j]:
                twin.integral(integral, which=[i])
                twin.command(ref, bool(enable), which=[i])
            if pending[j]:
                by_pending.setdefault(int(pending[j]), []).append(i)
            vm_j[i], v_j[i] = vm[stepped[j]], v[stepped[j]]
        for count, rows in by_pending.items():
            twin.missed(count, which=rows)
        dac[j] = twin.step(vm_j, v_j)
        tel.append(np.frombuffer(twin.telemetry().tobytes(), np.uint8).reshape(n, -1))
    tel_all = np.stack(tel)                                       # (steps, n, T)
    return [(dac[:len(pl[0]), i].copy(),
             tel_all[:len(pl[0]), i].copy() if len(pl[0]) else np.zeros(0, np.uint8))
            for i, pl in enumerate(plans)]
