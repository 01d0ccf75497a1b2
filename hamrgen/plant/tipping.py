"""When has the running robot tipped over? A static test of the description's body, applied
to a run's body pose.

The rest geometry (the feet at u_0 and the whole robot's centre of mass, in the chassis
frame) is rigid enough for this test: the legs' stroke is a fraction of a millimetre
against a support a few centimetres across. Turned with the chassis' orientation, the
robot is past its tipping point when the centre of mass projects outside the feet's
support polygon: gravity then turns it further over, the way it already leans, and a
robot with no body sensor does not bring it back. Upright on a flat floor the margin to
each edge gives the static tipping angle about it, atan(d / h), with d the centre of
mass's horizontal distance to the edge and h its height.

A body in flight (the pronk) may lean past the point for a moment. A tip-over is the
margin below zero on average over ``HOLD_TAU`` of the body's own tipping time,
sqrt(h / g) (the e-folding time of an inverted pendulum of height h about its edge): by
then a lean that gravity alone drives has grown e^3 = 20-fold. The figures come from the
description; none is tuned on the default robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hamrgen.plant.mjcf import leg_body_inertia, leg_side, standing_height_m
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import LEG_NAMES

G_M_PER_S2 = 9.81
#: how long past the tipping point, in the body's tipping time sqrt(h / g), is a tip-over
HOLD_TAU = 3.0
#: the support polygon's corners, in order around it (counter-clockwise from above)
POLYGON = ("FL", "RL", "RR", "FR")
#: the polygon's edges (POLYGON[i] -> POLYGON[i + 1]) by name
EDGES = ("left", "rear", "right", "front")


@dataclass(frozen=True)
class Support:
    """The robot's rest geometry in the chassis frame (the frame of ``body_quat``)."""

    feet_m: np.ndarray          # (4, 3) feet at rest, POLYGON order, chassis frame
    com_m: np.ndarray           # (3,) whole robot's centre of mass, chassis frame
    height_m: float             # the centre of mass's height above the floor, upright
    tip_deg: dict               # static tipping angle about each edge, upright, degrees

    @property
    def tau_s(self) -> float:
        """The body's tipping time, sqrt(h / g)."""
        return math.sqrt(self.height_m / G_M_PER_S2)

    @property
    def hold_s(self) -> float:
        return HOLD_TAU * self.tau_s


def support(robot: Robot) -> Support:
    """The rest geometry of ``robot``'s [body] (feet at u_0, legs' masses where the plant
    puts them)."""
    b = robot.data["body"]
    feet, masses, points = {}, [b["chassis_mass_kg"]], [np.asarray(b["chassis_com_m"], float)]
    for leg in LEG_NAMES:
        hip = np.asarray(b["legs"][leg]["hip_position_m"], float)
        t = robot.data["legs"][leg]["foot_offset_m"]
        tip = np.array([t[0], leg_side(leg) * t[1], t[2]], float)
        lam, _ = leg_body_inertia(robot, leg)
        masses.append(b["legs"][leg]["leg_mass_kg"])
        points.append(hip + lam * tip)
        feet[leg] = hip + tip
    feet_m = np.array([feet[leg] for leg in POLYGON])
    com = np.average(np.array(points), axis=0, weights=np.array(masses))
    h = standing_height_m(robot) + float(com[2])
    margins = _edge_margins(feet_m[:, :2], com[:2])
    tip = {e: round(math.degrees(math.atan2(max(d, 0.0), h)), 2) for e, d in zip(EDGES, margins)}
    return Support(feet_m, com, h, tip)


def _edge_margins(poly_xy: np.ndarray, p_xy: np.ndarray) -> np.ndarray:
    """Signed distance of ``p_xy`` (..., 2) inside each edge of the counter-clockwise
    polygon ``poly_xy`` (..., 4, 2): (..., 4), positive inside."""
    a = poly_xy
    e = np.roll(poly_xy, -1, axis=-2) - a
    n = np.linalg.norm(e, axis=-1)
    rel = p_xy[..., None, :] - a
    return (e[..., 0] * rel[..., 1] - e[..., 1] * rel[..., 0]) / n


def _rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate chassis-frame points ``v`` (k, 3) by each unit quaternion (T, 4): (T, k, 3)."""
    w, x, y, z = (quat_wxyz[:, i, None, None] for i in range(4))
    r = np.concatenate([
        np.concatenate([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], 2),
        np.concatenate([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], 2),
        np.concatenate([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], 2),
    ], 1)                                     # (T, 3, 3)
    return np.einsum("tij,kj->tki", r, v)


def tip_margin_m(sup: Support, quat_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per tick: the centre of mass's horizontal margin inside the turned support polygon
    (m, negative: past the tipping point) and the index of the edge it is nearest."""
    pts = _rotate(np.asarray(quat_wxyz, float), np.vstack([sup.feet_m, sup.com_m]))
    d = _edge_margins(pts[:, :4, :2], pts[:, 4, :2])   # (T, 4)
    k = np.argmin(d, axis=1)
    return d[np.arange(len(d)), k], k


def floor_normal(robot: Robot) -> np.ndarray:
    """The floor's unit normal (the arena's slope pitches it about y, as the plant does)."""
    s = math.radians(float(robot.data["arena"]["slope_deg"]))
    return np.array([-math.sin(s), 0.0, math.cos(s)])


def tilt_deg(quat_wxyz: np.ndarray, normal: np.ndarray | None = None) -> np.ndarray:
    """The chassis' tilt from upright on the floor: the angle of its z axis from the
    floor's normal (default: the vertical), degrees."""
    q = np.asarray(quat_wxyz, float)
    z_axis = _rotate(q, np.array([[0.0, 0.0, 1.0]]))[:, 0]
    n = np.array([0.0, 0.0, 1.0]) if normal is None else np.asarray(normal, float)
    return np.degrees(np.arccos(np.clip(z_axis @ n, -1.0, 1.0)))


def tipped_over(sup: Support, t_s: np.ndarray, quat_wxyz: np.ndarray,
                normal: np.ndarray | None = None) -> dict | None:
    """The first tip-over of a run: the centre of mass's margin inside the turned support
    polygon, averaged over ``sup.hold_s``, below zero. Averaged, because a robot that has
    fallen rests on its chassis' edge with the centre of mass just past its feet, where
    its still-moving legs rock it across the line and back; a lean past it in flight
    averages out. None: it never tipped over."""
    q = np.asarray(quat_wxyz, float)
    if len(t_s) < 2:
        return None
    margin, edge = tip_margin_m(sup, q)
    h = float(t_s[1] - t_s[0])
    n = max(1, int(math.ceil(sup.hold_s / h - 1e-9)))
    if len(margin) < n:
        return None
    mean = np.convolve(margin, np.ones(n) / n, mode="valid")   # mean[i]: ticks i .. i+n-1
    past = np.nonzero(mean < 0)[0]
    if not len(past):
        return None
    a = int(past[0])
    e = EDGES[int(np.bincount(edge[a:a + n], minlength=4).argmax())]
    return {"t_s": round(float(t_s[a]), 4), "edge": e,
            "tilt_deg": round(float(np.median(tilt_deg(q[a:a + n], normal))), 1),
            "limit_deg": sup.tip_deg[e], "margin_mm": round(float(mean[a:].min()) * 1e3, 2),
            "upright_at_end": bool(mean[-1] >= 0), "hold_s": round(sup.hold_s, 4)}


__all__ = ["Support", "support", "floor_normal", "tip_margin_m", "tilt_deg", "tipped_over", "HOLD_TAU"]
