"""Processor-in-the-loop (hamrgen.targets.cortex_m.pil): recorded SIL streams through Cortex-M3/M4
images under QEMU, compared with the host tick by tick; mismatches are found and named."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hamrgen.targets.cortex_m import pil
from pil_fixtures import trot30  # noqa: F401  (session fixture shared with test_skeleton.py)

pytestmark = pytest.mark.skipif(bool(pil.tools_missing()), reason="needs gcc, arm-none-eabi-gcc, qemu")
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def streams(trot30):
    des, core, fw, lib = trot30
    return (pil.nominal_streams(des, core, lib, replicas=1)
            + pil.fault_streams(des, core, lib, ["dropped-ticks", "adc-rail-high"], after_s=0.2))


def test_pil_replays_sil_streams_bit_exact_on_m3_and_m4(trot30, streams, tmp_path):
    des, core, fw, lib = trot30
    assert [s.kind for s in streams].count("nominal") == 4   # (estimator, trot) x (air, contact)
    assert sum(len(s.ops) - s.steps for s in streams) == 10         # the dropped ticks
    res = pil.run(des, core, lib, fw, streams=streams)
    assert res.ok, res.first_failure()
    real = sum(s.steps for s in streams)
    adv = [s for s in res.streams if s[1] == "adversarial"]
    assert len(adv) == 3 + 2 * len(core.refs)      # rails, noise, missed, first ticks per ref
    assert res.host_vs_sil_mismatches == 0 and res.ticks == real + sum(s[3] for s in adv)
    assert {(i.target, i.opt) for i in res.images} == {(t, o) for t in pil.BOARDS for o in pil.OPT_LEVELS}
    for im in res.images:
        a = res.instructions[im.label]
        assert len(a) == res.ticks and im.mismatches == 0
        # mean and median of the recorded streams; the max over both is the bound
        assert 1000 < im.median <= im.max_realistic < 20000 and im.max_realistic == a[:real].max()
        assert im.max_adversarial == a[real:].max() and im.max == a.max()
        assert im.max_adversarial > im.max_realistic, im   # nice inputs do not find the worst
        assert im.mean == pytest.approx(a[:real].mean())
    # deterministic: the same image on the same stream counts the same instructions
    again = pil.run(des, core, lib, fw, streams=streams[:2], targets=("cortex-m4",), opts=("-O2",),
                    adversarial=False)
    n = again.ticks
    assert np.array_equal(again.instructions["cortex-m4 -O2"], res.instructions["cortex-m4 -O2"][:n])
    pil.figure(res, tmp_path / "h.png")
    assert (tmp_path / "h.png").stat().st_size > 5000
    doc = res.document()
    json.dumps(doc)
    assert doc["ok"] and doc["missed_ticks"] == 10 and doc["adversarial_streams"] == len(adv)
    assert all(i["instructions"]["max"] == max(i["instructions"]["max_realistic"],
                                               i["instructions"]["max_adversarial"]) for i in doc["images"])


def test_adversarial_streams_are_checked_against_the_twin(trot30, tmp_path):
    """An adversarial stream's expected DAC and telemetry are the twin's: a twin record one
    bit off is named as a mismatch (so the replay is compared, not just timed)."""
    des, core, fw, lib = trot30
    adv = pil.adversarial_streams(core, ticks=60)
    assert [s.kind for s in adv] == ["adversarial"] * len(adv)
    noise = adv[1]
    assert noise.vm.max() > core.adc_max      # beyond the ADC: the saturation path
    tel = noise.twin_tel.copy()
    tel[7, 0] ^= 1
    bad = dataclasses.replace(noise, twin_tel=tel)
    res = pil.run(des, core, lib, fw, streams=[adv[0], bad], targets=("cortex-m3",), opts=("-O2",),
                  adversarial=False)
    assert not res.ok and f"{noise.name}, tick 7: telemetry byte 0" in res.first_failure()


def test_pil_names_the_first_mismatch(trot30, streams, tmp_path):
    des, core, fw, lib = trot30
    # the SIL run's record disagrees with the replay: stream, tick and channel are named
    s = streams[3]
    bad_dac = s.sil_dac.copy()
    bad_dac[17, 5] ^= 1
    res = pil.run(des, core, lib, fw, streams=[dataclasses.replace(s, sil_dac=bad_dac)],
                  targets=("cortex-m3",), opts=("-Os",))
    assert not res.ok and res.host_vs_sil_mismatches == 1
    assert f"{s.name}, tick 17: DAC channel 5" in res.first_failure()
    # the image is fed one ADC count off at one tick: the comparison names that tick
    work = tmp_path / "w"
    work.mkdir()
    good, inp = work / "good.bin", work / "bad.bin"
    good.write_bytes(s.records())
    vm = s.vm.copy()
    vm[40, 2] += 300
    inp.write_bytes(dataclasses.replace(s, vm=vm).records())
    host = pil.run_host(pil.build_host_harness(fw, core, work), good, work / "h")
    out = pil.run_qemu(pil.build_image(fw, core, "cortex-m4", "-O2", work), "mps2-an386", inp, work / "q")
    n, first = pil.first_difference([s], host, out, "cortex-m4 -O2")
    assert n > 0 and first.startswith(f"{s.name}, tick 40: ")
    assert ": host " in first and "cortex-m4 -O2" in first


def test_pil_cli_rejects_bad_input(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hamrgen", "pil", "--design", str(tmp_path / "no.json")],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "no.json" in proc.stderr


def test_report_firmware_table_shows_realistic_and_adversarial_max():
    """report.md's firmware table: mean, median, realistic max and adversarial max per target
    and -O; report.json's firmware section the -O2 maxima."""
    from hamrgen.report.build import _headline_max, pil_lines
    images = [{"target": t, "opt": o, "mismatches": 0, "worst_tick": "adversarial 16-bit noise, tick 0",
               "instructions": {"mean": 3361.0, "median": 3403.0, "p99": 3403.0, "max": 3554,
                                "max_realistic": 3434, "max_adversarial": 3554}}
              for t in ("cortex-m3", "cortex-m4") for o in ("-O2", "-Os")]
    doc = {"ticks": 10, "nominal_streams": 1, "fault_streams": 1, "missed_ticks": 0, "subsample": "x",
           "host_vs_sil_mismatches": 0, "icount_shift": 10, "adversarial_streams": 23,
           "adversarial_ticks": 2595, "images": images}
    text = "\n".join(pil_lines(doc))
    assert "| target | gcc | mismatches | mean | median | realistic max | adversarial max | worst tick |" in text
    assert "| cortex-m3 | -Os | 0 | 3361 | 3403 | 3434 | 3554 | 3554 (adversarial 16-bit noise, tick 0) |" in text
    assert _headline_max({"pil": doc}) == {t: {"realistic": 3434, "adversarial": 3554, "max": 3554}
                                           for t in ("cortex-m3", "cortex-m4")}

