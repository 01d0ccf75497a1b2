"""The design file: one versioned JSON document per robot holding everything designed.

Format ``hamrgen.design/1`` (``docs/design.md``): the robot description's text and
hash, the design options, per-channel calibration, per-transmission identified models
(with their validation report), estimators, controllers, feed-forward models, and per
reference the actuator-space tables and the feed-forward commands. Arrays are nested
lists of floats; the text is deterministic (sorted keys, ``repr`` floats), so the same
design gives the same bytes. Written atomically.

A design file may also be *identified only* (``hamrgen identify``): then it holds the
calibration and models, and ``hamrgen design`` completes it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import control
import numpy as np

from hamrgen import __version__
from hamrgen.design.calibration import ChannelCalibration
from hamrgen.design.controller import Controller
from hamrgen.design.estimator import Estimator
from hamrgen.design.feedforward import Feedforward, FeedforwardModel
from hamrgen.design.pipeline import Design, DesignOptions
from hamrgen.design.references import GaitSpec, Reference
from hamrgen.errors import UserError
from hamrgen.ident.model import TransmissionModel
from hamrgen.robot.load import parse

FORMAT = "hamrgen.design/1"


class DesignFileError(UserError):
    """A design file is missing, corrupt, from another version or incomplete."""


def robot_hash(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _plain(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def to_document(des: Design, report: dict | None = None) -> dict[str, Any]:
    d = des.robot.data
    return {
        "format": FORMAT,
        "generator": f"hamrgen {__version__}",
        "robot": {"name": des.robot.name, "toml": des.robot.text,
                  "toml_sha256": robot_hash(des.robot.text), "loop_hz": des.robot.loop_hz,
                  "electronics": {"bias_V": d["drive"]["bias_V"], "v_min_V": d["drive"]["v_min_V"],
                                  "v_max_V": d["drive"]["v_max_V"], "dac_bits": d["drive"]["dac_bits"],
                                  "dac_full_scale_V": d["drive"]["dac_full_scale_V"],
                                  "adc_bits": d["adc"]["bits"], "adc_full_scale_V": d["adc"]["full_scale_V"]}},
        "options": _plain(des.options),
        "calibration": _plain(des.calibration),
        "models": _plain(des.models),
        "estimators": _plain(des.estimators),
        "controllers": _plain(des.controllers),
        "ff_models": _plain(des.ff_models),
        "references": {k: {"spec": _plain(r.spec), "x_ref": _plain(r.x_ref),
                           "leg_xz_m": _plain(r.leg_xz_m), "phase_offsets": list(r.phase_offsets)}
                       for k, r in sorted(des.references.items())},
        # solver wall time is a measurement, not design: it goes to the report only
        "feedforward": {k: [{**_plain(f), "solve_s": 0.0} for f in v]
                        for k, v in sorted(des.feedforward.items())},
        "report": _plain(report or {}),
    }


def save(des: Design, path: str | Path, report: dict | None = None) -> None:
    """Write the design atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    text = json.dumps(to_document(des, report), sort_keys=True, allow_nan=False) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _arr(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _build(cls, data: dict, arrays: tuple[str, ...] = ()) -> Any:
    kw = {f.name: data[f.name] for f in dataclasses.fields(cls)}
    for a in arrays:
        kw[a] = _arr(kw[a])
    return cls(**kw)


def load(path: str | Path) -> tuple[Design, dict]:
    """Read a design file; returns (design, report). Raises :class:`DesignFileError`."""
    path = Path(path)
    if not path.is_file():
        raise DesignFileError(f"{path}: no such design file; create it with `hamrgen design --out {path}`")
    try:
        doc = json.loads(path.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DesignFileError(f"{path}: not a readable design file ({exc}); re-create it with "
                              "`hamrgen design`") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise DesignFileError(f"{path}: design format {got!r} is not {FORMAT!r} (written by "
                              f"another hamrgen version?); re-create it with `hamrgen design`")
    try:
        robot = parse(doc["robot"]["toml"], f"{path} (embedded robot)")
        if robot_hash(robot.text) != doc["robot"]["toml_sha256"]:
            raise DesignFileError(f"{path}: the embedded robot description does not match its "
                                  "hash: the file was edited or corrupted")
        opts = doc["options"]
        options = DesignOptions(**{k: tuple(v) if isinstance(v, list) else v for k, v in opts.items()})
        cal = [_build(ChannelCalibration, c) for c in doc["calibration"]]
        models = [_build(TransmissionModel, m, ("A", "B", "W")) for m in doc["models"]]
        ests = [_build(Estimator, e, ("A", "B", "H", "D", "K", "W", "N", "P")) for e in doc["estimators"]]
        ctls = [_build(Controller, c, ("L", "S", "Q", "R")) for c in doc["controllers"]]
        ffms = [_build(FeedforwardModel, f, ("A", "B", "Gamma", "lag_a", "lag_b")) for f in doc["ff_models"]]
        des = Design(robot, options, cal, models, ests, ctls, ffms)
        for key, r in doc["references"].items():
            des.references[key] = Reference(GaitSpec(**r["spec"]), _arr(r["x_ref"]),
                                            _arr(r["leg_xz_m"]), tuple(r["phase_offsets"]))
        for key, ffs in doc["feedforward"].items():
            des.feedforward[key] = [_build(Feedforward, f, ("cmd_V", "x_model")) for f in ffs]
    except DesignFileError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise DesignFileError(f"{path}: design file is incomplete or corrupted ({type(exc).__name__}: "
                              f"{exc}); re-create it with `hamrgen design`") from None
    return des, doc.get("report", {})


def process_model(des: Design, leg: str) -> control.StateSpace:
    """Identified process model of one leg as a discrete python-control StateSpace.

    States [q_s, qdot_s, q_l, qdot_l] (m, m/s), inputs actuator voltages minus u_0 (V),
    outputs the states (C = I), sample time the loop period.
    """
    m = des.models[des.robot.legs.index(leg)]
    return control.ss(m.A, m.B, np.eye(4), np.zeros((4, 2)), m.h_s)


def estimator_model(des: Design, leg: str) -> control.StateSpace:
    """Augmented estimator plant (A, [B, 0], H, [0, D]) of one leg as a StateSpace.

    Inputs: (V_{k-1} + V_k)/2 - u_0 (2), then the measurement inputs u (10); outputs V^m (2).
    """
    e = des.estimators[des.robot.legs.index(leg)]
    B = np.hstack([e.B, np.zeros((6, e.D.shape[1]))])
    D = np.hstack([np.zeros((2, 2)), e.D])
    return control.ss(e.A, B, e.H, D, des.robot.period_s)
