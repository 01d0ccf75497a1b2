"""The ground as a stated uncertainty: the plausible ends of the whole-robot floor.

The floor of the whole-robot simulation (``[arena]``, docs/robot-format.md) is card stock
in the paper ("running on a card-stock surface": the caption of its controller-performance
figure, ``fig:cont_performance``), but the
contact's parameters are not measured: the friction coefficient is bracketed by the HAMR
group's own simulations and by published paper-friction figures, the normal stiffness and
damping, normal and tangential, are estimates (docs/robot-format.md, "[arena]", gives each key's sources and the
reasoning for its range). :func:`ground_range` states that uncertainty as data: per
``[arena]`` key a low, nominal and high value, and :meth:`GroundRange.robot_at` gives the
description with its floor at one end, which any whole-robot run takes as its robot.

Two ends, not a sweep per key: ``low`` moves every ranged key to its low value together (a
soft, lightly damped, slippery floor), ``high`` to its high value (a stiff, more damped,
grippier floor). ``hamrgen build`` runs the closed-loop gaits on both and reports their
metrics beside the nominal (docs/sil.md, "Whole robot").

A description may state its own range with the optional ``[arena]`` keys
``friction_coefficient_range``, ``normal_stiffness_range_N_per_m`` and
``normal_damping_range_Ns_per_m`` (``[low, high]``; the loader checks low <= nominal <= high).
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass

from hamrgen.robot.load import ARENA_RANGES, Robot, parse

#: the two ends of the range, beside the description's own (nominal) floor
ENDS = ("low", "high")
COLUMNS = ("low", "nominal", "high")

#: the friction coefficient's default range (absolute; widened to hold a nominal outside it).
#: Low: published static friction of everyday objects on paper, 0.28-0.49 (hypertextbook,
#: "Coefficients of Friction for Paper"); high: the HAMR group's simulations of the robot,
#: 0.51-1.0 (drake fork, Variational-Hamr branch: SimHueristicTraj.m ``MU = 0.51``,
#: dev/hamr_viz.m ``options.mu = 0.6``, contactConstraints.m 0.5-1.0 over its history, 0.9
#: at its last change). Neither is a measurement of HAMR's feet on the arena's card.
FRICTION_RANGE = (0.3, 0.9)
#: normal stiffness and damping: factors on the nominal [E]. The leg is ~9 N/m at the foot,
#: so the floor (500 N/m) is stiff against it at every end; a Hertz estimate of a 0.5 mm
#: sphere on card (a through-thickness modulus of 10-50 MPa [E]) gives ~1-3 kN/m under the
#: standing load, inside the x4 end; x0.25 is a floor as soft as a thick paper pad.
STIFFNESS_FACTORS = (0.25, 4.0)
DAMPING_FACTORS = (0.25, 4.0)

#: [arena] key -> the optional key that overrides its range
RANGE_KEYS = ARENA_RANGES
#: [arena] keys held at the nominal at both ends, and why
HELD = {
    "slope_deg": "a test condition, not an uncertainty",
}


@dataclass(frozen=True)
class KeyRange:
    """One ``[arena]`` key's plausible range."""

    key: str
    low: float
    nominal: float
    high: float
    basis: str          # where the range comes from: "description" or the default's reasoning

    def value(self, column: str) -> float:
        return {"low": self.low, "nominal": self.nominal, "high": self.high}[column]


@dataclass(frozen=True)
class GroundRange:
    """The floor's plausible range: per ranged ``[arena]`` key, low / nominal / high."""

    keys: tuple[KeyRange, ...]

    def __getitem__(self, key: str) -> KeyRange:
        for k in self.keys:
            if k.key == key:
                return k
        raise KeyError(key)

    def arena_at(self, column: str) -> dict[str, float]:
        """The ranged ``[arena]`` values at ``column`` (low, nominal or high)."""
        if column not in COLUMNS:
            raise ValueError(f"ground range: no end {column!r}; choose one of {', '.join(COLUMNS)}")
        return {k.key: k.value(column) for k in self.keys}

    def robot_at(self, robot: Robot, column: str) -> Robot:
        """``robot`` with its ``[arena]`` at ``column``: the TOML text's ``[arena]`` lines
        edited and parsed again (so the text states the floor that runs, and the result is
        validated like any description), named ``<name>-ground-<column>``. A description
        whose ``[arena]`` is not written one key per line gets the values in its data."""
        if column == "nominal":
            return robot
        values = self.arena_at(column)
        substeps = converged_substeps(robot, values)
        loop = ({} if substeps == robot.data["loop"]["whole_robot_substeps"]
                else {"whole_robot_substeps": substeps})
        text = _edit_table(robot.text, "arena", values)
        if text is not None and loop:
            text = _edit_table(text, "loop", loop)
        if text is not None:
            text = re.sub(r'(?m)^name = "([^"]*)"', lambda m: f'name = "{m.group(1)}-ground-{column}"',
                          text, count=1)
            out = parse(text, f"{robot.source} (ground {column})")
            if (all(out.data["arena"][k] == v for k, v in values.items())
                    and all(out.data["loop"][k] == v for k, v in loop.items())):
                return out
        data = copy.deepcopy(robot.data)
        data["arena"].update(values)
        data["loop"].update(loop)
        data["name"] = f"{robot.name}-ground-{column}"
        return Robot(data=data, source=f"{robot.source} (ground {column})", text=robot.text)

    def document(self) -> dict:
        return {"keys": {k.key: {"low": k.low, "nominal": k.nominal, "high": k.high,
                                 "basis": k.basis} for k in self.keys},
                "held": dict(HELD)}


#: the floor's keys that set the contact's fastest motion: its springs (a foot on a spring
#: floor moves at sqrt(k / m)) and its dampers (a foot on a damper settles in m / b)
STIFFNESS_KEYS = ("normal_stiffness_N_per_m", "tangential_stiffness_N_per_m")
DAMPING_KEYS = ("normal_damping_Ns_per_m", "tangential_damping_Ns_per_m")


def converged_substeps(robot: Robot, arena: dict[str, float]) -> int:
    """The whole robot's physics substeps per tick for ``robot`` on a floor with the
    ``[arena]`` values ``arena``: the description's own (its converged step on its own
    floor, docs/plant-model.md "The whole robot's step"), refined by as much as the new
    floor's fastest contact motion is faster than its own floor's: the square root of the
    stiffer spring's ratio, or the larger damper's ratio, whichever is larger; never
    fewer than the description's, never past the schema's 256. Measured on the default
    robot's floor at its high end (x4 both): the pronk at 30 Hz moved its E_cont 3.7
    points from 8 to 16 substeps and 6.2 from 16 to 32, and 0.8 from 32 to 64."""
    n0 = int(robot.data["loop"]["whole_robot_substeps"])
    a = robot.data["arena"]

    def ratios(keys):
        return [float(arena.get(k, a[k])) / float(a[k]) for k in keys if float(a[k]) > 0]
    factor = max([math.sqrt(r) for r in ratios(STIFFNESS_KEYS)] + ratios(DAMPING_KEYS) + [1.0])
    return int(min(256, max(n0, math.ceil(n0 * factor - 1e-9))))


def _edit_table(text: str, name: str, values: dict[str, float]) -> str | None:
    """``text`` with each key of ``values`` set in its ``[name]`` table (one ``key = value``
    line each, comments kept), or None when a key is not found there."""
    pieces = re.split(r"(?m)^(\[[^\]\n]+\][^\n]*\n)", text)
    table = ""
    found = set()
    for i, piece in enumerate(pieces):
        m = re.match(r"\[([^\]]+)\]", piece)
        if m:
            table = m.group(1).strip()
            continue
        if table != name:
            continue
        for key, v in values.items():
            piece, n = re.subn(rf"(?m)^({re.escape(key)}\s*=\s*)([-+0-9.eE_]+)",
                               lambda mm: f"{mm.group(1)}{v!r}", piece)
            if n:
                found.add(key)
        pieces[i] = piece
    return "".join(pieces) if found == set(values) else None


def _default(key: str, nominal: float) -> tuple[float, float, str]:
    if key == "friction_coefficient":
        lo, hi = FRICTION_RANGE
        return (min(lo, nominal), max(hi, nominal),
                "card stock: paper friction 0.28-0.49, the HAMR group's simulations 0.51-1.0")
    # the tangential stiffness and damping are the same card's under a sticking foot
    f = STIFFNESS_FACTORS if key.endswith("stiffness_N_per_m") else DAMPING_FACTORS
    return nominal * f[0], nominal * f[1], f"estimate: nominal x{f[0]:g} / x{f[1]:g}"


def ground_range(robot: Robot) -> GroundRange:
    """The plausible range of ``robot``'s floor: the description's own
    ``*_range`` keys where it states them, else the defaults above (docs/robot-format.md)."""
    arena = robot.data["arena"]
    keys = []
    for key, range_key in RANGE_KEYS.items():
        nominal = float(arena[key])
        if range_key in arena:
            lo, hi = (float(x) for x in arena[range_key])
            basis = f"description ([arena] {range_key})"
        else:
            lo, hi, basis = _default(key, nominal)
        keys.append(KeyRange(key, lo, nominal, hi, basis))
    return GroundRange(tuple(keys))


__all__ = ["ENDS", "COLUMNS", "KeyRange", "GroundRange", "ground_range", "RANGE_KEYS", "HELD",
           "converged_substeps",
           "FRICTION_RANGE", "STIFFNESS_FACTORS", "DAMPING_FACTORS"]
