"""The body's weight on the stance legs, from the description (docs/design.md, "The body's
weight on the stance legs").

On the running robot the lifts carry the body. The paper's law has no term for it, and the
stance legs sag under the load (issue 23). What the description gives, with no tuned
constant:

* **How much.** Over a stride of a periodic gait the body's mean vertical momentum does not
  change, so the feet's vertical forces average m g over the stride (m: the description's
  total mass). The reference says which legs are down: a leg is in stance while its lift
  reference is at or below its rest height (the trot's S2 dip, the pronk's adduction).
  Where any leg is down, the legs down share W = m g / f_s, f_s the fraction of the stride
  with a leg down (1 for the trot, about S3 for the pronk, which flies the rest).
* **Which leg.** The lever rule over the hips' fore-aft positions and the centre of mass:
  the least-norm vertical forces of the legs down that carry W and its pitch moment
  (:func:`hamrgen.plant.standing.leg_loads_N` is its four-legged case).
* **On which actuator.** A vertical force F at the leg tip is the force J^T (0, F) on the
  two actuators, J the leg-tip map's Jacobian at the reference (the design's own
  kinematics).
* **In volts.** The piezo's force per volt and its current per velocity are one coupling
  (reciprocity): c0 = 1 / alpha, with alpha from the rest calibration. So the load is
  J^T (0, F) alpha volts at the drive, in the identified model's input.

This is the load's stride-mean shape; it leaves out the landing's impact, which depends on
the body's motion (the firmware has no body sensor). :func:`stance_load_V` gives it per
leg on a feed-forward grid; ``hamrgen.design.pipeline.drive_limit`` uses it to tell
whether the drive can carry the body at the reference at all (report.md, Physical limits),
and ``benchmarks/stance_load.py`` measures the feed-forward solved with it on the running
robot.
"""

from __future__ import annotations

import numpy as np

from hamrgen.design.references import Kinematics, Reference, leg_shape
from hamrgen.ident.identification import Identification
from hamrgen.plant.mjcf import total_mass_kg
from hamrgen.plant.standing import G_M_PER_S2

#: a lift reference this far (normalised shape units) above rest still counts as down
STANCE_TOLERANCE = 1e-9


def stance_mask(ref: Reference, n: int) -> np.ndarray:
    """(4 legs, 4 legs, n) bool: ``m[i, j, k]``: leg j is down at tick k of leg i's own
    stride (the feed-forward grid is in each leg's own phase; leg j is then at
    k / n - off_i + off_j)."""
    ph = np.arange(n) / n
    off = ref.phase_offsets
    return np.array([[leg_shape(ref.spec, ph - off[i] + off[j])[:, 1] <= STANCE_TOLERANCE
                      for j in range(len(off))] for i in range(len(off))])


def supported_fraction(ref: Reference, n: int = 1000) -> float:
    """The fraction of the stride with a leg down (1: the body never flies, the trot;
    about S3 for the pronk)."""
    return float(stance_mask(ref, n)[0].any(axis=0).mean())


def stance_forces_N(robot, ref: Reference, n: int) -> np.ndarray:
    """(4, n): each leg's vertical foot force at the ``n`` ticks of its own stride, N."""
    b = robot.data["body"]
    x_hip = np.array([b["legs"][leg]["hip_position_m"][0] for leg in robot.legs])
    x_com = float(b["chassis_com_m"][0])
    mask = stance_mask(ref, n)
    # the gait's fraction of the stride with a leg down (the same from every leg's phase)
    f_down = supported_fraction(ref, n)
    if f_down == 0.0:
        return np.zeros((len(robot.legs), n))
    weight = total_mass_kg(robot) * G_M_PER_S2 / f_down
    out = np.zeros((len(robot.legs), n))
    for i in range(len(robot.legs)):
        for k in range(n):
            down = np.flatnonzero(mask[i, :, k])
            if down.size == 0 or i not in down:
                continue
            # least-norm forces of the legs down: sum F = W, sum F x = W x_com
            a = np.vstack([np.ones(down.size), x_hip[down]])
            f = np.linalg.lstsq(a, np.array([weight, weight * x_com]), rcond=None)[0]
            f = np.clip(f, 0.0, None)
            f *= weight / f.sum() if f.sum() > 0 else 0.0
            out[i, k] = f[list(down).index(i)]
    return out


def stance_load_V(robot, ident: Identification, ref: Reference, n: int) -> list[np.ndarray]:
    """Per leg (n, 2): the body's weight on its two actuators at the ``n`` ticks of its own
    stride, as drive volts in the identified model's input (positive: as a positive
    drive). The feed-forward that holds the reference against it drives that much less."""
    forces = stance_forces_N(robot, ref, n)
    out = []
    for i, leg in enumerate(robot.legs):
        kin = Kinematics(robot, leg)
        x = ref.stride_ticks(i, n)
        jac = np.array([kin.jacobian(x[k, [0, 2]]) for k in range(n)])
        alpha = np.array([c.alpha_m_per_s_per_A for c in ident.leg_calibration(i)])
        # J^T (0, F): the vertical force's generalised force on (swing, lift)
        out.append(jac[:, 1, :] * forces[i][:, None] * alpha)
    return out
