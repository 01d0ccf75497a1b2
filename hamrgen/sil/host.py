"""Build the generated core for the host and call it through ctypes."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np


N_CH = 8


class HostCore:
    """ctypes binding of a compiled core; ``n`` independent instances stepped in lockstep."""

    def __init__(self, lib_path: Path, n: int = 1):
        self.lib = ctypes.CDLL(str(lib_path))
        self.n = n
        self.lib.hamr_ctrl_sizeof.restype = ctypes.c_uint32
        self.lib.hamr_telemetry_sizeof.restype = ctypes.c_uint32
        self.size = int(self.lib.hamr_ctrl_sizeof())
        # uint64 elements keep every instance 8-byte aligned (the struct holds int64)
        self.buf = (ctypes.c_uint64 * ((self.size * n + 7) // 8))()
        self.tel_size = int(self.lib.hamr_telemetry_sizeof())
        u16 = np.ctypeslib.ndpointer(dtype=np.uint16, flags="C_CONTIGUOUS")
        self.lib.hamr_ctrl_step_batch.argtypes = [ctypes.c_uint32, ctypes.c_void_p, u16, u16, u16]
        self.lib.hamr_ctrl_command.argtypes = [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint8]
        self.lib.hamr_ctrl_command.restype = ctypes.c_int
        self.lib.hamr_ctrl_telemetry.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        self.lib.hamr_ctrl_init.argtypes = [ctypes.c_void_p]
        self.lib.hamr_ctrl_missed.argtypes = [ctypes.c_void_p, ctypes.c_uint32]
        if self.size % 8:
            raise RuntimeError("hamr_ctrl_t size is not a multiple of 8")
        self.init()

    def ptr(self, i: int) -> int:
        return ctypes.addressof(self.buf) + i * self.size

    def init(self) -> None:
        for i in range(self.n):
            self.lib.hamr_ctrl_init(ctypes.c_void_p(self.ptr(i)))

    def command(self, ref: int, enable: bool, which=None) -> int:
        """``hamr_ctrl_command`` on the instances ``which`` (indices; default all)."""
        rc = 0
        for i in (range(self.n) if which is None else np.atleast_1d(which)):
            rc = self.lib.hamr_ctrl_command(ctypes.c_void_p(self.ptr(int(i))), ref, int(enable))
        return rc

    def missed(self, n_ticks: int, which=None) -> None:
        """``hamr_ctrl_missed`` on the instances ``which`` (default all)."""
        for i in (range(self.n) if which is None else np.atleast_1d(which)):
            self.lib.hamr_ctrl_missed(ctypes.c_void_p(self.ptr(int(i))), n_ticks)

    @property
    def step_address(self) -> int:
        """Address of ``hamr_ctrl_step_batch`` (for native loops, sil/lockstep.c)."""
        return ctypes.cast(self.lib.hamr_ctrl_step_batch, ctypes.c_void_p).value

    @property
    def telemetry_address(self) -> int:
        return ctypes.cast(self.lib.hamr_ctrl_telemetry, ctypes.c_void_p).value

    @property
    def buffer_address(self) -> int:
        return ctypes.addressof(self.buf)

    def step(self, vm: np.ndarray, v: np.ndarray) -> np.ndarray:
        vm16 = np.ascontiguousarray(vm, dtype=np.uint16)
        v16 = np.ascontiguousarray(v, dtype=np.uint16)
        dac = np.empty((self.n, N_CH), np.uint16)
        self.lib.hamr_ctrl_step_batch(self.n, ctypes.c_void_p(ctypes.addressof(self.buf)), vm16, v16, dac)
        return dac.astype(np.int32)

    def telemetry(self) -> np.ndarray:
        """Raw ``hamr_telemetry_t`` of every instance, (n, tel_size) bytes."""
        out = np.empty((self.n, self.tel_size), np.uint8)
        tel = (ctypes.c_uint8 * self.tel_size)()
        for i in range(self.n):
            self.lib.hamr_ctrl_telemetry(ctypes.c_void_p(self.ptr(i)), tel)
            out[i] = np.frombuffer(bytes(tel), np.uint8)
        return out

    def x_hat(self) -> np.ndarray:
        """Estimates (n, 4, 6) from the telemetry call."""
        return parse_telemetry(self.telemetry())["x_hat"]


class HostFirmware:
    """The on-board firmware path of a compiled library: ``hamr_fw_tick`` (hamr_fw.c) over
    the host HAL (hal_host.c), one statically allocated core ``hamr_fw_ctrl``.

    This is the code an autonomous robot runs each tick (missed ticks from the HAL, ADC
    read, core step, DAC write); the SIL loop steps the same core through
    ``hamr_ctrl_step_batch`` for many robots at once, and a test holds the two equal.
    One instance per loaded library: the core and the HAL state are globals.
    """

    def __init__(self, lib_path: Path):
        self.lib = ctypes.CDLL(str(lib_path))
        u16 = np.ctypeslib.ndpointer(dtype=np.uint16, flags="C_CONTIGUOUS")
        self.lib.hal_host_set_adc.argtypes = [u16, u16]
        self.lib.hal_host_get_dac.argtypes = [u16]
        self.lib.hal_host_set_missed.argtypes = [ctypes.c_uint32]
        self.lib.hamr_ctrl_command.argtypes = [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint8]
        self.lib.hamr_ctrl_command.restype = ctypes.c_int
        self.core = ctypes.c_void_p(ctypes.addressof(ctypes.c_uint8.in_dll(self.lib, "hamr_fw_ctrl")))
        self.lib.hamr_fw_init()

    def command(self, ref: int, enable: bool) -> int:
        return int(self.lib.hamr_ctrl_command(self.core, ref, int(enable)))

    def tick(self, vm: np.ndarray, v: np.ndarray, missed: int = 0) -> np.ndarray:
        """One ``hamr_fw_tick``: the HAL reports ``missed`` ticks and serves the ADC
        counts (8,); returns the DAC counts (8,) it wrote."""
        self.lib.hal_host_set_missed(missed)
        self.lib.hal_host_set_adc(np.ascontiguousarray(vm, np.uint16), np.ascontiguousarray(v, np.uint16))
        self.lib.hamr_fw_tick()
        dac = np.empty(N_CH, np.uint16)
        self.lib.hal_host_get_dac(dac)
        return dac.astype(np.int32)


def parse_telemetry(raw: np.ndarray) -> dict[str, np.ndarray]:
    """Fields of raw ``hamr_telemetry_t`` records (..., tel_size) bytes (layout of
    templates/hamr_ctrl.h.j2: int32 x_hat[4][6], int32 x_ref[4][4], uint32 phase,
    uint8 ref, uint8 enabled)."""
    raw = np.ascontiguousarray(raw)
    lead = raw.shape[:-1]
    words = raw[..., :164].view(np.int32)
    return {"x_hat": words[..., :24].reshape(*lead, 4, 6),
            "x_ref": words[..., 24:40].reshape(*lead, 4, 4),
            "phase": raw[..., 160:164].view(np.uint32)[..., 0],
            "ref": raw[..., 164], "enabled": raw[..., 165]}
