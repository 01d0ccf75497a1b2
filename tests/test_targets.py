"""Targets as a seam (hamrgen/targets/README.md): each registered target builds a small
firmware and replays a recorded closed-loop ADC stream through the ``Target`` interface
alone, and every image gives the twin's DAC counts and telemetry bytes (so the host
library and the Cortex-M images under QEMU agree with each other tick by tick). And every
template and hand-written support file belongs to exactly one target's source set, so a new
file cannot silently drop out of the generated folder."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hamrgen.checks.fuzz import load_design
from hamrgen.codegen.firmware import generate
from hamrgen.codegen.render import _source_dir
from hamrgen.codegen.sources import FOLDER_SOURCES
from hamrgen.targets.registry import TARGETS
from hamrgen.targets.streams import (OP_COMMAND, OP_MISSED, OP_STEP, Stream, twin_output,
                                     twin_outputs)

REPO = Path(__file__).resolve().parents[1]
#: 300 ticks of the default robot trotting at 30 Hz in air, recorded from the SIL (the
#: command first, then the ADC counts of every tick: docs/firmware-checks.md, "Seed corpus")
RECORDED = REPO / "firmware" / "host" / "fuzz" / "corpus" / "closed_loop_trot30"


def recorded_stream(path: Path = RECORDED) -> Stream:
    """The fuzz seed's operations as a stream: its command before the first step, its
    steps' ADC counts (telemetry reads are the replayer's own, every tick)."""
    data = path.read_bytes()
    i, ref, enable, vm, v, first_cmd = 0, 0, 0, [], [], None
    while i < len(data):
        op = data[i] & 3
        i += 1
        if op == 0:
            counts = np.frombuffer(data[i:i + 32], "<u2")
            vm.append(counts[:8])
            v.append(counts[8:])
            i += 32
        elif op == 1:
            ref, enable, first_cmd = data[i], data[i + 1], len(vm) if first_cmd is None else first_cmd
            i += 2
        elif op == 2:
            raise AssertionError("the recorded seed has no missed ticks")
    ops = np.full(len(vm), OP_STEP, np.uint8)
    ops[first_cmd] = OP_COMMAND
    vm16, v16 = np.array(vm, np.uint16), np.array(v, np.uint16)
    return Stream("recorded trot 30 Hz", "nominal", ops, vm16, v16,
                  np.zeros((len(vm), 8), np.uint16), ref, enable, 0, 30.0)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """(core, folder, streams, twin DAC, twin telemetry): the checked-in trot-30 design's
    firmware, the recorded stream and the same with three missed ticks."""
    des = load_design()
    out = tmp_path_factory.mktemp("targets") / "firmware"
    fw = generate(des, out)
    rec = recorded_stream()
    ops = rec.ops.copy()
    ops[[100, 200, 201]] = OP_MISSED      # a dropped tick and two in a row, mid-stride
    streams = [rec, dataclasses.replace(rec, name="recorded, 3 missed ticks", ops=ops)]
    twin = [twin_output(fw.core, s.ops, s.vm, s.v, s.ref, s.enable) for s in streams]
    dac = np.concatenate([d for d, _ in twin])
    tel = np.concatenate([t for _, t in twin])
    assert len(dac) == 300 + 297 and np.ptp(dac.astype(int), axis=0).min() > 0   # it drives
    return fw.core, out, streams, dac, tel


def test_the_batched_twin_gives_each_streams_own_output(case):
    """twin_outputs (every stream side by side in one twin, as the PIL's adversarial set is
    computed) gives what one twin per stream gives: streams of different lengths, missed
    ticks before a step and a burst, a command on a later tick, another reference, integral
    action off, a stream missing its first tick."""
    core, _, streams, dac, tel = case
    rec, missed = streams
    later = rec.ops.copy()
    later[:] = OP_STEP
    later[[0, 1, 2]] = OP_MISSED
    later[40] = OP_COMMAND                  # the command after 40 ticks of the idle core
    specs = [(rec.ops, rec.vm, rec.v, rec.ref, rec.enable, True),
             (missed.ops, missed.vm, missed.v, missed.ref, missed.enable, True),
             (rec.ops[:57], rec.vm[:57], rec.v[:57], len(core.refs) - 1, 1, False),
             (later, rec.vm, rec.v, rec.ref, 1, True),
             (np.array([OP_MISSED, OP_COMMAND, OP_STEP], np.uint8), rec.vm[:3], rec.v[:3],
              0, 1, True),
             (np.array([OP_MISSED, OP_MISSED], np.uint8), rec.vm[:2], rec.v[:2], 0, 1, True)]
    got = twin_outputs(core, specs)
    for spec, (d, t) in zip(specs, got):
        ops, vm, v, ref, enable, integral = spec
        want_d, want_t = twin_output(core, ops, vm, v, ref, enable, integral=integral)
        assert d.dtype == want_d.dtype and np.array_equal(d, want_d)
        assert np.array_equal(t, want_t)
    assert np.array_equal(np.concatenate([d for d, _ in got[:2]]), dac)
    assert np.array_equal(np.concatenate([t for _, t in got[:2]]), tel)
    assert not np.array_equal(got[3][0][:57], got[0][0][:57])     # the streams differ


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_build_and_replay_through_the_target_interface(name, case, tmp_path):
    core, folder, streams, twin_dac, twin_tel = case
    target = TARGETS[name]
    if target.tools_missing():
        pytest.skip(f"{name}: {', '.join(target.tools_missing())} not installed")
    images = target.build(folder, core, tmp_path)
    assert images and all(im.target == name and im.path.is_file() for im in images)
    for im in images:
        r = target.replay(im, streams, tmp_path)
        assert r.dac.shape == twin_dac.shape and r.dac.dtype == np.uint16
        bad = np.flatnonzero(np.any(r.dac != twin_dac, axis=1))
        assert not len(bad), f"{im.label}: first DAC difference from the twin at tick {bad[:1]}"
        assert np.array_equal(r.telemetry, twin_tel), f"{im.label}: telemetry differs"
        if r.instructions is not None:   # measured: every tick costs something, none absurd
            assert len(r.instructions) == len(twin_dac)
            assert 1000 < r.instructions.min() and r.instructions.max() < 20000, im.label


def test_host_and_cortex_m_agree_with_each_other(case, tmp_path):
    """The two targets side by side on the same streams: equal DAC counts and telemetry
    (one image of Cortex-M, chosen through the target's own fields)."""
    core, folder, streams, _, _ = case
    host, cm = TARGETS["host"], dataclasses.replace(TARGETS["cortex-m"], cpus=("cortex-m4",),
                                                     opts=("-O2",))
    if host.tools_missing() or cm.tools_missing():
        pytest.skip("needs gcc, arm-none-eabi-gcc and qemu-system-arm")
    (h,), (m,) = host.build(folder, core, tmp_path), cm.build(folder, core, tmp_path)
    a, b = host.replay(h, streams, tmp_path), cm.replay(m, streams, tmp_path)
    assert m.label == "cortex-m4 -O2" and a.instructions is None and b.instructions is not None
    assert np.array_equal(a.dac, b.dac) and np.array_equal(a.telemetry, b.telemetry)


def test_cortex_m_images_are_every_cpu_and_level():
    cm = TARGETS["cortex-m"]
    assert {t.name for t in TARGETS.values()} == {"host", "cortex-m"}
    assert cm.cpus == ("cortex-m3", "cortex-m4") and cm.opts == ("-O2", "-Os")


def test_every_source_file_belongs_to_one_target():
    fw, tpl = _source_dir("firmware"), _source_dir("templates")
    claimed: dict[str, list[str]] = {}
    for s in FOLDER_SOURCES:
        for pattern in s.support:
            for f in (fw / s.support_dir).glob(pattern):
                if f.is_file():
                    claimed.setdefault(f.relative_to(fw).as_posix(), []).append(s.name)
        for t in s.templates:
            claimed.setdefault("templates/" + t.template, []).append(s.name)
    shipped = {f.relative_to(fw).as_posix() for f in fw.rglob("*")
               if f.is_file() and f.name != "README.md" and "__pycache__" not in f.parts}
    # hamr.xml.j2 is the plant's (plant/mjcf.py), not the firmware's
    shipped |= {"templates/" + f.relative_to(tpl).as_posix() for f in tpl.rglob("*.j2")
                if f.name != "hamr.xml.j2"}
    assert shipped - set(claimed) == set(), "files no target ships"
    assert {n: o for n, o in claimed.items() if len(o) > 1} == {}, "files two targets ship"
    assert set(claimed) - shipped == set(), "named but missing"
    assert {t.sources for t in TARGETS.values()} <= set(FOLDER_SOURCES)
