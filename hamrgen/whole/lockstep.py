"""Whole-robot software-in-the-loop: the compiled firmware core in charge of the running robot.

:class:`WholeLockstep` closes the loop between a :class:`hamrgen.plant.whole_robot.WholeRobotPlant`
(MuJoCo body + four transmissions) and a compiled core (:class:`hamrgen.sil.host.HostCore`
with one instance) over the firmware's interface, raw ADC counts in and DAC counts out, with
the rig lockstep's timing (``sil/lockstep.py``): per tick k the firmware reads the ADC sample
of t_k, answers 8 DAC counts (or an override's, for open-loop drives), the plant integrates
[t_k, t_k+1) and the ADCs sample its state at t_k+1.

Two paths give the same records bit for bit (tested): the native one (``whole_lockstep.c``:
one C call per segment, the plant's tick and record and the core's step through function
pointers) and the Python reference (``plant.step`` and ``core.step`` tick by tick).

A run stops with :class:`hamrgen.plant.whole_robot.UnstableError`, naming the time and the
cause, when the plant goes unstable (NaN, chassis through the floor: the plant's checks) or a
transmission stays past its hard stop for more than ``hard_stop_s``.
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from hamrgen.plant.compiled import load_cached
from hamrgen.plant.whole_robot import (RECORD_DEFINES, RECORD_LAYOUT, RECORD_QPOS, TICK_EVAL_FAILED,
                                       UnstableError, WholeRobotPlant)
from hamrgen.sil.host import HostCore
from hamrgen.plant.openloop import adc_noise, kernel_source
from hamrgen.robot.shape import N_CHANNELS

#: a transmission past its hard stop (|q| > stop) for longer than this fails the run
HARD_STOP_S = 0.010
WL_OK, WL_RECORD_FAILED, WL_DAC_RANGE, WL_TELEMETRY, WL_HARD_STOP, WL_PLANT = 0, 1, 2, 3, 4, 10

_d8 = ctypes.c_double * N_CHANNELS


class _Spec(ctypes.Structure):
    """``wl_spec_t`` of whole_lockstep.c."""
    _fields_ = [("tick", ctypes.c_void_p), ("record", ctypes.c_void_p), ("plant", ctypes.c_void_p),
                ("step", ctypes.c_void_p), ("telemetry", ctypes.c_void_p), ("core", ctypes.c_void_p),
                ("record_size", ctypes.c_int32), ("tel_size", ctypes.c_uint32),
                ("dac_lsb_V", ctypes.c_double), ("v_min_V", ctypes.c_double),
                ("v_max_V", ctypes.c_double), ("adc_lsb_V", ctypes.c_double),
                ("dac_max", ctypes.c_int32), ("adc_max", ctypes.c_int32),
                ("offset_vm_V", _d8), ("offset_v_V", _d8), ("noise_vm_V", _d8), ("noise_v_V", _d8),
                ("stop_m", _d8), ("stop_ticks", ctypes.c_int32), ("timers", ctypes.c_void_p)]


@lru_cache(maxsize=1)
def _kernel() -> ctypes.CDLL:
    src = kernel_source(Path(__file__).with_name("lockstep.c"),
                        f"#define N_CH {N_CHANNELS}\n" + RECORD_DEFINES)
    lib = load_cached(src, "sil_whole_lockstep", "the whole-robot SIL loop", libs=("-lm",))
    lib.wl_run.restype = ctypes.c_int
    lib.wl_run.argtypes = [ctypes.c_void_p, ctypes.c_int32] + [ctypes.c_void_p] * 13
    return lib


@dataclass(frozen=True)
class WholeSegment:
    """Per-tick records of one segment, T ticks. Every row is at t_k, before tick k's
    integration: what the firmware read and the state it was read from."""

    t_s: np.ndarray                 # (T,) time of t_k since the plant's reset
    vm_counts: np.ndarray           # (T, 8) uint16 what the firmware read
    v_counts: np.ndarray            # (T, 8) uint16
    fw_dac: np.ndarray              # (T, 8) uint16 the firmware's answer
    dac: np.ndarray                 # (T, 8) uint16 what drove the plant (override or firmware)
    telemetry: np.ndarray           # (T, tel_size) uint8 raw <prefix>_telemetry_t after the tick
    q_m: np.ndarray                 # (T, 8) actuator deflections
    qdot_m_per_s: np.ndarray        # (T, 8)
    vm_V: np.ndarray                # (T, 8) sensed (motional) voltage
    v_V: np.ndarray                 # (T, 8) actuator voltage
    i_m_A: np.ndarray               # (T, 8) motional current
    leg_xz_m: np.ndarray            # (T, 4, 2) leg-tip l^x, l^z (hip frame, from rest)
    body_pos_m: np.ndarray          # (T, 3) chassis origin, world
    body_quat: np.ndarray           # (T, 4) chassis orientation, w x y z
    body_vel_m_per_s: np.ndarray    # (T, 3) chassis origin velocity, world
    body_omega_rad_per_s: np.ndarray  # (T, 3) chassis angular velocity, body frame
    feet_world_m: np.ndarray        # (T, 4, 3) foot centres, world
    feet_vel_world_m_per_s: np.ndarray  # (T, 4, 3) foot centre velocities, world
    contact_force_world_N: np.ndarray   # (T, 4, 3) ground force on each foot over the last substep
    in_contact: np.ndarray          # (T, 4) bool
    qpos: np.ndarray                # (T, nq) MuJoCo qpos (for replaying a video)


def _segment(t_s: np.ndarray, rec: np.ndarray, counts: dict[str, np.ndarray],
             tel: np.ndarray) -> WholeSegment:
    T = len(t_s)
    f = {name: rec[:, c:c + int(np.prod(shape))].reshape((T,) + shape)
         for name, (c, shape) in RECORD_LAYOUT.items()}
    f["in_contact"] = f["in_contact"] != 0.0
    return WholeSegment(t_s=t_s, vm_counts=counts["vm"], v_counts=counts["v"], fw_dac=counts["fw"],
                        dac=counts["dac"], telemetry=tel, qpos=rec[:, RECORD_QPOS:].copy(),
                        **{k: np.ascontiguousarray(v) for k, v in f.items()})


class WholeLockstep:
    """``plant`` driven by ``core`` (a HostCore with one instance).

    ``native=False`` runs the Python reference path (the same records, slower).
    ``hard_stop_s``: how long a transmission may stay past its hard stop (None: any time).
    ``profile``: accumulate where the native loop's time goes (:meth:`times_s`; this
    thread's CPU time, so that other processes on a shared core do not count).
    """

    def __init__(self, plant: WholeRobotPlant, core: HostCore, native: bool = True,
                 hard_stop_s: float | None = HARD_STOP_S, profile: bool = False):
        if core.n != 1:
            raise ValueError(f"the whole-robot SIL drives one robot: the core has {core.n} "
                             "instances, make it with HostCore(lib, 1)")
        self.plant, self.core, self.native = plant, core, native
        self._stop_ticks = (2 ** 31 - 1 if hard_stop_s is None
                            else int(round(hard_stop_s / plant.period_s)))
        self._stop_run = np.zeros(N_CHANNELS, np.int32)     # consecutive records past each stop
        self._tick_seen = plant.tick
        self._stop_m = plant.hard_stop_m
        self._names = list(plant.robot.channel_names)
        e = plant.electronics
        self._dac_max = int(e.dac_max.ravel()[0])
        self.profile = profile
        self._timers = np.zeros(4)          # firmware, plant tick, record, C loop (s)
        self._t_run_s = 0.0                 # CPU time inside run()
        if profile and native:
            plant.set_profiling(True)

    def reset_times(self) -> None:
        """Zero the profile counters (``profile=True``)."""
        self._timers[:] = 0.0
        self._t_run_s = 0.0
        if self.profile and self.native:
            self.plant.set_profiling(True)

    def times_s(self) -> dict[str, float]:
        """CPU time of the profiled native runs so far, s: ``mujoco`` and
        ``transmissions`` (inside the plant's substeps), ``plant_glue`` (the rest of the
        plant tick: coupling, checks), ``record`` (the per-tick truth record),
        ``firmware`` (core step and telemetry), ``loop`` (the rest of the C loop: DAC/ADC
        conversions, noise, hard-stop check), ``python`` (run() outside the C loop)."""
        fw, tick, rec, loop = (float(t) for t in self._timers)
        pt = self.plant.native_times_s()
        return {"mujoco": pt["mujoco"], "transmissions": pt["transmissions"],
                "plant_glue": tick - pt["mujoco"] - pt["transmissions"], "record": rec,
                "firmware": fw, "loop": loop - fw - tick - rec, "python": self._t_run_s - loop}

    def run(self, n_ticks: int, dac_override: np.ndarray | None = None) -> WholeSegment:
        """Run ``n_ticks`` from the plant's current state; a second call continues.

        ``dac_override`` (T, 8) integers: counts that drive the plant instead of the
        firmware's where >= 0 (open-loop drives; the firmware still runs and is recorded).
        """
        n_ticks = int(n_ticks)
        if n_ticks < 0:
            raise ValueError(f"n_ticks must be >= 0, got {n_ticks}")
        ov = None
        if dac_override is not None:
            ov = np.ascontiguousarray(dac_override, np.int32)
            if ov.shape != (n_ticks, N_CHANNELS):
                raise ValueError(f"dac_override must have shape {(n_ticks, N_CHANNELS)}, got {ov.shape}")
            if np.any(ov > self._dac_max):
                raise ValueError(f"dac_override counts must lie in [0, {self._dac_max}] "
                                 f"(or -1 for the firmware's), got up to {ov.max()}")
        t_start = time.thread_time()
        tick0 = self.plant.tick
        if tick0 != self._tick_seen:        # the plant was reset (or stepped elsewhere)
            self._stop_run[:] = 0
        t_s = (tick0 + np.arange(n_ticks)) * self.plant.period_s
        if self.native:
            rec, counts, tel = self._run_native(n_ticks, ov)
        else:
            rec, counts, tel = self._run_python(n_ticks, ov)
        self._tick_seen = self.plant.tick
        seg = _segment(t_s, rec, counts, tel)
        self._t_run_s += time.thread_time() - t_start
        return seg

    # -- failures --------------------------------------------------------------------------
    def _hard_stop_error(self, tick: int, channel: int) -> UnstableError:
        t = tick * self.plant.period_s
        return UnstableError(
            f"at t = {t:.4f} s the {self._names[channel]} transmission has been past its hard "
            f"stop (|q| > {self._stop_m[channel] * 1e6:.0f} um) for more than "
            f"{self._stop_ticks * self.plant.period_s * 1e3:.1f} ms; lower the drive amplitude "
            "(gait shape) or the controller gains")

    def _dac_error(self, channel: int, count: int) -> RuntimeError:
        return RuntimeError(f"the firmware wrote DAC count {count} on {self._names[channel]}, "
                            f"above the DAC range [0, {self._dac_max}]")

    # -- the Python reference --------------------------------------------------------------
    def _run_python(self, n_ticks: int, ov: np.ndarray | None):
        plant, core = self.plant, self.core
        rec = np.empty((n_ticks, RECORD_QPOS + plant.model.nq))
        counts = {k: np.empty((n_ticks, N_CHANNELS), np.uint16) for k in ("vm", "v", "fw", "dac")}
        tel = np.empty((n_ticks, core.tel_size), np.uint8)
        r = plant.record()
        for k in range(n_ticks):
            rec[k] = r
            s = plant.last_sample
            counts["vm"][k], counts["v"][k] = s.vm_counts[0], s.v_counts[0]
            fw = core.step(s.vm_counts, s.v_counts)[0]
            tel[k] = core.telemetry()[0]
            for i in np.flatnonzero(fw > self._dac_max):
                if ov is None or ov[k, i] < 0:
                    raise self._dac_error(int(i), int(fw[i]))
            dac = fw if ov is None else np.where(ov[k] >= 0, ov[k], fw)
            counts["fw"][k], counts["dac"][k] = fw, dac
            plant.step(dac.reshape(1, N_CHANNELS))           # raises the plant's UnstableError
            r = plant.record()
            past = np.abs(r[0:N_CHANNELS]) > self._stop_m
            self._stop_run = np.where(past, self._stop_run + 1, 0).astype(np.int32)
            over = np.flatnonzero(self._stop_run > self._stop_ticks)
            if over.size:
                raise self._hard_stop_error(plant.tick, int(over[0]))
        return rec, counts, tel

    # -- the native loop -------------------------------------------------------------------
    def _run_native(self, n_ticks: int, ov: np.ndarray | None):
        plant, core = self.plant, self.core
        ni = plant.native_interface()
        e = ni.electronics
        ch = lambda a: _d8(*np.broadcast_to(np.asarray(a, float), (1, N_CHANNELS))[0])  # noqa: E731
        spec = _Spec(ni.tick_address, ni.record_address, ni.context, core.step_address,
                     core.telemetry_address, core.buffer_address, ni.record_size, core.tel_size,
                     float(e.dac_lsb_V.ravel()[0]), float(e.v_min_V.ravel()[0]),
                     float(e.v_max_V.ravel()[0]), float(e.adc_lsb_V.ravel()[0]),
                     int(e.dac_max.ravel()[0]), int(e.adc_max.ravel()[0]),
                     ch(e.offset_vm_V), ch(e.offset_v_V), ch(e.noise_vm_V), ch(e.noise_v_V),
                     ch(self._stop_m), self._stop_ticks,
                     self._timers.ctypes.data if self.profile else None)
        noise = adc_noise(ni.rng, n_ticks, 1)
        last = plant.last_sample
        vm = np.ascontiguousarray(last.vm_counts[0], np.uint16)
        v = np.ascontiguousarray(last.v_counts[0], np.uint16)
        held = np.zeros(N_CHANNELS, np.uint16)
        rec = np.empty((n_ticks + 1, ni.record_size))
        counts = {k: np.empty((n_ticks, N_CHANNELS), np.uint16) for k in ("vm", "v", "fw", "dac")}
        tel = np.empty((n_ticks, core.tel_size), np.uint8)
        fail_tick, fail_ch = ctypes.c_int32(-1), ctypes.c_int32(-1)
        p = lambda a: None if a is None else a.ctypes.data  # noqa: E731
        rc = _kernel().wl_run(ctypes.byref(spec), n_ticks, p(noise), p(vm), p(v), p(held), p(ov),
                              p(self._stop_run), p(rec), p(counts["vm"]), p(counts["v"]),
                              p(counts["fw"]), p(counts["dac"]), p(tel), ctypes.byref(fail_tick),
                              ctypes.byref(fail_ch))
        k = fail_tick.value
        if rc == WL_OK:
            plant.advance_native(n_ticks, vm, v)
            return rec[:n_ticks], counts, tel
        # book the ticks the plant did integrate: the failing one included for plant
        # failures and the hard stop, as the Python path (plant.step) does
        done = k + 1 if (rc >= WL_PLANT or rc == WL_HARD_STOP) else k
        plant.advance_native(max(done, 0), None, None)
        if rc == WL_DAC_RANGE:
            raise self._dac_error(fail_ch.value, int(counts["fw"][k, fail_ch.value]))
        if rc == WL_HARD_STOP:
            raise self._hard_stop_error(plant.tick, fail_ch.value)
        if rc == WL_PLANT + TICK_EVAL_FAILED:
            raise RuntimeError(f"whole-robot native substep failed at t = {plant.time_s:.4f} s")
        if rc > WL_PLANT:
            raise plant.unstable_error(rc - WL_PLANT, plant.time_s, plant.native_fail_value())
        if rc == WL_TELEMETRY:
            raise RuntimeError("the firmware's telemetry snapshot failed with no tick running")
        raise RuntimeError(f"whole-robot record evaluation failed at t = {plant.time_s:.4f} s")


__all__ = ["WholeLockstep", "WholeSegment", "HARD_STOP_S"]
