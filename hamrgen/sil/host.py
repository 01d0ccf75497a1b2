"""Build the generated core for the host and call it through ctypes."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from hamrgen.codegen.render import DEFAULT_PREFIX, read_manifest
from hamrgen.codegen.telemetry import TELEMETRY_BYTES, TELEMETRY_DTYPE
from hamrgen.robot.shape import N_CHANNELS




def library_prefix(lib_path: Path) -> str:
    """The symbol prefix of a library built in a generated folder (its ``core.json``)."""
    return read_manifest(Path(lib_path).parent).get("prefix", DEFAULT_PREFIX)


class _Fns:
    """The core's functions of one prefix, typed."""

    def __init__(self, lib: ctypes.CDLL, prefix: str):
        def fn(name: str, restype, *argtypes):
            f = getattr(lib, f"{prefix}_{name}")
            f.restype, f.argtypes = restype, list(argtypes)
            return f
        u16 = np.ctypeslib.ndpointer(dtype=np.uint16, flags="C_CONTIGUOUS")
        vp, u8, u32 = ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint32
        self.sizeof = fn("ctrl_sizeof", u32)
        self.telemetry_sizeof = fn("telemetry_sizeof", u32)
        self.step_batch = fn("ctrl_step_batch", None, u32, vp, u16, u16, u16)
        self.command = fn("ctrl_command", ctypes.c_int, vp, u8, u8)
        self.telemetry = fn("ctrl_telemetry", ctypes.c_int, vp, vp)
        self.init = fn("ctrl_init", None, vp)
        self.missed = fn("ctrl_missed", None, vp, u32)
        self.integral = fn("ctrl_integral", None, vp, u8)


class HostCore:
    """ctypes binding of a compiled core; ``n`` independent instances stepped in lockstep.

    ``prefix``: of the core's symbols (default: the one recorded beside the library)."""

    def __init__(self, lib_path: Path, n: int = 1, prefix: str | None = None):
        self.lib = ctypes.CDLL(str(lib_path))
        self.n = n
        self.prefix = library_prefix(lib_path) if prefix is None else prefix
        self.fns = _Fns(self.lib, self.prefix)
        self.size = int(self.fns.sizeof())
        # uint64 elements keep every instance 8-byte aligned (the struct holds int64)
        self.buf = (ctypes.c_uint64 * ((self.size * n + 7) // 8))()
        self.tel_size = int(self.fns.telemetry_sizeof())
        if self.tel_size != TELEMETRY_BYTES:
            raise RuntimeError(f"{lib_path}: telemetry record of {self.tel_size} bytes, this "
                               f"hamrgen decodes {TELEMETRY_BYTES}; regenerate the firmware")
        if self.size % 8:
            raise RuntimeError(f"{self.prefix}_ctrl_t size is not a multiple of 8")
        self.init()

    def ptr(self, i: int) -> int:
        return ctypes.addressof(self.buf) + i * self.size

    def init(self) -> None:
        for i in range(self.n):
            self.fns.init(ctypes.c_void_p(self.ptr(i)))

    def command(self, ref: int, enable: bool, which=None) -> int:
        """``<prefix>_ctrl_command`` on the instances ``which`` (indices; default all)."""
        rc = 0
        for i in (range(self.n) if which is None else np.atleast_1d(which)):
            rc = self.fns.command(ctypes.c_void_p(self.ptr(int(i))), ref, int(bool(enable)))
        return rc

    def integral(self, on: bool, which=None) -> None:
        """``<prefix>_ctrl_integral`` on the instances ``which`` (default all): integral
        action on, or off (a rig's fixed floor)."""
        for i in (range(self.n) if which is None else np.atleast_1d(which)):
            self.fns.integral(ctypes.c_void_p(self.ptr(int(i))), int(bool(on)))

    def missed(self, n_ticks: int, which=None) -> None:
        """``<prefix>_ctrl_missed`` on the instances ``which`` (default all)."""
        for i in (range(self.n) if which is None else np.atleast_1d(which)):
            self.fns.missed(ctypes.c_void_p(self.ptr(int(i))), n_ticks)

    @property
    def step_address(self) -> int:
        """Address of ``<prefix>_ctrl_step_batch`` (for native loops, sil/lockstep.c)."""
        return ctypes.cast(self.fns.step_batch, ctypes.c_void_p).value

    @property
    def telemetry_address(self) -> int:
        return ctypes.cast(self.fns.telemetry, ctypes.c_void_p).value

    @property
    def buffer_address(self) -> int:
        return ctypes.addressof(self.buf)

    def step(self, vm: np.ndarray, v: np.ndarray) -> np.ndarray:
        vm16 = np.ascontiguousarray(vm, dtype=np.uint16)
        v16 = np.ascontiguousarray(v, dtype=np.uint16)
        dac = np.empty((self.n, N_CHANNELS), np.uint16)
        self.fns.step_batch(self.n, ctypes.c_void_p(ctypes.addressof(self.buf)), vm16, v16, dac)
        return dac.astype(np.int32)

    def telemetry(self) -> np.ndarray:
        """Raw ``<prefix>_telemetry_t`` of every instance, (n, tel_size) bytes."""
        out = np.empty((self.n, self.tel_size), np.uint8)
        tel = (ctypes.c_uint8 * self.tel_size)()
        for i in range(self.n):
            if self.fns.telemetry(ctypes.c_void_p(self.ptr(i)), tel) != 0:
                raise RuntimeError("telemetry snapshot failed with no tick running")
            out[i] = np.frombuffer(bytes(tel), np.uint8)
        return out

    def x_hat(self) -> np.ndarray:
        """Estimates (n, 4, 6) from the telemetry call."""
        return parse_telemetry(self.telemetry())["x_hat"]


class HostFirmware:
    """The on-board firmware path of a compiled library: ``hamr_fw_tick`` (hamr_fw.c) over
    the host HAL (hal_host.c), with the one statically allocated core behind it.

    This is the code an autonomous robot runs each tick (missed ticks from the HAL, ADC
    read, core step, DAC write); the SIL loop steps the same core through
    ``<prefix>_ctrl_step_batch`` for many robots at once, and a test holds the two equal.
    One instance per loaded library: the core and the HAL state are globals.
    """

    def __init__(self, lib_path: Path):
        self.lib = ctypes.CDLL(str(lib_path))
        u16 = np.ctypeslib.ndpointer(dtype=np.uint16, flags="C_CONTIGUOUS")
        self.lib.hal_host_set_adc.argtypes = [u16, u16]
        self.lib.hal_host_get_dac.argtypes = [u16]
        self.lib.hal_host_set_missed.argtypes = [ctypes.c_uint32]
        self.lib.hamr_fw_command.argtypes = [ctypes.c_uint8, ctypes.c_uint8]
        self.lib.hamr_fw_command.restype = ctypes.c_int
        self.lib.hamr_fw_integral.argtypes = [ctypes.c_uint8]
        self.lib.hamr_fw_integral.restype = None
        self.lib.hamr_fw_telemetry.argtypes = [ctypes.c_void_p]
        self.lib.hamr_fw_telemetry.restype = ctypes.c_int
        self.lib.hamr_fw_init()

    def command(self, ref: int, enable: bool) -> int:
        return int(self.lib.hamr_fw_command(ref, int(bool(enable))))

    def integral(self, on: bool) -> None:
        self.lib.hamr_fw_integral(int(bool(on)))

    def tick(self, vm: np.ndarray, v: np.ndarray, missed: int = 0) -> np.ndarray:
        """One ``hamr_fw_tick``: the HAL reports ``missed`` ticks and serves the ADC
        counts (8,); returns the DAC counts (8,) it wrote."""
        self.lib.hal_host_set_missed(missed)
        self.lib.hal_host_set_adc(np.ascontiguousarray(vm, np.uint16), np.ascontiguousarray(v, np.uint16))
        self.lib.hamr_fw_tick()
        dac = np.empty(N_CHANNELS, np.uint16)
        self.lib.hal_host_get_dac(dac)
        return dac.astype(np.int32)

    def telemetry(self) -> np.ndarray:
        """The core's telemetry record (a TELEMETRY_DTYPE scalar array)."""
        buf = (ctypes.c_uint8 * TELEMETRY_BYTES)()
        if self.lib.hamr_fw_telemetry(buf) != 0:
            raise RuntimeError("telemetry snapshot failed with no tick running")
        return np.frombuffer(bytes(buf), TELEMETRY_DTYPE)[0]


def parse_telemetry(raw: np.ndarray) -> dict[str, np.ndarray]:
    """Fields of raw ``<prefix>_telemetry_t`` records (..., TELEMETRY_BYTES) bytes
    (layout: :data:`hamrgen.codegen.telemetry.TELEMETRY_DTYPE`): tick, clamped, phase,
    x_hat (4, 6), x_ref (4, 4), rec_left (4), gate_open (4), ref, enabled, cmd_seq."""
    rec = as_records(raw)
    return {name: rec[name] for name in TELEMETRY_DTYPE.names}


def as_records(raw: np.ndarray) -> np.ndarray:
    """Raw records (..., TELEMETRY_BYTES) bytes as a structured array (...)."""
    raw = np.ascontiguousarray(raw, np.uint8)
    if raw.shape[-1] != TELEMETRY_BYTES:
        raise ValueError(f"telemetry records of {raw.shape[-1]} bytes, expected {TELEMETRY_BYTES}")
    return raw.view(TELEMETRY_DTYPE)[..., 0]
