"""The host side of the firmware skeleton's serial link (firmware/cortex_m/hamr_link.h,
skel_main.c): COBS framing with CRC-16/CCITT-FALSE, the decoder of boot, telemetry and
acknowledgement frames, the encoder of commands, and a QEMU session that runs a skeleton
image with its UART on stdio.

A frame on the wire is COBS(payload || crc16 little endian) followed by 0x00; a payload's
first byte is its type, the second the sender's frame counter.
"""

from __future__ import annotations

import os
import select
import struct
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hamrgen.robot.shape import N_CHANNELS

BOOT, TELEMETRY, ACK = 0x80, 0x81, 0x82
COMMAND, STALL, INTEGRAL = 0x01, 0x02, 0x03
BOOT_MAGIC = 0x524D4148      # "HAMR": an initialised variable, proves the .data copy
MAX_PAYLOAD = 250
ACK_STATUS = {0: "done", 1: "rejected by the core", 2: "bad length", 3: "unknown type"}
#: a telemetry payload (skel_main.c, SKEL_TEL_*): type, counter, 4 uint32, the DAC counts,
#: the core's record
TEL_DAC = 18
TEL_CORE = TEL_DAC + 2 * N_CHANNELS


def _crc_table() -> list[int]:
    out = []
    for b in range(256):
        c = b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
        out.append(c & 0xFFFF)
    return out


_CRC = _crc_table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor)."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC[((crc >> 8) ^ b) & 0xFF]
    return crc


def cobs_encode(data: bytes) -> bytes:
    out = bytearray([0])
    code_at, code = 0, 1
    for b in data:
        if b == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
        else:
            out.append(b)
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at, code = len(out), 1
                out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """The decoded bytes, or None when ``data`` is not valid COBS."""
    out = bytearray()
    i = 0
    while i < len(data):
        code = data[i]
        i += 1
        if code == 0 or i + code - 1 > len(data):
            return None
        out += data[i:i + code - 1]
        i += code - 1
        if code != 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


def frame(payload: bytes) -> bytes:
    """The wire bytes of one payload."""
    if not 1 <= len(payload) <= MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes: must be 1..{MAX_PAYLOAD}")
    return cobs_encode(payload + struct.pack("<H", crc16(payload))) + b"\x00"


def command_frame(ref: int, enable: bool) -> bytes:
    """Select reference ``ref`` and enable/disable the drive (hamr_ctrl_command)."""
    return frame(bytes([COMMAND, ref & 0xFF, int(bool(enable))]))


def integral_frame(enable: bool) -> bytes:
    """Integral action on or off (hamr_ctrl_integral: off on a rig's fixed floor)."""
    return frame(bytes([INTEGRAL, int(bool(enable))]))


def stall_frame(periods: int) -> bytes:
    """Diagnostic: the next tick's interrupt overruns by ``periods`` loop periods."""
    return frame(bytes([STALL]) + struct.pack("<H", periods))


@dataclass(frozen=True)
class Boot:
    seq: int
    magic: int
    telemetry_bytes: int
    loop_hz: int
    dac_u0: int


@dataclass(frozen=True)
class Telemetry:
    """One telemetry frame: ``period`` timer periods since start, ``ticks`` run,
    ``missed`` ticks the HAL reported missed (in total), ``bad_frames`` the target
    dropped, the DAC counts of the tick and the core's telemetry struct as bytes."""

    seq: int
    period: int
    ticks: int
    missed: int
    bad_frames: int
    dac: tuple[int, ...]
    core: bytes


@dataclass(frozen=True)
class Ack:
    seq: int
    of_type: int
    status: int
    ticks: int            # ticks run when the request was applied
    period: int = 0       # the tick period when it was applied
    frame_period: int = 0  # the tick period in which the frame's last byte arrived

    @property
    def ok(self) -> bool:
        return self.status == 0


def parse(payload: bytes) -> Boot | Telemetry | Ack | None:
    """A decoded payload as its frame, or None for an unknown or short one."""
    if len(payload) < 2:
        return None
    t, seq = payload[0], payload[1]
    if t == BOOT and len(payload) == 16:
        magic, tel, hz, u0 = struct.unpack_from("<IIIH", payload, 2)
        return Boot(seq, magic, tel, hz, u0)
    if t == TELEMETRY and len(payload) >= TEL_CORE:
        period, ticks, missed, bad = struct.unpack_from("<IIII", payload, 2)
        dac = struct.unpack_from(f"<{N_CHANNELS}H", payload, TEL_DAC)
        return Telemetry(seq, period, ticks, missed, bad, dac, bytes(payload[TEL_CORE:]))
    if t == ACK and len(payload) == 16:
        of, status, ticks, period, frame_period = struct.unpack_from("<BBIII", payload, 2)
        return Ack(seq, of, status, ticks, period, frame_period)
    return None


class Decoder:
    """Bytes in, frames out; counts frames dropped for bad COBS or a bad CRC."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.bad_frames = 0

    def feed(self, data: bytes) -> list:
        out = []
        self.buf += data
        while True:
            end = self.buf.find(0)
            if end < 0:
                return out
            raw, self.buf = bytes(self.buf[:end]), self.buf[end + 1:]
            if not raw:
                continue
            dec = cobs_decode(raw)
            if dec is None or len(dec) < 3 or crc16(dec[:-2]) != struct.unpack("<H", dec[-2:])[0]:
                self.bad_frames += 1
                continue
            f = parse(dec[:-2])
            if f is None:
                self.bad_frames += 1
            else:
                out.append(f)


def write_adc_table(path: Path, vm: np.ndarray, v: np.ndarray) -> Path:
    """adc_table.c of recorded ADC counts (rows, N_CHANNELS) for the QEMU skeleton's HAL."""
    vm, v = np.asarray(vm, np.int64), np.asarray(v, np.int64)
    if vm.shape != v.shape or vm.ndim != 2 or vm.shape[1] != N_CHANNELS or len(vm) == 0:
        raise ValueError(f"ADC tables must be (rows, {N_CHANNELS}) and equal in shape, got "
                         f"{vm.shape}, {v.shape}")
    if vm.min() < 0 or v.min() < 0 or vm.max() > 0xFFFF or v.max() > 0xFFFF:
        raise ValueError("ADC counts must fit uint16")
    rows = lambda a: ",\n".join("    {" + ", ".join(f"{x}u" for x in r) + "}" for r in a)  # noqa: E731
    n = len(vm)
    path = Path(path)
    path.write_text("/* adc_table.c - recorded ADC counts the QEMU skeleton replays (written by "
                    "hamrgen.targets.cortex_m.link.write_adc_table). */\n#include <stdint.h>\n#include \"hal_qemu.h\"\n\n"
                    f"static const uint16_t adc_vm_rows[{n}][HAMR_N_CHANNELS] = {{\n{rows(vm)},\n}};\n"
                    f"static const uint16_t adc_v_rows[{n}][HAMR_N_CHANNELS] = {{\n{rows(v)},\n}};\n"
                    f"const uint32_t hal_qemu_adc_rows = {n}u;\n"
                    "const uint16_t (*const hal_qemu_adc_vm)[HAMR_N_CHANNELS] = adc_vm_rows;\n"
                    "const uint16_t (*const hal_qemu_adc_v)[HAMR_N_CHANNELS] = adc_v_rows;\n")
    return path


def build_skeleton(fw: Path, target: str, adc_table: Path | None = None,
                   core_sources: list[Path] | None = None,
                   defines: str = "-DSKEL_IDLE_BUSY=1") -> Path:
    """``make -C FW/cortex_m skel_m3.elf|skel_m4.elf`` (rebuilt) with the given table.
    ``defines``: SKEL_DEFS; the default idles busy, as QEMU's ``-icount sleep=off`` wakes
    a WFI one period late (skel_main.c)."""
    name = {"cortex-m3": "skel_m3.elf", "cortex-m4": "skel_m4.elf"}[target]
    cmd = ["make", "-s", "-B", "-C", str(Path(fw) / "cortex_m"), name, f"SKEL_DEFS={defines}"]
    if adc_table is not None:
        cmd.append(f"ADC_TABLE={Path(adc_table).resolve()}")
    if core_sources:
        cmd.append("CORE_SRC=" + " ".join(str(Path(p).resolve()) for p in core_sources))
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"building the skeleton failed:\n{proc.stdout}{proc.stderr}")
    return Path(fw) / "cortex_m" / name


class QemuSession:
    """A skeleton image under ``qemu-system-arm -nographic`` with UART 0 on stdio
    (``-icount shift=5,sleep=off``: virtual time follows the instructions, one 32 ns)."""

    def __init__(self, elf: Path, board: str = "mps2-an386", icount_shift: int = 5):
        self.proc = subprocess.Popen(
            ["qemu-system-arm", "-M", board, "-nographic", "-monitor", "none", "-serial", "stdio",
             "-icount", f"shift={icount_shift},sleep=off", "-kernel", str(elf)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.decoder = Decoder()
        self.frames: list = []

    def send(self, data: bytes) -> None:
        self.proc.stdin.write(data)
        self.proc.stdin.flush()

    def read_until(self, done, timeout_s: float = 20.0) -> list:
        """Read frames until ``done(frames)`` holds (all frames so far) or the timeout."""
        fd = self.proc.stdout.fileno()
        t_end = time.monotonic() + timeout_s
        while not done(self.frames):
            left = t_end - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no matching frame within {timeout_s} s "
                                   f"({len(self.frames)} frames, {self.decoder.bad_frames} bad)")
            r, _, _ = select.select([fd], [], [], min(left, 0.5))
            if r:
                data = os.read(fd, 65536)
                if not data:
                    raise RuntimeError("QEMU exited: " + self.proc.stderr.read().decode(errors="replace"))
                self.frames += self.decoder.feed(data)
        return self.frames

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for s in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if s:
                s.close()

    def __enter__(self) -> "QemuSession":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
