"""The float loop of a rig experiment in the SIL's native lockstep.

:meth:`hamrgen.codegen.floatloop.FloatLoop.step` costs about half a millisecond a tick in
numpy and ctypes calls around its compiled statements (``hamrgen.codegen.floatnative``),
and the rig's plant as much again around its compiled tick: the tuning search, its drift
window and the long-run benchmarks spent most of their time there
(:func:`hamrgen.sil.experiments.run_experiments`). Here the loop's compiled tick stands
behind the firmware core's step interface (``hamrgen/codegen/float_segment.c``) and
``sil/lockstep.c`` steps the plant and the loop in C, as it does the fixed-point core.

Every value is a copy or the same double operation as the Python loop's, in its order, so
the runs are bit for bit those of ``FloatLoop.step`` with ``plant.step``
(tests/test_floatnative.py). What the Python loop would do differently is refused up front
(:func:`run_native` returns None and the caller steps in Python): an input the tick also
writes, a design whose DAC range exceeds the plant's, a loop without a native tick; and a
NaN command found on the way (the C cannot round it as numpy does).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from hamrgen.codegen.floatloop import FloatLoop
from hamrgen.sil.lockstep import Lockstep

class _Seg(ctypes.Structure):
    """``hamr_fseg_t`` of float_segment.c."""
    _fields_ = [("rows", ctypes.c_int32), ("legs", ctypes.c_int32),
                ("n_sig", ctypes.c_int32), ("n_free", ctypes.c_int32), ("n_out", ctypes.c_int32),
                ("n_carry", ctypes.c_int32), ("n_in", ctypes.c_int32), ("n_rec", ctypes.c_int32),
                ("first", ctypes.c_int32), ("k", ctypes.c_int32), ("bad", ctypes.c_int32),
                ("dac_max", ctypes.c_int32),
                ("vm_idx", ctypes.c_int32 * 2), ("v_idx", ctypes.c_int32 * 2),
                ("cmd_idx", ctypes.c_int32 * 2), ("dac_lsb_V", ctypes.c_double),
                ("free_idx", ctypes.c_void_p), ("out_idx", ctypes.c_void_p),
                ("carry_dst", ctypes.c_void_p), ("carry_src", ctypes.c_void_p),
                ("in_idx", ctypes.c_void_p), ("rec_idx", ctypes.c_void_p), ("sig", ctypes.c_void_p),
                ("x", ctypes.c_void_p), ("y", ctypes.c_void_p), ("p", ctypes.c_void_p),
                ("g", ctypes.c_void_p), ("inp", ctypes.c_void_p)]


class _Slot(ctypes.Structure):
    """``hamr_fslot_t``: one robot of the batch, as the lockstep sees a core instance."""
    _fields_ = [("seg", ctypes.c_void_p), ("robot", ctypes.c_int64)]


@dataclass(frozen=True)
class _Host:
    """What :class:`hamrgen.sil.lockstep.Lockstep` reads of a core (HostCore's names)."""
    n: int
    size: int
    tel_size: int
    step_address: int
    telemetry_address: int
    buffer_address: int


@dataclass(frozen=True)
class NativeRun:
    """Per tick k (T ticks) of :func:`run_native`: the true deflections at t_k, the DAC
    counts the loop answered (T, B, 8), and ``records[name]`` (T, B, legs) after its tick."""
    q_m: np.ndarray
    dac: np.ndarray
    records: dict[str, np.ndarray]


#: ticks per native call: the varying inputs of a chunk are one array
CHUNK_TICKS = 512


class NaNCommand(RuntimeError):
    """A tick's command was NaN: numpy's rounding of it cannot be reproduced in C, so the
    experiment is to run again in Python (the plant and the loop have moved on)."""


def run_native(loop: FloatLoop, plant, n_ticks: int, v_names: list[str], varying,
               constant: dict[str, np.ndarray], gain: np.ndarray | None,
               record: tuple[str, ...]) -> NativeRun | None:
    """Run ``loop`` (reset, or carried on) on ``plant`` (at its current ADC sample) for
    ``n_ticks``. ``varying(k0, k1)`` gives the inputs ``v_names`` that change per tick,
    name -> (k1 - k0, B, legs), called once per chunk, in order; ``constant`` the others,
    name -> (B, legs) (the ADC counts are the plant's); ``gain`` (B,) the feedback terms'
    factor (None: 1); ``record``: the signals to return per tick. None where the Python
    loop must run instead (module docstring), refused before the first tick: the plant and
    the loop are as they were. :class:`NaNCommand` after a NaN command: they are not."""
    tick = loop.native
    if tick is None:
        return None
    B, legs = loop.batch, loop.native.n_legs
    rows = B * legs
    e = plant.native_interface().electronics
    if np.any(loop.dac_max > np.asarray(e.dac_max)):
        return None
    inputs = {*v_names, *constant, "vm_raw0", "vm_raw1", "v_raw0", "v_raw1"}
    written = set(tick.outputs) | {state for state, _ in loop.carried}
    if inputs & written:
        return None
    known = set(loop.sig) | inputs
    if any(n not in known and n not in tick.optional for n in tick.free):
        return None     # the Python loop names the missing signal
    names = list(dict.fromkeys([*tick.free, *tick.outputs, *(n for pair in loop.carried for n in pair),
                                *loop.outputs, *inputs, *record, *loop.sig]))
    at = {n: i for i, n in enumerate(names)}
    sig = np.zeros((rows, len(names)))
    for n, val in {**loop.sig, **constant}.items():
        sig[:, at[n]] = np.broadcast_to(np.asarray(val, float), (B, legs)).reshape(rows)
    idx = lambda ns: np.ascontiguousarray([at[n] for n in ns], np.int32)  # noqa: E731
    keep = {"free": idx(tick.free), "out": idx(tick.outputs),
            "cdst": idx([s for s, _ in loop.carried]), "csrc": idx([s for _, s in loop.carried]),
            "in": idx(v_names), "rec": idx(record), "sig": sig,
            "x": np.empty((rows, len(tick.free))), "y": np.empty((rows, len(tick.outputs))),
            "g": np.ascontiguousarray(np.ones(B) if gain is None else
                                      np.broadcast_to(np.asarray(gain, float), (B,)))}
    addr = lambda a: a.ctypes.data  # noqa: E731
    seg = _Seg(rows, legs, len(names), len(tick.free), len(tick.outputs), len(loop.carried),
               len(v_names), len(record), int(loop._first), 0, 0, int(loop.dac_max),
               (ctypes.c_int32 * 2)(at["vm_raw0"], at["vm_raw1"]),
               (ctypes.c_int32 * 2)(at["v_raw0"], at["v_raw1"]),
               (ctypes.c_int32 * 2)(*[at[o] for o in loop.outputs]), float(loop.dac_lsb_V),
               addr(keep["free"]), addr(keep["out"]), addr(keep["cdst"]), addr(keep["csrc"]),
               addr(keep["in"]), addr(keep["rec"]), addr(sig), addr(keep["x"]), addr(keep["y"]),
               tick._p_addr, addr(keep["g"]), 0)
    slots = (_Slot * B)(*[_Slot(ctypes.addressof(seg), b) for b in range(B)])
    lib = tick.lib
    host = _Host(B, ctypes.sizeof(_Slot), 8 * legs * max(len(record), 1),
                 ctypes.cast(lib.hamr_fseg_step, ctypes.c_void_p).value,
                 ctypes.cast(lib.hamr_fseg_tel, ctypes.c_void_p).value, ctypes.addressof(slots))
    step = Lockstep(plant, host)
    q = np.empty((n_ticks, B, 2 * legs))
    dac = np.empty((n_ticks, B, 2 * legs), np.int32)
    recs = np.empty((n_ticks, B, legs, max(len(record), 1)))
    for k0 in range(0, n_ticks, CHUNK_TICKS):
        k1 = min(k0 + CHUNK_TICKS, n_ticks)
        chunk = varying(k0, k1)
        inp = np.ascontiguousarray(np.stack([np.broadcast_to(chunk[n], (k1 - k0, B, legs))
                                             for n in v_names], axis=-1).reshape(k1 - k0, rows, -1)
                                   if v_names else np.zeros((k1 - k0, rows, 0)))
        seg.inp, seg.k = inp.ctypes.data, 0
        out = step.run(k1 - k0)
        if seg.bad:
            raise NaNCommand(f"a NaN command in ticks {k0}-{k1 - 1}")
        q[k0:k1], dac[k0:k1] = out.q_m, out.fw_dac
        recs[k0:k1] = out.telemetry.view(np.float64).reshape(k1 - k0, B, legs, -1)
    loop._first = False
    for n in names:
        if n in loop.sig or n in tick.outputs or n in inputs:
            loop.sig[n] = sig[:, at[n]].reshape(B, legs).copy()
    return NativeRun(q, dac, {n: recs[..., j] for j, n in enumerate(record)})


__all__ = ["CHUNK_TICKS", "NaNCommand", "NativeRun", "run_native"]
