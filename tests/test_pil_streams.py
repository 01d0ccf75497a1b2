"""The build's PIL takes the SIL stage's own streams (hamrgen.targets.cortex_m.pil.sil_streams):
no cross tools needed, so apart from tests/test_pil.py, which needs QEMU."""

from __future__ import annotations

import dataclasses

import numpy as np

from hamrgen.targets.cortex_m import pil
from pil_fixtures import trot30  # noqa: F401  (session fixture shared with test_pil.py)


def test_the_build_replays_the_sil_stages_own_streams(trot30):
    """The build's PIL takes its nominal streams from the SIL stage's runs instead of running
    them again: they must be the very streams the PIL would record, tick for tick."""
    from hamrgen.sil.validation import validate
    des, core, fw, lib = trot30
    v = validate(des, core, lib)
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
