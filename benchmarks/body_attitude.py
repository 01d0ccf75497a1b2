"""Could the firmware know its body's attitude? The legs' own estimates against the truth.

The firmware has no body sensor. Where all four feet are on the floor, the chassis' pitch
and roll are set by how far each leg tip sits below its hip, and the firmware estimates
each leg tip (its actuator estimate through the design's kinematics: RUN.npz
``leg_xz_hat_m``). This reads a ``hamrgen run`` trajectory and, over the ticks with every
foot down (and before any tip-over), fits the body's true pitch and roll against the
attitude the leg tips give: the front-rear and left-right differences of their heights
over the feet's spacing at rest. It prints the fit from the true leg tips (the geometry)
and from the estimated ones (what the firmware could use). With only a diagonal pair
down (the trot) the body's tilt about the line through those two feet leaves both legs
as they are, so no such attitude exists there. Not a test.

Run: PYTHONPATH=. python benchmarks/body_attitude.py RUN.npz [--robot ROBOT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hamrgen.plant.tipping import POLYGON, support
from hamrgen.robot.load import load
from hamrgen.robot.shape import LEG_NAMES


def euler_deg(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pitch and roll (degrees) of unit quaternions (T, 4), (w, x, y, z)."""
    w, x, y, z = q.T
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)))
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    return pitch, roll


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="RUN.npz of `hamrgen run` (RUN.json beside it)")
    ap.add_argument("--robot", default=None)
    a = ap.parse_args()
    d = dict(np.load(a.run))
    meta = Path(a.run).with_suffix(".json")
    tip = json.loads(meta.read_text()).get("tipped_over") if meta.is_file() else None
    sup = support(load(a.robot))
    feet = {leg: sup.feet_m[POLYGON.index(leg)] for leg in LEG_NAMES}
    span_x = np.mean([feet[g][0] for g in ("FL", "FR")]) - np.mean([feet[g][0] for g in ("RL", "RR")])
    span_y = np.mean([feet[g][1] for g in ("FL", "RL")]) - np.mean([feet[g][1] for g in ("FR", "RR")])
    t = d["t_s"]
    sel = d["in_contact"].all(axis=1)
    if tip:
        sel &= t < tip["t_s"]
    print(f"{a.run}: {int(sel.sum())} of {len(t)} ticks with all four feet down"
          + (f" before the tip-over at {tip['t_s']:.2f} s" if tip else ""))
    if sel.sum() < 10:
        print("too few ticks with every foot down to fit")
        return
    pitch, roll = euler_deg(d["body_quat"])
    idx = [LEG_NAMES.index(g) for g in ("FL", "FR", "RL", "RR")]
    for what, xz in (("true leg tips", d["leg_xz_m"]), ("estimated leg tips", d["leg_xz_hat_m"])):
        lz = xz[:, idx, 1]
        p_leg = np.degrees(np.arctan2(lz[:, :2].mean(1) - lz[:, 2:].mean(1), span_x))
        r_leg = np.degrees(np.arctan2(lz[:, [0, 2]].mean(1) - lz[:, [1, 3]].mean(1), span_y))
        for name, est, true in (("pitch", p_leg, pitch), ("roll", r_leg, roll)):
            e, b = est[sel], true[sel]
            k = np.polyfit(e, b, 1)
            res = b - np.polyval(k, e)
            print(f"  {what:18s} -> body {name}: correlation {np.corrcoef(e, b)[0, 1]:+.3f}, "
                  f"slope {k[0]:+.2f}, residual RMS {res.std():.2f} deg (the body's {name} "
                  f"varies {b.std():.2f} deg RMS)")


if __name__ == "__main__":
    main()
