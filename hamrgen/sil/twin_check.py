"""The Python twin checked against the compiled core on recorded streams, batched.

:func:`twin_check` steps every stream of a batch together as one batch of twin instances
(numpy's cost is per step, not per instance), a long stream in segments side by side, each
starting from the C's state before its first tick; :func:`parallel_twin_check` splits the
streams over processes. The whole robot's runs (``hamrgen.whole``) and the SIL stage's
experiments (``hamrgen.sil.validation``) are checked this way after their runs: their
closed loops ran on the compiled core, and the twin replays what it read.

A stream is ``(vm, v, fw_dac, telemetry, command)``: the ADC counts the core read, the DAC
counts and telemetry it wrote, and ``command`` None (the core disabled) or ``(ref,
enable)`` or ``(ref, enable, integral)`` (``<prefix>_ctrl_integral`` first, as the runs
set it).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from hamrgen.codegen.render import Core
from hamrgen.codegen.telemetry import TELEMETRY_DTYPE
from hamrgen.codegen.twin import CoreTwin
from hamrgen.robot.shape import N_CHANNELS
from hamrgen.sil.host import HostCore, as_records
from hamrgen.sil.snapshot import CoreState, differing


def _command(target, command, which: list[int]) -> None:
    """Set ``command`` on instances ``which`` of a twin or host core, as the run did."""
    if command is None:
        return
    if len(command) > 2:
        target.integral(bool(command[2]), which=which)
    target.command(command[0], command[1], which=which)


#: the twin check's segment of a longer stream (0.25 s at 2.5 kHz), when the C's state can be
#: read: the check's cost is per step (numpy's per-operation overhead) and per instance, so
#: shorter segments side by side cost less (figures: parallel_twin_check)
SEGMENT_TICKS = 625


def twin_check(core: Core, streams: list[tuple], lib: Path | None = None,
               segment_ticks: int = SEGMENT_TICKS) -> list[tuple[int, str | None]]:
    """Ticks where the Python twin's DAC counts or telemetry differ from the C core's,
    with the first named, for each of ``streams`` = [(vm, v, fw_dac, telemetry, command)]
    (command: as in the module docstring). All streams step together as one batch of twin
    instances (numpy's cost is per step, not per instance); a shorter stream's padding
    ticks are not compared.

    ``lib``: the compiled core the streams came from. A stream longer than
    ``segment_ticks`` is then checked in segments of that length, side by side in the
    batch: each starts from the C's state before its first tick (the library replays the
    stream) and must end on the C's state before the next one's (:mod:`hamrgen.sil.snapshot`;
    a differing state counts as a mismatched tick there). That is the continuous check,
    at the cost of one segment's steps."""
    B = len(streams)
    if B == 0:
        return []
    lens = [len(st[0]) for st in streams]
    segs = [(i, 0, n) for i, n in enumerate(lens)]
    cstate = host = None
    if lib is not None and max(lens) > segment_ticks:
        segs = [(i, a, min(a + segment_ticks, n)) for i, n in enumerate(lens)
                for a in range(0, n, segment_ticks)]
        host = HostCore(lib, B)
        cstate = CoreState(core, host, Path(lib).parent / f"{host.prefix}_ctrl.h")
    S = len(segs)
    twin = CoreTwin(core, S)
    for j, (i, a, _) in enumerate(segs):
        if a == 0:
            _command(twin, streams[i][4], [j])
    if cstate is not None:
        bounds = sorted({(i, a) for i, a, _ in segs if a > 0})
        images = {ik: k for k, ik in enumerate(bounds)}    # (stream, tick) -> its C image
        c_img = cstate.decode(_c_images(host, streams, bounds))
        loaded = np.array([j for j, (_, a, _) in enumerate(segs) if a > 0])
        cstate.set_twin(twin, loaded, {k: v[[images[(segs[j][0], segs[j][1])] for j in loaded]]
                                       for k, v in c_img.items()})
    n = max(b - a for _, a, b in segs)
    vm, v, fw = (np.zeros((n, S, N_CHANNELS), np.int32) for _ in range(3))
    recs = np.zeros((n, S), TELEMETRY_DTYPE)
    valid = np.zeros((n, S), bool)
    for j, (i, a, b) in enumerate(segs):
        a_vm, a_v, a_fw, a_tel, _ = streams[i]
        k = b - a
        vm[:k, j], v[:k, j], fw[:k, j] = a_vm[a:b], a_v[a:b], a_fw[a:b]
        recs[:k, j], valid[:k, j] = as_records(a_tel[a:b]), True
    # the segments that end where another starts: their state is compared after their last tick
    ends: dict[int, list[int]] = {}
    for j, (i, a, b) in enumerate(segs):
        if b < lens[i] and cstate is not None:
            ends.setdefault(b - a, []).append(j)
    bad = np.zeros(S, int)
    first: list[tuple[int, str] | None] = [None] * S
    unnamed = np.ones(S, bool)
    for k in range(n):
        d = twin.step(vm[k], v[k])
        now = (np.any(d != fw[k], axis=1) | (twin.telemetry() != recs[k])) & valid[k]
        bad += now
        for j in np.flatnonzero(now & unnamed):
            unnamed[j] = False
            first[j] = (segs[j][1] + k, f"tick {segs[j][1] + k}: DAC {fw[k, j].tolist()} (C) vs "
                                        f"{d[j].tolist()} (twin)")
        for j in ends.get(k + 1, ()):
            i, a, b = segs[j]
            diff = differing(cstate.of_twin(twin, np.array([j])), c_img, 0, images[(i, b)])
            if diff:
                bad[j] += 1
                if unnamed[j]:
                    unnamed[j] = False
                    first[j] = (b - 1, f"tick {b - 1}: the twin's state after it differs from the "
                                       f"C's ({', '.join(diff)})")
    out = []
    for i in range(B):
        mine = [j for j, seg in enumerate(segs) if seg[0] == i]
        named = sorted(first[j] for j in mine if first[j] is not None)
        out.append((int(sum(bad[j] for j in mine)), named[0][1] if named else None))
    return out


def _c_images(host: HostCore, streams: list[tuple], at: list[tuple[int, int]]) -> np.ndarray:
    """The compiled core's state (raw ``<prefix>_ctrl_t``) of stream i before its tick k, for
    each (i, k) of ``at``: instance i replays stream i (init, its command, its ADC counts)."""
    B = len(streams)
    for i, st in enumerate(streams):
        _command(host, st[4], [i])
    out = np.zeros((len(at), host.size), np.uint8)
    want: dict[int, list[tuple[int, int]]] = {}
    for q, (i, k) in enumerate(at):
        want.setdefault(k, []).append((q, i))
    last = max(want) if want else 0
    vm = np.zeros((last, B, N_CHANNELS), np.uint16)
    v = np.zeros((last, B, N_CHANNELS), np.uint16)
    for i, st in enumerate(streams):
        k = min(last, len(st[0]))
        vm[:k, i], v[:k, i] = st[0][:k], st[1][:k]
    mem = np.frombuffer(host.buf, np.uint8)[:B * host.size].reshape(B, host.size)
    for k in range(last + 1):
        for q, i in want.get(k, ()):
            out[q] = mem[i]
        if k < last:
            host.step(vm[k], v[k])
    return out


def parallel_twin_check(core, streams: list[tuple], lib: Path, workers: int,
                        segment_ticks: int = SEGMENT_TICKS) -> list[tuple[int, str | None]]:
    """:func:`twin_check` of ``streams`` split into ``workers`` batches of
    about equal ticks, one process each: the twin's per-tick loop holds the GIL, so threads
    would not use the second core. Results in ``streams``' order. Measured on 390k ticks of
    whole-robot runs (a 30 s trot and short runs): one batch 8.0 s; two processes 6.0 s
    with 2500-tick segments, 4.0 s with SEGMENT_TICKS = 625."""
    if workers <= 1 or len(streams) <= 1:
        return twin_check(core, streams, lib, segment_ticks)
    groups: list[list[int]] = [[] for _ in range(workers)]
    load = [0] * workers
    for i in sorted(range(len(streams)), key=lambda i: -len(streams[i][0])):
        g = load.index(min(load))          # the longest stream to the lightest batch
        groups[g].append(i)
        load[g] += len(streams[i][0])
    groups = [g for g in groups if g]
    out: list = [None] * len(streams)
    with ProcessPoolExecutor(max_workers=len(groups)) as pool:
        futs = [pool.submit(twin_check, core, [streams[i] for i in g], lib, segment_ticks) for g in groups]
        for g, fut in zip(groups, futs):
            for i, r in zip(g, fut.result()):
                out[i] = r
    return out
