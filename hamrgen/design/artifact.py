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
import gzip
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from hamrgen._version import __version__
from hamrgen.atomic import write_text
from hamrgen.design.controller import Controller
from hamrgen.design.estimator import Estimator
from hamrgen.design.feedforward import Feedforward
from hamrgen.design.pipeline import Design, DesignOptions, ReferenceSet, check_guarded_references
from hamrgen.design.references import GaitSpec, Reference
from hamrgen.errors import DesignError, UserError
from hamrgen.ident.calibration import ChannelCalibration
from hamrgen.ident.ffmodel import FeedforwardModel
from hamrgen.ident.identification import Identification, IdentOptions
from hamrgen.ident.model import TransmissionModel
from hamrgen.robot.board import Board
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


def _options(des: Design) -> dict[str, Any]:
    """The three option sets as one flat record (their field names do not overlap); the
    design options as requested (null: chosen for the robot, see "tuning")."""
    return {**_plain(des.identification.options), **_plain(des.requested or des.options),
            **_plain(des.reference_set)}


def to_document(des: Design, report: dict | None = None) -> dict[str, Any]:
    b = des.board
    return {
        "format": FORMAT,
        "generator": f"hamrgen {__version__}",
        "robot": {"name": des.robot.name, "toml": des.robot.text,
                  "toml_sha256": robot_hash(des.robot.text), "loop_hz": des.robot.loop_hz,
                  "electronics": _electronics(des.robot.data, b)},
        "options": _options(des),
        "tuning": {**_plain(des.tuning), "resolved": _plain(des.options)},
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


def _electronics(d: dict, b: Board) -> dict[str, Any]:
    return {"bias_V": b.bias_V, "v_min_V": b.v_min_V, "v_max_V": b.v_max_V,
            "dac_bits": b.dac_bits, "dac_full_scale_V": d["drive"]["dac_full_scale_V"],
            "adc_bits": b.adc_bits, "adc_full_scale_V": d["adc"]["full_scale_V"]}


def _split_options(opts: dict) -> tuple[IdentOptions, DesignOptions, ReferenceSet]:
    # (written before the learned term became the default: it did not learn)
    # (and before the stop guard: it had none)
    vals = {"learning": "off", "stop_guard": "off",
            **{k: tuple(v) if isinstance(v, list) else v for k, v in opts.items()}}
    sets = []
    for cls in (IdentOptions, DesignOptions, ReferenceSet):
        names = {f.name for f in dataclasses.fields(cls)}
        sets.append(cls(**{k: v for k, v in vals.items() if k in names}))
    known = {f.name for cls in (IdentOptions, DesignOptions, ReferenceSet) for f in dataclasses.fields(cls)}
    unknown = sorted(set(vals) - known)
    if unknown:
        raise KeyError(f"unknown options {', '.join(unknown)}")
    return sets[0], sets[1], sets[2]


def save(des: Design, path: str | Path, report: dict | None = None) -> None:
    """Write the design atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    text = json.dumps(to_document(des, report), sort_keys=True, allow_nan=False) + "\n"
    write_text(path, text)


def _arr(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _build(cls, data: dict, arrays: tuple[str, ...] = ()) -> Any:
    kw = {f.name: data[f.name] for f in dataclasses.fields(cls)}
    for a in arrays:
        kw[a] = _arr(kw[a])
    return cls(**kw)


def load(path: str | Path) -> tuple[Design, dict]:
    """Read a design file, gzip-compressed when its name ends in ``.gz``; returns (design,
    report). Raises :class:`DesignFileError`."""
    path = Path(path)
    if not path.is_file():
        raise DesignFileError(f"{path}: no such design file; create it with `hamrgen design --out {path}`")
    try:
        raw = path.read_bytes()
        if path.suffix == ".gz":          # a design kept compressed (tests/data's is)
            raw = gzip.decompress(raw)
        doc = json.loads(raw.decode("utf-8"))
    except (OSError, EOFError, gzip.BadGzipFile, UnicodeDecodeError, json.JSONDecodeError) as exc:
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
        ident_opts, requested, refset = _split_options(doc["options"])
        tuning = dict(doc.get("tuning", {}))
        resolved = tuning.pop("resolved", None)
        # designs written before the learned term became the default did not learn
        options = (DesignOptions(**{"k_i": 0.0, "learning": "off", "stop_guard": "off", **resolved})
                   if resolved is not None else requested)
        cal = tuple(_build(ChannelCalibration, c) for c in doc["calibration"])
        models = tuple(_build(TransmissionModel, m, ("A", "B", "W")) for m in doc["models"])
        ests = tuple(_build(Estimator, e, ("A", "B", "H", "D", "K", "W", "N", "P")) for e in doc["estimators"])
        # designs written before integral action have no Li: they are the k_i = 0 design
        ctls = tuple(_build(Controller, {"Li": np.zeros((2, 2)), **c}, ("L", "S", "Q", "R", "Li"))
                     for c in doc["controllers"])
        if "integral" not in (resolved or {}) and any(
                c.integrated == (0, 1) for c in ctls):
            # written before the option: integral action then integrated both actuators
            options = dataclasses.replace(options, integral="both")
        ffms = tuple(_build(FeedforwardModel, f, ("A", "B", "Gamma", "lag_a", "lag_b")) for f in doc["ff_models"])
        des = Design(Identification(robot, ident_opts, cal, models, ffms), options, refset, ests,
                     ctls, requested=requested, tuning=tuning)
        for key, r in doc["references"].items():
            des.references[key] = Reference(GaitSpec(**r["spec"]), _arr(r["x_ref"]),
                                            _arr(r["leg_xz_m"]), tuple(r["phase_offsets"]))
        for key, ffs in doc["feedforward"].items():
            des.feedforward[key] = [_build(Feedforward, f, ("cmd_V", "x_model")) for f in ffs]
        try:   # a hand-edited list would otherwise guard nothing, silently
            check_guarded_references(des.options, des.references)
        except DesignError as exc:
            raise DesignFileError(f"{path}: {exc}") from None
    except DesignFileError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise DesignFileError(f"{path}: design file is incomplete or corrupted ({type(exc).__name__}: "
                              f"{exc}); re-create it with `hamrgen design`") from None
    return des, doc.get("report", {})
