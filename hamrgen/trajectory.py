"""The trajectory file: what ``hamrgen simulate`` writes and what a rig recording provides.

One NPZ file (``numpy.savez_compressed``) holds one run of one robot at the loop rate.
Row ``k`` is tick ``k`` at ``t_s[k] = k / loop_hz``: the ADC sample taken at ``t_k``, the
DAC command the firmware answered with (held over ``[t_k, t_k+1)``) and, where known, the
ground truth at ``t_k``. Channels are ordered FL.swing, FL.lift, FR.swing, FR.lift,
RL.swing, RL.lift, RR.swing, RR.lift. Full description: ``docs/trajectory-format.md``.

Required arrays: ``t_s`` (T,), ``dac_counts``, ``adc_vm_counts``, ``adc_v_counts``
(T, 8) integers. Optional ground truth: ``q_m``, ``qdot_m_per_s`` (T, 8); ``leg_xz_m``
(T, 4, 2); ``foot_m``, ``contact_force_N`` (T, 4, 3). ``meta`` is a JSON string with
``format``, ``robot`` (name), ``robot_toml`` (the description's text), ``loop_hz``,
``dac_lsb_V``, ``adc_lsb_V``, ``channels`` and free-form ``experiment`` details.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hamrgen.atomic import write_atomic
from hamrgen.errors import TrajectoryError
from hamrgen.robot.shape import N_CHANNELS, N_LEGS

FORMAT = "hamrgen.trajectory/1"
REQUIRED_INT = ("dac_counts", "adc_vm_counts", "adc_v_counts")
TRUTH_SHAPES: dict[str, tuple[int, ...]] = {
    "q_m": (N_CHANNELS,), "qdot_m_per_s": (N_CHANNELS,),
    "leg_xz_m": (N_LEGS, 2), "foot_m": (N_LEGS, 3), "contact_force_N": (N_LEGS, 3),
}


@dataclass
class Trajectory:
    """One run at the loop rate (see the module docstring for every array)."""

    t_s: np.ndarray
    dac_counts: np.ndarray
    adc_vm_counts: np.ndarray
    adc_v_counts: np.ndarray
    meta: dict[str, Any]
    truth: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_ticks(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def loop_hz(self) -> float:
        return float(self.meta["loop_hz"])


def save(traj: Trajectory, path: str | Path) -> None:
    """Write ``traj`` to ``path`` atomically (a temporary file in the same folder, renamed)."""
    path = Path(path)
    meta = dict(traj.meta)
    meta["format"] = FORMAT
    arrays: dict[str, np.ndarray] = {
        "t_s": traj.t_s, "dac_counts": traj.dac_counts, "adc_vm_counts": traj.adc_vm_counts,
        "adc_v_counts": traj.adc_v_counts, "meta": np.array(json.dumps(meta, sort_keys=True)),
    }
    arrays.update(traj.truth)
    write_atomic(path, lambda fh: np.savez_compressed(fh, **arrays))


def load(path: str | Path, require_truth: tuple[str, ...] = ()) -> Trajectory:
    """Read and validate a trajectory file; ``require_truth`` names truth arrays that must exist.

    Raises :class:`TrajectoryError` naming the file and the offending array.
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise TrajectoryError(f"{where}: no such trajectory file")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise TrajectoryError(f"{where}: not a readable NPZ trajectory file ({exc}); "
                              "write it with numpy.savez as docs/trajectory-format.md says") from None
    if "meta" not in data:
        raise TrajectoryError(f"{where}: missing 'meta' (JSON string); see docs/trajectory-format.md")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError as exc:
        raise TrajectoryError(f"{where}: 'meta' is not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise TrajectoryError(f"{where}: meta.format must be '{FORMAT}', got "
                              f"{meta.get('format') if isinstance(meta, dict) else meta!r}")
    lh = meta.get("loop_hz")
    if isinstance(lh, bool) or not isinstance(lh, (int, float)) or not np.isfinite(lh) or lh <= 0:
        raise TrajectoryError(f"{where}: meta.loop_hz must be a positive number, got {lh!r}")
    if "t_s" not in data:
        raise TrajectoryError(f"{where}: missing array 't_s'")
    t = np.asarray(data["t_s"], float)
    if t.ndim != 1 or t.size < 2:
        raise TrajectoryError(f"{where}: 't_s' must be a 1-D array of at least 2 ticks, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise TrajectoryError(f"{where}: 't_s' holds non-finite values")
    n = t.size
    if not np.allclose(np.diff(t), 1.0 / lh, rtol=1e-6, atol=1e-9):
        raise TrajectoryError(f"{where}: 't_s' is not uniformly spaced at 1/loop_hz = {1 / lh:g} s")
    out: dict[str, np.ndarray] = {}
    for key in REQUIRED_INT:
        if key not in data:
            raise TrajectoryError(f"{where}: missing array '{key}' ({n}, {N_CHANNELS}) of integer counts")
        a = data[key]
        if a.shape != (n, N_CHANNELS):
            raise TrajectoryError(f"{where}: '{key}' must have shape ({n}, {N_CHANNELS}), got {a.shape}")
        if a.dtype.kind not in "iu":
            raise TrajectoryError(f"{where}: '{key}' must hold integer counts, got dtype {a.dtype}")
        out[key] = a.astype(np.int32)
    truth: dict[str, np.ndarray] = {}
    for key, shape in TRUTH_SHAPES.items():
        if key not in data:
            continue
        a = np.asarray(data[key], float)
        if a.shape != (n, *shape):
            raise TrajectoryError(f"{where}: '{key}' must have shape {(n, *shape)}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = int(np.argmax(~np.isfinite(a).reshape(n, -1).all(axis=1)))
            raise TrajectoryError(f"{where}: '{key}' holds non-finite values (first at tick {bad})")
        truth[key] = a
    missing = [k for k in require_truth if k not in truth]
    if missing:
        raise TrajectoryError(f"{where}: needs ground-truth array(s) {', '.join(missing)} "
                              "(e.g. a fibre-optic or laser displacement measurement)")
    return Trajectory(t_s=t, meta=meta, truth=truth, **out)
