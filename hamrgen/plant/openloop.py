"""A rig session's plant under a prescribed drive, stepped in native code.

``record_drive`` (the simulated rig sessions the identification reads, and the sine fits
of its report) stepped :class:`hamrgen.plant.rig.RobotPlant` from Python tick by tick,
about 0.3 ms a tick around the compiled plant. :func:`run_open_loop` runs the same ticks
in ``openloop.c``: the DAC count to the amplifier's command and the ADC sampling are
``exchange.h``'s (the rules of ``plant/electronics.py``, shared with the native closed
loops: ``hamrgen/sil/lockstep.c``, ``hamrgen/whole/lockstep.c``), the noise is drawn as
``n`` calls of ``RobotPlant.step`` draw it, so the records are the Python loop's bit for bit
(tests/test_simulation.py).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from hamrgen.plant.compiled import load_cached
from hamrgen.robot.shape import N_CHANNELS, N_LEGS

#: the per-tick DAC/ADC exchange every native loop shares (openloop.c here, the SIL's
#: sil/lockstep.c and the whole robot's whole/lockstep.c)
EXCHANGE_H = Path(__file__).with_name("exchange.h")


def kernel_source(kernel: Path, defines: str) -> str:
    """A native loop's C: ``defines`` (its shape's #defines), then ``kernel`` with its
    ``#include "exchange.h"`` replaced by that file's text (so that the compiled kernel's
    cache key covers it)."""
    text = kernel.read_text()
    include = '#include "exchange.h"'
    if text.count(include) != 1:
        raise ValueError(f"{kernel} must include exchange.h once")
    return defines + text.replace(include, EXCHANGE_H.read_text(), 1)


def adc_noise(rng: np.random.Generator | None, n_ticks: int, batch: int) -> np.ndarray | None:
    """The standard normals of ``n_ticks`` ADC samples (n_ticks, 2 (V^m, V), batch,
    N_CHANNELS): the same draws, in the same order, as ``n_ticks`` calls of the plant's
    ``step`` (None without noise)."""
    return None if rng is None else rng.standard_normal((n_ticks, 2, batch, N_CHANNELS))


def electronics_arrays(e, batch: int) -> dict[str, np.ndarray]:
    """A batch's electronics as the native loops read them, contiguous: per robot the DAC
    and ADC steps, the amplifier's range and the counts' maxima, per channel the offsets
    and noise (``exchange.h``'s arguments)."""
    per_robot = lambda a, t: np.ascontiguousarray(np.asarray(a).reshape(batch), t)  # noqa: E731
    per_ch = lambda a: np.ascontiguousarray(np.broadcast_to(a, (batch, N_CHANNELS)), np.float64)  # noqa: E731
    return dict(dac_lsb=per_robot(e.dac_lsb_V, np.float64), vmin=per_robot(e.v_min_V, np.float64),
                vmax=per_robot(e.v_max_V, np.float64), adc_lsb=per_robot(e.adc_lsb_V, np.float64),
                dac_max=per_robot(e.dac_max, np.int32), adc_max=per_robot(e.adc_max, np.int32),
                ovm=per_ch(e.offset_vm_V), ov=per_ch(e.offset_v_V), nvm=per_ch(e.noise_vm_V),
                nv=per_ch(e.noise_v_V))


_d = ctypes.POINTER(ctypes.c_double)
_i32 = ctypes.POINTER(ctypes.c_int32)
_u16 = ctypes.POINTER(ctypes.c_uint16)


class _Spec(ctypes.Structure):
    """``ol_spec_t`` of openloop.c."""
    _fields_ = [("n_robots", ctypes.c_int32), ("n_states", ctypes.c_int32),
                ("col_vm", ctypes.c_int32 * 2), ("col_v", ctypes.c_int32 * 2),
                ("dac_lsb_V", _d), ("v_min_V", _d), ("v_max_V", _d), ("adc_lsb_V", _d),
                ("adc_max", _i32), ("offset_vm_V", _d), ("offset_v_V", _d),
                ("noise_vm_V", _d), ("noise_v_V", _d)]


def load_rig_kernel(c_file: Path, stem: str, what: str) -> ctypes.CDLL:
    """A rig loop's C (``c_file`` with the rig's shape and ``exchange.h``), compiled once and
    cached (this module's ``openloop.c``, the SIL's ``sil/lockstep.c``)."""
    src = kernel_source(c_file, f"#define N_CH {N_CHANNELS}\n#define N_LEGS {N_LEGS}\n")
    return load_cached(src, stem, what, libs=("-lm",))


@lru_cache(maxsize=1)
def _kernel() -> ctypes.CDLL:
    lib = load_rig_kernel(Path(__file__).with_name("openloop.c"), "plant_openloop",
                          "the open-loop rig session")
    lib.ol_run.restype = ctypes.c_int
    return lib


@dataclass(frozen=True)
class OpenLoopRun:
    """Per tick k: the ADC sample of t_k (T, B, 8, uint16) and the plant's state at t_k (T,
    B * legs, n_states), as ``RobotPlant.last_sample`` and its state read before ``step``."""
    vm_counts: np.ndarray
    v_counts: np.ndarray
    x: np.ndarray


def _ptr(a: np.ndarray, ctype):
    return a.ctypes.data_as(ctypes.POINTER(ctype))


def run_open_loop(plant, dac_counts: np.ndarray) -> OpenLoopRun:
    """Step ``plant`` (a RobotPlant at its current sample) through ``dac_counts`` (T, B, 8)
    as T calls of its ``step`` would, in C; the plant is left where they would leave it."""
    ni = plant.native_interface()
    e = ni.electronics
    B = plant.batch
    dac = np.asarray(dac_counts)
    if dac.ndim != 3 or dac.shape[1:] != (B, N_CHANNELS):
        raise ValueError(f"dac_counts must have shape (T, {B}, {N_CHANNELS}), got {dac.shape}")
    e.dac_to_volts(dac)     # its checks: integer counts within the DAC's range
    dac = np.ascontiguousarray(dac, np.uint16)
    n = dac.shape[0]
    keep = electronics_arrays(e, B)
    spec = _Spec(B, ni.n_states, (ctypes.c_int32 * 2)(*ni.col_vm), (ctypes.c_int32 * 2)(*ni.col_v),
                 _ptr(keep["dac_lsb"], ctypes.c_double), _ptr(keep["vmin"], ctypes.c_double),
                 _ptr(keep["vmax"], ctypes.c_double), _ptr(keep["adc_lsb"], ctypes.c_double),
                 _ptr(keep["adc_max"], ctypes.c_int32), _ptr(keep["ovm"], ctypes.c_double),
                 _ptr(keep["ov"], ctypes.c_double), _ptr(keep["nvm"], ctypes.c_double),
                 _ptr(keep["nv"], ctypes.c_double))
    noise = adc_noise(ni.rng, n, B)
    last = plant.last_sample
    vm = np.ascontiguousarray(last.vm_counts, np.uint16)
    v = np.ascontiguousarray(last.v_counts, np.uint16)
    rec_vm = np.empty((n, B, N_CHANNELS), np.uint16)
    rec_v = np.empty((n, B, N_CHANNELS), np.uint16)
    xs = np.empty((n, B * N_LEGS, ni.n_states))
    ubuf = np.empty((B * N_LEGS, 2))
    rc = _kernel().ol_run(
        ctypes.byref(spec), ctypes.c_void_p(ni.tick_address), ctypes.c_int32(n),
        _ptr(ni.x, ctypes.c_double), _ptr(ni.x_scratch, ctypes.c_double),
        _ptr(ni.params, ctypes.c_double), None if noise is None else _ptr(noise, ctypes.c_double),
        _ptr(dac, ctypes.c_uint16), _ptr(vm, ctypes.c_uint16), _ptr(v, ctypes.c_uint16),
        _ptr(rec_vm, ctypes.c_uint16), _ptr(rec_v, ctypes.c_uint16), _ptr(xs, ctypes.c_double),
        _ptr(ubuf, ctypes.c_double))
    if rc:
        raise RuntimeError("plant tick evaluation failed in the open-loop session")
    plant.advance_native(n, vm, v)
    return OpenLoopRun(rec_vm, rec_v, xs)


__all__ = ["EXCHANGE_H", "OpenLoopRun", "adc_noise", "electronics_arrays", "kernel_source",
           "load_rig_kernel", "run_open_loop"]
