"""Fault campaigns in software-in-the-loop: faults on the firmware's interface.

Each fault runs a trot at 30 Hz in air (contact switching: with the stance surface) twice
from the same seed, once nominal and once with the fault between ``FAULT_START_CYCLES`` and
its end, both with the compiled core in the loop (:mod:`sil.lockstep`). Reported per fault:

* whether every DAC count stayed within the core's limits;
* whether the twin reproduced every DAC count of the faulted run (bit-exact) and whether
  the sanitizer build (ASan + UBSan, ``make replay_san``) replaying the faulted run's exact
  input stream stays clean and gives the same DAC counts, both up to ``CHECK_SECONDS``
  after the fault;
* the recovery time: from the end of the fault until the true tracking error, RMS over a
  sliding window of one stride as a fraction of the reference's peak-to-peak (worst
  channel), stays within ``RECOVERY_BAND`` of the nominal run's at the same tick, to the end.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen.sil.host import HostCore
from hamrgen.codegen.twin import CoreTwin
from hamrgen.errors import UserError
from hamrgen.sil.lockstep import Lockstep
from hamrgen.sil.host import parse_telemetry
from hamrgen.sil.validation import Scales, Trial, dac_range, make_plant, ref_index

FAULT_START_CYCLES = 8
AFTER_SECONDS = 60.0     # the estimate's slowest error mode has a time constant of ~20 s
CHECK_SECONDS = 2.0      # twin and sanitizer checks: up to this long after the fault
FREQ_HZ = 30.0
CHECK_GAIT = "trot"       # the reference every fault runs on
RECOVERY_BAND = 0.01   # one percentage point of E_track


@dataclass(frozen=True)
class Fault:
    what: str
    ticks: int = 50            # duration (20 ms at 2.5 kHz)


FAULTS: dict[str, Fault] = {
    "adc-stuck": Fault("ADC V^m of FL.swing frozen at its last reading for 20 ms"),
    "adc-rail-low": Fault("ADC V^m of FL.swing reads 0 for 20 ms"),
    "adc-rail-high": Fault("ADC V of FL.lift reads full scale for 20 ms"),
    "dropped-ticks": Fault("the firmware misses 10 consecutive ticks (DAC holds; the HAL "
                           "reports them, hamr_ctrl_missed)", ticks=10),
    "noise-burst": Fault("ADC noise x20 on every channel for 20 ms"),
    "contact-toggle": Fault("ground contact switched on/off every 10 ms for 100 ms", ticks=250),
}


def parse(names: list[str]) -> list[str]:
    out: list[str] = []
    for n in names:
        for part in n.split(","):
            part = part.strip()
            if part == "all":
                out += [f for f in FAULTS if f not in out]
            elif part in FAULTS:
                if part not in out:
                    out.append(part)
            else:
                raise UserError(f"fault {part!r}: no such fault; choose from "
                                f"{', '.join(FAULTS)} or all")
    return out


def _run(des, core, lib, name: str | None, seed: int = 5, like: str | None = None,
         after_s: float | None = None, start_cycles: float | None = None):
    """A faulted run of ``name``, or (``name`` None) the nominal run as long as ``like``'s;
    ``after_s`` seconds after the fault (default ``AFTER_SECONDS``; a shorter run is a
    prefix of the longer one), which starts ``start_cycles`` strides in (default
    ``FAULT_START_CYCLES``). The defaults are read at the call, so that a scan that sets
    the module's figures (benchmarks/recovery_scan.py) runs what it asks for."""
    after_s = AFTER_SECONDS if after_s is None else after_s
    start_cycles = FAULT_START_CYCLES if start_cycles is None else start_cycles
    toggling = (name or like) == "contact-toggle"
    trial = Trial(FREQ_HZ, toggling, CHECK_GAIT)
    plant = make_plant(des, [trial], seed)
    if toggling:
        plant.set_contact(False)   # the surface of the trot, but off until the fault
    host = HostCore(lib, 1)
    ref = ref_index(core, CHECK_GAIT, FREQ_HZ)
    host.command(ref, True)
    plant.reset()
    loop = Lockstep(plant, host)
    n0 = int(round(start_cycles / FREQ_HZ * des.robot.loop_hz))
    n2 = int(round(after_s * des.robot.loop_hz))
    segs = [loop.run(n0)]
    # the nominal run has no fault window: it continues straight on
    n1 = FAULTS[name or like].ticks
    last = plant.last_sample
    if name is None:
        segs.append(loop.run(n1))
    elif name == "adc-stuck":
        st = -np.ones((1, 8), np.int32)
        st[0, 0] = last.vm_counts[0, 0]
        segs.append(loop.run(n1, stuck_vm=st))
    elif name == "adc-rail-low":
        st = -np.ones((1, 8), np.int32)
        st[0, 0] = 0
        segs.append(loop.run(n1, stuck_vm=st))
    elif name == "adc-rail-high":
        st = -np.ones((1, 8), np.int32)
        st[0, 1] = int(plant.electronics.adc_max[0, 0])
        segs.append(loop.run(n1, stuck_v=st))
    elif name == "dropped-ticks":
        segs.append(loop.run(n1, drop=True))
        host.missed(n1)   # the HAL's timer saw them pass (hal_missed_ticks)
    elif name == "noise-burst":
        segs.append(loop.run(n1, noise_gain=20.0))
    elif name == "contact-toggle":
        for k in range(0, n1, 25):
            plant.set_contact(bool((k // 25) % 2 == 0))
            segs.append(loop.run(min(25, n1 - k)))
        plant.set_contact(False)
    segs.append(loop.run(n2))
    cat = lambda a: np.concatenate([getattr(s, a) for s in segs if len(s.q_m)])  # noqa: E731
    dropped = np.concatenate([np.full(len(s.q_m), s.dropped) for s in segs])
    q_ref = Scales.of(core).q_ref(parse_telemetry(cat("telemetry")[:, 0])["x_ref"])
    return {"q": cat("q_m")[:, 0], "q_ref": q_ref, "vm": cat("vm_counts")[:, 0], "v": cat("v_counts")[:, 0],
            "fw": cat("fw_dac")[:, 0], "dropped": dropped, "ref": ref, "n0": n0, "n1": n1,
            "stride_ticks": int(round(des.robot.loop_hz / FREQ_HZ))}


def _window_error(r) -> np.ndarray:
    """Per tick: RMS of q - q_ref over the following stride / ptp(q_ref), worst channel;
    the last stride's ticks hold the value of the last full window."""
    n = r["stride_ticks"]
    e2 = (r["q"] - r["q_ref"]) ** 2
    c = np.cumsum(np.r_[np.zeros((1, 8)), e2], axis=0)
    rms = np.sqrt((c[n:] - c[:-n]) / n)
    ptp = np.ptp(r["q_ref"][:n], axis=0)
    w = np.max(rms / ptp, axis=1)
    return np.r_[w, np.full(len(e2) - len(w), w[-1])]


def _checked_ticks(r, loop_hz: float) -> int:
    return min(len(r["q"]), r["n0"] + r["n1"] + int(CHECK_SECONDS * loop_hz))


def _twin_matches(core, r, n: int) -> bool:
    twin = CoreTwin(core, 1)
    twin.command(r["ref"], True)
    missed = 0
    for k in range(n):
        if r["dropped"][k]:
            missed += 1
            continue
        twin.missed(missed)
        missed = 0
        d = twin.step(r["vm"][k][None].astype(np.int32), r["v"][k][None].astype(np.int32))
        if not np.array_equal(d[0], r["fw"][k]):
            return False
    return True


def _sanitizer_replay(fw: Path, r, n: int) -> tuple[bool, str]:
    proc = subprocess.run(["make", "-s", "-C", str(fw), "replay_san"], capture_output=True, text=True)
    if proc.returncode != 0:
        return False, "sanitizer build failed: " + proc.stderr[-500:]
    recs = bytearray()
    for k in range(n):
        op = 1 if r["dropped"][k] else (2 if k == 0 else 0)
        recs += bytes([op, r["ref"], 1, 0]) + r["vm"][k].astype("<u2").tobytes() + r["v"][k].astype("<u2").tobytes()
    proc = subprocess.run([str(Path(fw) / "replay_san")], input=bytes(recs), capture_output=True,
                          env={"ASAN_OPTIONS": "detect_leaks=0", "PATH": "/usr/bin:/bin"})
    if proc.returncode != 0:
        return False, proc.stderr.decode(errors="replace")[-500:]
    dac = np.frombuffer(proc.stdout, "<u2").reshape(-1, 8)
    if not np.array_equal(dac, r["fw"][:n][~r["dropped"][:n]]):
        return False, "sanitizer build's DAC counts differ from the SIL run"
    return True, ""


def _recovery_ms(e_nom: np.ndarray, e_flt: np.ndarray, end: int, h: float) -> float | None:
    """Time from the fault's end until the faulted run's error stays within
    ``RECOVERY_BAND`` of the nominal run's to the end; None: not recovered."""
    excess = (e_flt - e_nom)[end:]
    outside = np.nonzero(excess > RECOVERY_BAND)[0]
    if len(outside) and outside[-1] == len(excess) - 1:
        return None
    return 0.0 if len(outside) == 0 else float((outside[-1] + 1) * h * 1e3)


#: Recovery check (the tuning's guard on gains stiffer than Bryson's rule): the faults,
#: the stride phases they start at, the horizon after the fault and the longest recovery
#: accepted. Recovery on a good design takes milliseconds; a broken one takes tens of
#: seconds (the nominal filter's slow mode), so the verdict does not hinge on the numbers.
CHECK_FAULTS = ("adc-stuck", "adc-rail-high", "dropped-ticks", "noise-burst", "contact-toggle")
CHECK_PHASES_CYCLES = (8.0, 8.25, 8.5, 8.75)
CHECK_AFTER_S = 5.0
CHECK_LIMIT_MS = 500.0


def recovery_check(des, core, lib, names: tuple[str, ...] = CHECK_FAULTS,
                   phases: tuple[float, ...] = CHECK_PHASES_CYCLES,
                   after_s: float = CHECK_AFTER_S) -> dict:
    """Recovery times only (no twin or sanitizer check) of ``names``, each starting at
    every phase of ``phases``: ``{"ok", "worst_ms" (None: not recovered), "worst"}``."""
    h = des.robot.period_s
    worst, where = 0.0, ""
    for ph in phases:
        for name in names:
            nom = _run(des, core, lib, None, like=name, after_s=after_s, start_cycles=ph)
            flt = _run(des, core, lib, name, after_s=after_s, start_cycles=ph)
            rec = _recovery_ms(_window_error(nom), _window_error(flt), flt["n0"] + flt["n1"], h)
            if rec is None or rec > worst:
                worst, where = (float("inf") if rec is None else rec), f"{name} at {ph:g} strides"
            if rec is None or rec > CHECK_LIMIT_MS:
                return {"ok": False, "worst_ms": None if rec is None else rec, "worst": where}
    return {"ok": True, "worst_ms": worst, "worst": where}


def campaign(des, core, lib, names: list[str], fw: Path,
             progress: Callable[[str], None] | None = None) -> list[dict]:
    """Run each fault (see the module docstring); one result dict per fault."""
    lo, hi = dac_range(core)
    h = des.robot.period_s
    out = []
    for name in names:
        if progress:
            progress(f"fault {name}: {FAULTS[name].what}")
        nom, flt = _run(des, core, lib, None, like=name), _run(des, core, lib, name)
        end = flt["n0"] + flt["n1"]
        e_nom, e_flt = _window_error(nom), _window_error(flt)
        rec_ms = _recovery_ms(e_nom, e_flt, end, h)
        recovered = rec_ms is not None
        span = slice(flt["n0"], end + int(des.robot.loop_hz))   # the fault and 1 s after
        peak = float(100 * e_flt[span].max())
        in_range = bool(np.all((flt["fw"] >= lo) & (flt["fw"] <= hi)))
        n_check = _checked_ticks(flt, des.robot.loop_hz)
        twin_ok = _twin_matches(core, flt, n_check)
        san_ok, san_msg = _sanitizer_replay(fw, flt, n_check)
        out.append({"fault": name, "what": FAULTS[name].what, "duration_ms": flt["n1"] * h * 1e3,
                    "peak_error_percent": peak,
                    "nominal_error_percent": float(100 * e_nom[span].max()),
                    "recovery_ms": float(rec_ms) if recovered else None,
                    "dac_in_range": in_range, "bit_exact": twin_ok, "sanitizer_clean": san_ok,
                    "sanitizer_message": san_msg,
                    "ok": bool(recovered and in_range and twin_ok and san_ok)})
    return out


def format_table(res: list[dict]) -> str:
    lines = [f"{'fault':15} {'dur ms':>7} {'peak err %':>10} {'nominal %':>9} {'recovery s':>12} {'DAC ok':>7} "
             f"{'twin':>5} {'ASan/UBSan':>10}"]
    for r in res:
        rec = (f"> {AFTER_SECONDS:g}" if r["recovery_ms"] is None
               else f"{r['recovery_ms'] / 1e3:.3f}")
        lines.append(f"{r['fault']:15} {r['duration_ms']:7.1f} {r['peak_error_percent']:10.2f} "
                     f"{r['nominal_error_percent']:9.2f} "
                     f"{rec:>12} {str(r['dac_in_range']):>7} {str(r['bit_exact']):>5} "
                     f"{'clean' if r['sanitizer_clean'] else 'FAIL':>10}")
    lines.append(f"error: RMS(q - q_ref) over one stride / ptp(q_ref), worst channel, {CHECK_GAIT} "
                 f"{FREQ_HZ:g} Hz; recovery: until it stays within {100 * RECOVERY_BAND:g} "
                 "percentage point of the nominal run's")
    return "\n".join(lines)
