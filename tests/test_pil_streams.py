"""The build's PIL takes the SIL stage's own streams (hamrgen.targets.cortex_m.pil.sil_streams):
no cross tools needed, so apart from tests/test_pil.py, which needs QEMU."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hamrgen.sil.validation import validate
from hamrgen.targets.cortex_m import pil
from pil_fixtures import trot30  # noqa: F401  (session fixture shared with test_pil.py)


@pytest.fixture(scope="module")
def validation(trot30):
    des, core, fw, lib = trot30
    return validate(des, core, lib)


def test_the_build_replays_the_sil_stages_own_streams(trot30, validation):
    """The build's PIL takes its nominal streams from the SIL stage's runs instead of running
    them again: they must be the very streams the PIL would record, tick for tick."""
    des, core, fw, lib = trot30
    v = validation
    taken = pil.sil_streams(des, core, v)
    recorded = pil.nominal_streams(des, core, lib)
    assert taken is not None and len(taken) == len(recorded) == 4 * pil.REPLICAS
    for a, b in zip(taken, recorded):
        assert (a.name, a.kind, a.ref, a.enable, a.replica, a.freq_Hz, a.integral) == \
            (b.name, b.kind, b.ref, b.enable, b.replica, b.freq_Hz, b.integral)
        for field_ in ("ops", "vm", "v", "sil_dac"):
            assert np.array_equal(getattr(a, field_), getattr(b, field_)), (a.name, field_)
    # another seed or fewer realisations are not the PIL's streams: recorded again
    assert pil.sil_streams(des, core, dataclasses.replace(v, seed=v.seed + 1)) is None
    assert pil.sil_streams(des, core, dataclasses.replace(v, replicas=2)) is None
    # nor is a validation of other experiments (a gait left out: its trials are missing)
    f = des.reference_set.freqs_Hz[0]
    assert pil.sil_streams(des, core, dataclasses.replace(v, counts={f: v.counts[f][:pil.REPLICAS]})) is None


def test_the_pil_stage_is_handed_the_sil_stages_streams(trot30, validation, tmp_path, monkeypatch):
    """stages.stage_pil passes the SIL stage's streams on to the target's PIL run (and none
    when the SIL stage was reused), so the build does not record them a second time."""
    from hamrgen import stages

    class Handed(Exception):
        pass

    seen = []

    class Target:   # the Cortex-M target's two calls the stage makes first
        def tools_missing(self):
            return []

        def run_pil(self, des, core, lib, folder, streams=None, progress=None, nominal=None):
            seen.append(nominal)
            raise Handed

    des, core, fw, lib = trot30
    monkeypatch.setattr(stages, "CORTEX_M_TARGET", Target())
    for sil in (validation, None):
        with pytest.raises(Handed):
            stages.stage_pil(des, core, lib, stages.BuildPaths(tmp_path), lambda s: None, sil)
    assert len(seen[0]) == 4 * pil.REPLICAS and all(s.kind == "nominal" for s in seen[0])
    assert seen[1] is None
