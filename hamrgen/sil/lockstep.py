"""Native software-in-the-loop: a batch of plants and compiled firmware cores in lockstep.

:class:`Lockstep` closes the loop between a plant (anything with ``native_interface()``
and ``advance_native()``, today :class:`hamrgen.plant.rig.RobotPlant`) and a compiled core
(:class:`hamrgen.sil.host.HostCore`) in ``sil/lockstep.c``: one native call runs a
whole segment of ticks. The loop is the firmware's interface, raw ADC counts in and DAC
counts out; the conversions (``plant/exchange.h``, shared with the whole robot's loop and
the rig's open-loop sessions through :func:`hamrgen.plant.openloop.kernel_source`) are those
of ``plant/electronics.py``, so a native segment equals
stepping the plant from Python tick by tick (tested), only faster.

A segment may carry faults, all on the interface: ADC channels stuck at a count (a rail is
a stuck count of 0 or full scale), dropped ticks (the firmware is not run, the DAC holds),
a noise gain (a noise burst), and an open-loop DAC override (the experiments' sine drive).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from hamrgen.sil.host import HostCore
from hamrgen.plant.openloop import adc_noise, electronics_arrays, load_rig_kernel
from hamrgen.robot.shape import N_CHANNELS, N_LEGS


_d = ctypes.POINTER(ctypes.c_double)
_i32 = ctypes.POINTER(ctypes.c_int32)


class _Spec(ctypes.Structure):
    _fields_ = [("n_robots", ctypes.c_int32), ("n_states", ctypes.c_int32),
                ("col_vm", ctypes.c_int32 * 2), ("col_v", ctypes.c_int32 * 2),
                ("col_q", ctypes.c_int32 * 2), ("core_size", ctypes.c_uint32),
                ("tel_size", ctypes.c_uint32), ("dac_lsb_V", _d), ("v_min_V", _d),
                ("v_max_V", _d), ("adc_lsb_V", _d), ("dac_max", _i32), ("adc_max", _i32),
                ("offset_vm_V", _d), ("offset_v_V", _d), ("noise_vm_V", _d), ("noise_v_V", _d)]


class _Fns(ctypes.Structure):
    _fields_ = [("tick", ctypes.c_void_p), ("step", ctypes.c_void_p),
                ("telemetry", ctypes.c_void_p)]


@lru_cache(maxsize=1)
def _kernel() -> ctypes.CDLL:
    lib = load_rig_kernel(Path(__file__).with_name("lockstep.c"), "sil_lockstep", "the SIL loop")
    lib.sil_run.restype = ctypes.c_int
    return lib


@dataclass
class Segment:
    """Per-tick records of one segment, arrays (T, B, 8) unless noted."""

    vm_counts: np.ndarray    # what the firmware read (after stuck-channel faults)
    v_counts: np.ndarray
    fw_dac: np.ndarray       # the firmware's output (held value on dropped ticks)
    dac: np.ndarray          # what drove the plant (override or firmware)
    q_m: np.ndarray          # true deflections at t_k
    telemetry: np.ndarray    # (T, B, tel_size) raw <prefix>_telemetry_t after the tick
    dropped: bool


def _ptr(a: np.ndarray, ctype):
    return a.ctypes.data_as(ctypes.POINTER(ctype))


class Lockstep:
    """``plant`` (batch B) driven by ``core`` (HostCore with B instances)."""

    def __init__(self, plant, core: HostCore):
        if core.n != plant.batch:
            raise ValueError(f"core has {core.n} instances, plant batch is {plant.batch}")
        self.plant, self.core = plant, core
        self._lib = _kernel()
        self._dac_held = np.array(np.broadcast_to(plant.rest_dac(), (plant.batch, N_CHANNELS)),
                                  np.uint16)

    def run(self, n_ticks: int, dac_override: np.ndarray | None = None,
            stuck_vm: np.ndarray | None = None, stuck_v: np.ndarray | None = None,
            drop: bool = False, noise_gain: float | np.ndarray = 1.0) -> Segment:
        """Run ``n_ticks`` from the plant's current ADC sample.

        ``dac_override`` (T, B, 8): counts that drive the plant instead of the firmware's
        (-1: the firmware's); ``stuck_vm``/``stuck_v`` (B, 8): counts the firmware reads
        instead of the live sample (-1: live); ``drop``: the firmware is not stepped, the
        DAC holds its last output; ``noise_gain`` (scalar or (B, 8)) scales the ADC noise.
        """
        plant, core = self.plant, self.core
        ni = plant.native_interface()
        e = ni.electronics
        B = plant.batch
        keep = electronics_arrays(e, B)
        spec = _Spec(B, ni.n_states, (ctypes.c_int32 * 2)(*ni.col_vm), (ctypes.c_int32 * 2)(*ni.col_v),
                     (ctypes.c_int32 * 2)(*ni.col_q), core.size, core.tel_size,
                     _ptr(keep["dac_lsb"], ctypes.c_double), _ptr(keep["vmin"], ctypes.c_double),
                     _ptr(keep["vmax"], ctypes.c_double), _ptr(keep["adc_lsb"], ctypes.c_double),
                     _ptr(keep["dac_max"], ctypes.c_int32), _ptr(keep["adc_max"], ctypes.c_int32),
                     _ptr(keep["ovm"], ctypes.c_double), _ptr(keep["ov"], ctypes.c_double),
                     _ptr(keep["nvm"], ctypes.c_double), _ptr(keep["nv"], ctypes.c_double))
        fns = _Fns(ni.tick_address, core.step_address, core.telemetry_address)
        noise = adc_noise(ni.rng, n_ticks, B)
        if noise is not None:
            g = np.asarray(noise_gain, float)
            if g.ndim or g != 1.0:
                noise *= np.broadcast_to(g, (B, N_CHANNELS))
        last = plant.last_sample
        vm = np.ascontiguousarray(last.vm_counts, np.uint16)
        v = np.ascontiguousarray(last.v_counts, np.uint16)
        rec = {k: np.empty((n_ticks, B, N_CHANNELS), np.uint16) for k in ("vm", "v", "fw", "dac")}
        q = np.empty((n_ticks, B, N_CHANNELS))
        tel = np.empty((n_ticks, B, core.tel_size), np.uint8)
        ubuf = np.empty((B * N_LEGS, 2))
        ov = None if dac_override is None else np.ascontiguousarray(dac_override, np.int32)
        if ov is not None and ov.shape != (n_ticks, B, N_CHANNELS):
            raise ValueError(f"dac_override must have shape {(n_ticks, B, N_CHANNELS)}, got {ov.shape}")
        st = [None if a is None else np.ascontiguousarray(np.broadcast_to(a, (B, N_CHANNELS)), np.int32)
              for a in (stuck_vm, stuck_v)]
        opt = lambda a, t: None if a is None else _ptr(a, t)  # noqa: E731
        rc = self._lib.sil_run(
            ctypes.byref(spec), ctypes.byref(fns), ctypes.c_int32(n_ticks),
            _ptr(ni.x, ctypes.c_double), _ptr(ni.x_scratch, ctypes.c_double),
            _ptr(ni.params, ctypes.c_double), opt(noise, ctypes.c_double),
            ctypes.c_void_p(core.buffer_address), _ptr(vm, ctypes.c_uint16), _ptr(v, ctypes.c_uint16),
            _ptr(self._dac_held, ctypes.c_uint16), opt(ov, ctypes.c_int32),
            opt(st[0], ctypes.c_int32), opt(st[1], ctypes.c_int32), ctypes.c_int32(int(drop)),
            _ptr(rec["vm"], ctypes.c_uint16), _ptr(rec["v"], ctypes.c_uint16),
            _ptr(rec["fw"], ctypes.c_uint16), _ptr(rec["dac"], ctypes.c_uint16),
            _ptr(q, ctypes.c_double), _ptr(tel, ctypes.c_uint8), _ptr(ubuf, ctypes.c_double))
        if rc == 1:
            raise RuntimeError("plant tick evaluation failed in the SIL loop")
        if rc == 2:
            raise RuntimeError("the firmware wrote a DAC count above the DAC range")
        if rc == 3:
            raise RuntimeError("the firmware's telemetry snapshot failed with no tick running")
        plant.advance_native(n_ticks, vm, v)
        return Segment(rec["vm"], rec["v"], rec["fw"], rec["dac"], q, tel, drop)
