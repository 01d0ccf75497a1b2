"""The drop-in firmware skeleton (firmware/cortex_m/skel_*.c): built with arm-none-eabi-gcc
without semihosting, booted under QEMU mps2-an386 (and mps2-an385), driven over its UART
link (COBS + CRC-16, hamrgen.targets.cortex_m.link) and checked tick by tick against the host build."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hamrgen.targets.cortex_m import link, pil
from hamrgen.sil.host import HostCore, HostFirmware, parse_telemetry
from hamrgen.sil.lockstep import Lockstep
from hamrgen.sil.validation import Trial, make_plant, ref_index
from pil_fixtures import trot30  # noqa: F401  (session fixture shared with test_pil.py)

pytestmark = pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                                or shutil.which("qemu-system-arm") is None,
                                reason="needs arm-none-eabi-gcc and qemu-system-arm")


def test_link_framing_round_trip_and_rejects_corruption():
    rng = np.random.default_rng(3)
    dec = link.Decoder()
    for n in (1, 2, 3, 200, 250):
        p = bytes([link.ACK, 7]) + bytes(rng.integers(0, 3, n + 6, dtype=np.uint8))   # many zeros
        wire = link.frame(p[:8])
        assert 0 not in wire[:-1] and wire[-1] == 0
        assert link.cobs_decode(wire[:-1])[:-2] == p[:8]
        raw = bytes(rng.integers(0, 256, n, dtype=np.uint8))
        assert link.cobs_decode(link.cobs_encode(raw)) == raw
    assert link.crc16(b"123456789") == 0x29B1        # the CRC-16/CCITT-FALSE check value
    good = link.frame(bytes([link.ACK, 1, 1, 0, 5, 0, 0, 0, 9, 0, 0, 0, 8, 0, 0, 0]))
    bad = bytearray(good)
    bad[3] ^= 0x10
    frames = dec.feed(bytes(bad) + good)
    assert dec.bad_frames == 1 and len(frames) == 1 and frames[0] == link.Ack(1, 1, 0, 5, 9, 8)


@pytest.fixture(scope="module")
def setup(trot30):
    des, core, out, lib = trot30
    # 160 ticks of ADC counts the firmware read in a closed-loop trot with contact
    trial = Trial(30.0, True, "trot")
    plant = make_plant(des, [trial], 11)
    host = HostCore(lib, 1)
    host.command(ref_index(core, "trot", 30.0), True)
    plant.reset()
    seg = Lockstep(plant, host).run(160)
    table = link.write_adc_table(out / "adc_recorded.c", seg.vm_counts[:, 0], seg.v_counts[:, 0])
    return des, core, out, lib, seg.vm_counts[:, 0], seg.v_counts[:, 0], table


def _telemetry(frames):
    return [f for f in frames if isinstance(f, link.Telemetry)]


@pytest.mark.parametrize("target,board", [("cortex-m4", "mps2-an386"), ("cortex-m3", "mps2-an385")])
def test_skeleton_boots_without_debugger_and_obeys_the_link(setup, target, board):
    des, core, fw, lib, vm, v, table = setup
    elf = link.build_skeleton(fw, target, table, pil._core_sources(fw))
    dis = subprocess.run(["arm-none-eabi-objdump", "-d", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    assert "bkpt\t0x00ab" not in dis and "bkpt" not in dis            # no semihosting call
    syms = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                          check=True).stdout
    for s in ("initialise_monitor_handles", "_start", "__semihost"):
        assert f" {s}\n" not in syms, s
    heads = subprocess.run(["arm-none-eabi-objdump", "-h", str(elf)], capture_output=True, text=True,
                           check=True).stdout
    data = next(line.split() for line in heads.splitlines() if " .data " in line)
    assert int(data[3], 16) >= 0x20000000 and int(data[4], 16) < 0x00400000   # VMA RAM, LMA flash

    ref = ref_index(core, "trot", 30.0)
    with link.QemuSession(elf, board) as q:
        q.read_until(lambda f: len(_telemetry(f)) >= 3)
        boot = q.frames[0]
        assert isinstance(boot, link.Boot) and boot.magic == link.BOOT_MAGIC   # .data copied
        tel = _telemetry(q.frames)
        # the first three (more may have arrived in the same read on a loaded machine)
        assert [t.ticks for t in tel[:3]] == [25, 50, 75] and all(t.period == t.ticks for t in tel)
        assert all(t.dac == (core.u0_counts,) * 8 for t in tel)           # disabled: u_0
        assert boot.telemetry_bytes == len(tel[0].core) == HostCore(lib, 1).tel_size

        q.send(b"\x03\x81\x01\x02\x00")                                   # a corrupt frame
        q.send(link.command_frame(ref, True))
        q.read_until(lambda f: any(isinstance(x, link.Ack) for x in f)
                     and len(_telemetry(f)) >= 16)
        ack = next(x for x in q.frames if isinstance(x, link.Ack))
        assert ack.ok and ack.of_type == link.COMMAND
        tel = _telemetry(q.frames)
        assert tel[-1].bad_frames == 1 and tel[-1].missed == 0
        assert any(t.dac != (core.u0_counts,) * 8 for t in tel if t.ticks > ack.ticks + 25)

        # every telemetry frame equals the host build fed the same counts and command
        hf = HostFirmware(lib)
        by_tick = {t.ticks: t for t in tel}
        for k in range(1, max(by_tick) + 1):
            if k == ack.ticks + 1:
                assert hf.command(ref, True) == 0
            dac = hf.tick(vm[(k - 1) % len(vm)], v[(k - 1) % len(vm)])
            if k in by_tick:
                assert tuple(int(d) for d in dac) == by_tick[k].dac, k
                assert hf.telemetry().tobytes() == by_tick[k].core, k
                # the core's own tick counter and command sequence travel in the record
                rec = parse_telemetry(np.frombuffer(by_tick[k].core, np.uint8))
                assert int(rec["tick"]) == k and int(rec["cmd_seq"]) == (k > ack.ticks), k

        # an overrun of the tick ISR: hal_missed_ticks reports exactly the ticks lost
        n = len(q.frames)
        q.send(link.stall_frame(7))
        q.read_until(lambda f: any(isinstance(x, link.Telemetry) and x.missed for x in f[n:]))
        t = next(x for x in q.frames[n:] if isinstance(x, link.Telemetry) and x.missed)
        assert t.missed == 7 and t.period == t.ticks + 7

        # integral action off over the link (a rig's fixed floor): acknowledged
        n = len(q.frames)
        q.send(link.integral_frame(False))
        q.read_until(lambda f: any(isinstance(x, link.Ack) for x in f[n:]))
        ack = next(x for x in q.frames[n:] if isinstance(x, link.Ack))
        assert ack.ok and ack.of_type == link.INTEGRAL


@pytest.mark.parametrize("idle", ["busy", "wfi"])
def test_a_disable_over_the_uart_reaches_u0_within_2ms_of_its_frame(setup, idle):
    """Enabled on the trot, a disable frame: the first tick after it drives u_0 on every
    channel (its own telemetry frame: DAC, the core's enabled 0 and the disable's cmd_seq),
    and that tick's period is at most 4 after the period its frame's last byte arrived in
    (so u_0 is written within 5 periods, 2 ms). In the busy-idle build and the WFI build
    (under QEMU a WFI wakes a period late: about one missed tick per served tick), each
    disable sent at a different moment of the stride and of the telemetry traffic."""
    des, core, fw, lib, vm, v, table = setup
    defines = "-DSKEL_IDLE_BUSY=1" if idle == "busy" else "-DSKEL_IDLE_BUSY=0"
    elf = link.build_skeleton(fw, "cortex-m4", table, pil._core_sources(fw), defines=defines)
    ref = ref_index(core, "trot", 30.0)
    worst = 0
    with link.QemuSession(elf, "mps2-an386") as q:
        q.read_until(lambda f: len(_telemetry(f)) >= 1)
        seq = 0
        for trial in range(6):
            for enable in (True, False):
                n = len(q.frames)
                q.send(link.command_frame(ref, enable))
                seq += 1
                q.read_until(lambda f: any(isinstance(x, link.Ack) for x in f[n:]))
                ack = next(x for x in q.frames[n:] if isinstance(x, link.Ack))
                assert ack.ok and ack.frame_period <= ack.period
                q.read_until(lambda f: any(isinstance(x, link.Telemetry) and x.ticks == ack.ticks + 1
                                           for x in f[n:]))
                t = next(x for x in q.frames[n:] if isinstance(x, link.Telemetry)
                         and x.ticks == ack.ticks + 1)
                rec = parse_telemetry(np.frombuffer(t.core, np.uint8))
                assert int(rec["cmd_seq"]) == seq and int(rec["enabled"]) == int(enable)
                if enable:
                    # let it drive for a while (a different stride phase each trial)
                    m = len(q.frames)
                    q.read_until(lambda f: len(_telemetry(f[m:])) >= 2 + trial)
                    assert any(x.dac != (core.u0_counts,) * 8 for x in _telemetry(q.frames[m:]))
                else:
                    assert t.dac == (core.u0_counts,) * 8
                    worst = max(worst, t.period - ack.frame_period)
    print(f"{idle}: worst disable latency {worst} periods after the frame's period")
    assert worst <= 4, worst
