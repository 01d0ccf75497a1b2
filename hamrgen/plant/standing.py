"""Can the described body stand? Two static checks of a description's ``[body]``, made
before anything is built (``hamrgen robot show``, ``hamrgen build``):

* the feet reach the floor: at the height where the feet, legs at rest (u_0), touch a
  flat floor, the chassis' underside must be above it (else the chassis lies on the floor
  and the legs paddle in the air);
* the centre of mass is inside the support of the four feet at rest (else the body tips
  over before it takes a step; :mod:`hamrgen.plant.tipping`);
* the lifts can hold the body: standing on four feet, each leg's static share of the
  weight (the lever rule over the hips' fore-aft positions and the centre of mass) is a
  vertical force at the leg tip; through the transmission (the leg-tip map's lift
  Jacobian at rest) it asks its lift actuator for a force, and the actuator makes
  c0 N per volt. The volts that holds the leg at its rest height must be within the drive's
  headroom about u_0.

A failing check is a one-line :class:`~hamrgen.errors.RobotError` (exit 2, nothing written).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hamrgen.errors import RobotError
from hamrgen.plant.from_robot import transmission_params
from hamrgen.plant.mjcf import standing_height_m, total_mass_kg
from hamrgen.plant.params import N_STATES, PARAM_INDEX
from hamrgen.plant.tipping import support
from hamrgen.plant.transmission import expressions
from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import LEG_NAMES

G_M_PER_S2 = 9.81


def lift_ratio(robot: Robot, leg: str) -> float:
    """d(leg-tip height) / d(lift deflection) at rest, m/m (the transmission ratio)."""
    e = expressions()
    q = ca.SX.sym("q", 2)
    x = ca.vertcat(q[0], 0, q[1], 0, ca.SX.zeros(N_STATES - 4))
    xz = ca.substitute(ca.substitute(e.leg_xz_m, e.x, x), e.p,
                       ca.DM(transmission_params(robot, leg)))
    jac = ca.Function("J", [q], [ca.jacobian(xz, q)])
    return float(np.asarray(jac(np.zeros(2)))[1, 1])


def leg_loads_N(robot: Robot) -> dict[str, float]:
    """Each leg's static vertical share of the weight, standing on four feet (lever rule
    fore-aft over the hips, left and right halves equal)."""
    b = robot.data["body"]
    m = total_mass_kg(robot)
    x_com = b["chassis_com_m"][0]
    x = {leg: b["legs"][leg]["hip_position_m"][0] for leg in LEG_NAMES}
    x_front, x_rear = max(x.values()), min(x.values())
    if x_front - x_rear <= 0:
        raise RobotError(f"{robot.source}: [body.legs] hips all at one fore-aft position; the "
                         "body cannot stand")
    front = float(np.clip((x_com - x_rear) / (x_front - x_rear), 0.0, 1.0))
    n_front = sum(1 for v in x.values() if v == x_front) or 1
    n_rear = sum(1 for v in x.values() if v == x_rear) or 1
    out = {}
    for leg, xl in x.items():
        share = front / n_front if xl == x_front else (1 - front) / n_rear if xl == x_rear else 0.0
        out[leg] = share * m * G_M_PER_S2
    return out


def check_standing(robot: Robot) -> None:
    """Raise RobotError (one line) when the described body cannot stand; no [body]: nothing
    to check (a rig-only description)."""
    b = robot.data.get("body")
    if not b:
        return
    bottom_m = standing_height_m(robot) - b["chassis_size_m"][2] / 2
    if bottom_m <= 0:
        raise RobotError(
            f"{robot.source}: the feet do not reach the floor at u_0: with the legs at rest "
            f"the chassis' underside is {-bottom_m * 1e3:.2f} mm below the feet's lowest point "
            "(fix [body] chassis_size_m, [body.legs.*] hip_position_m or [legs.*] foot_offset_m)")
    sup = support(robot)
    edge, tip = min(sup.tip_deg.items(), key=lambda kv: kv[1])
    if tip <= 0.0:
        raise RobotError(
            f"{robot.source}: the body cannot stand: its centre of mass is past its {edge} "
            "feet, outside the support of the four feet at rest (fix [body] chassis_com_m "
            "or [body.legs.*] hip_position_m)")
    headroom_V = Board.of(robot).headroom_V
    loads = leg_loads_N(robot)
    for leg, share in standing_margins(robot).items():
        if share > 1.0:
            raise RobotError(
                f"{robot.source}: the lifts cannot hold the body: standing, leg {leg} carries "
                f"{loads[leg] * 1e3:.1f} mN, which asks its lift for {share * headroom_V:.0f} V "
                f"about u_0 against the drive's {headroom_V:.0f} V (lighten [body], or a "
                "stronger lift: force_per_volt_N_per_V)")


def standing_margins(robot: Robot) -> dict[str, float]:
    """Per leg: the lift volts that hold it standing (its weight share through the lift
    Jacobian, over c0), as a fraction of the drive's headroom about u_0."""
    headroom_V = Board.of(robot).headroom_V
    out = {}
    for leg, load_N in leg_loads_N(robot).items():
        c0 = transmission_params(robot, leg)[PARAM_INDEX["lift_c0_N_per_V"]]
        out[leg] = float(abs(lift_ratio(robot, leg)) * load_N / c0 / headroom_V)
    return out
