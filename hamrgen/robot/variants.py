"""A family of robots derived from a description by documented transformations.

Each :class:`Variant` edits the description's TOML text key by key (comments and the
provenance tags stay), so a variant is the default robot with a stated change: the
mechanics (stiffness, inertia, force coefficient by +-25 %, asymmetric legs), the
electronics (ADC 10-16 bits, bias 150-300 V, capacitance 7-16 nF, shunt 50-100 kOhm, ADC
noise x3) and the loop rate (2.5-5 kHz). ``benchmarks/robot_variants.py`` and the slow
test ``tests/test_robot_variants.py`` build them all.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from hamrgen.robot.shape import ACTUATOR_NAMES, LEG_NAMES



@dataclass(frozen=True)
class Edit:
    """``key`` in every table matching ``tables`` (a regex on the table name) is scaled by
    ``scale`` or set to ``value``."""

    tables: str
    key: str
    scale: float | None = None
    value: float | None = None


@dataclass(frozen=True)
class Variant:
    name: str
    description: str
    edits: tuple[Edit, ...]


def _number(text: str) -> float:
    return float(text.replace("_", ""))


def apply(text: str, variant: Variant) -> str:
    """The description ``text`` with ``variant``'s edits and its name."""
    out = re.sub(r'(?m)^name = "([^"]*)"', lambda m: f'name = "{m.group(1)}-{variant.name}"',
                 text, count=1)
    for e in variant.edits:
        out, n = _edit(out, e)
        if n == 0:
            raise ValueError(f"variant {variant.name}: no key {e.key} in tables {e.tables}")
    return out


def _edit(text: str, e: Edit) -> tuple[str, int]:
    pieces = re.split(r"(?m)^(\[[^\]\n]+\][^\n]*\n)", text)
    count = 0
    table = ""
    for i, piece in enumerate(pieces):
        m = re.match(r"\[([^\]]+)\]", piece)
        if m:
            table = m.group(1)
            continue
        if not re.fullmatch(e.tables, table):
            continue

        def repl(mm: re.Match) -> str:
            nonlocal count
            count += 1
            new = e.value if e.value is not None else _number(mm.group(2)) * e.scale
            return f"{mm.group(1)}{new!r}"
        pieces[i] = re.sub(rf"(?m)^({re.escape(e.key)} = )([-+0-9.eE_]+)", repl, piece)
    return "".join(pieces), count


LEG = rf"legs\.({'|'.join(LEG_NAMES)})"
ACT = rf"{LEG}\.({'|'.join(ACTUATOR_NAMES)})"


def _scaled(name: str, what: str, factor: float, keys: list[tuple[str, str]]) -> Variant:
    return Variant(name, f"{what} x{factor:g}", tuple(Edit(t, k, scale=factor) for t, k in keys))


STIFFNESS = [(ACT, "stiffness_N_per_m"), (LEG, "flexure_stiffness_swing_Nm_per_rad"),
             (LEG, "flexure_stiffness_lift_Nm_per_rad")]
INERTIA = [(LEG, "reflected_inertia_swing_kg"), (LEG, "reflected_inertia_lift_kg"),
           (LEG, "reflected_inertia_coupling_kg")]
FORCE = [(ACT, "force_per_volt_N_per_V")]


def family() -> list[Variant]:
    """The variant set (each the default robot with one documented change)."""
    out = [
        _scaled("stiff", "actuator and flexure stiffness", 1.25, STIFFNESS),
        _scaled("soft", "actuator and flexure stiffness", 0.75, STIFFNESS),
        _scaled("heavy", "reflected inertia", 1.25, INERTIA),
        _scaled("light", "reflected inertia", 0.75, INERTIA),
        _scaled("strong", "force per volt", 1.25, FORCE),
        _scaled("weak", "force per volt", 0.75, FORCE),
        Variant("asymmetric", "FL stiffness x1.25, RR stiffness x0.75, FR inertia x1.25, "
                "RL force per volt x0.8",
                (Edit(r"legs\.FL\.(swing|lift)", "stiffness_N_per_m", scale=1.25),
                 Edit(r"legs\.RR\.(swing|lift)", "stiffness_N_per_m", scale=0.75),
                 Edit(r"legs\.FR", "reflected_inertia_swing_kg", scale=1.25),
                 Edit(r"legs\.FR", "reflected_inertia_lift_kg", scale=1.25),
                 Edit(r"legs\.RL\.(swing|lift)", "force_per_volt_N_per_V", scale=0.8))),
    ]
    for bits in (10, 11, 14, 16):
        out.append(Variant(f"adc{bits}", f"ADC of {bits} bits", (Edit("adc", "bits", value=bits),)))
    for bias in (150.0, 300.0):
        fs = max(250.0, bias * 250.0 / 225.0)
        out.append(Variant(f"bias{bias:g}", f"bias {bias:g} V (drive range [0, V_b], DAC and "
                           f"ADC full scale {fs:g} V)",
                           (Edit("drive", "bias_V", value=bias), Edit("drive", "v_max_V", value=bias),
                            Edit("drive", "dac_full_scale_V", value=fs),
                            Edit("adc", "full_scale_V", value=fs))))
    for c in (7e-9, 16e-9):
        out.append(Variant(f"cap{c * 1e9:g}nF", f"effective actuator capacitance {c * 1e9:g} nF",
                           (Edit(ACT, "capacitance_F", value=c),)))
    for r in (50e3, 100e3):
        out.append(Variant(f"shunt{r / 1e3:g}k", f"shunt {r / 1e3:g} kOhm",
                           (Edit(ACT, "shunt_ohm", value=r),)))
    out.append(Variant("noise3", "ADC noise x3", (Edit(ACT, "adc_noise_vm_V", scale=3.0),
                                                  Edit(ACT, "adc_noise_v_V", scale=3.0))))
    out.append(Variant("loop5k", "loop rate 5 kHz (plant substeps halved: same integration step)",
                       (Edit("loop", "rate_Hz", value=5000.0), Edit("loop", "plant_substeps", value=2))))
    # robots that differ only in their body or their ground (issue 23: the rig-only design
    # does not see them; the whole-robot stage and the long runs do)
    out += [
        Variant("chassis15", "chassis mass x1.5", (Edit(r"body", "chassis_mass_kg", scale=1.5),)),
        Variant("slope5", "floor inclined 5 deg", (Edit("arena", "slope_deg", value=5.0),)),
        Variant("floor4x", "floor stiffness x4 (normal and tangential)",
                (Edit("arena", "normal_stiffness_N_per_m", scale=4.0),
                 Edit("arena", "tangential_stiffness_N_per_m", scale=4.0))),
        Variant("mu03", "floor friction 0.3", (Edit("arena", "friction_coefficient", value=0.3),)),
    ]
    return out


#: per-leg manufacturing factor on bender stiffness and force per volt (the reflected inertia
#: varies the other way, 2 - f), as tests/data/hamr_variant.toml
SPREAD_FACTORS = {"FL": 0.8, "FR": 1.2, "RL": 0.9, "RR": 1.1}


def manufacturing_spread() -> Variant:
    """The second robot of the sweep (the paper explored two robots): the default robot with
    tests/data/hamr_variant.toml's manufacturing spread (lift benders 40 % stiffer, legs
    +-20 % apart), applied to today's description rather than that file's older copy of it."""
    edits = [Edit(r"legs\.(FL|FR|RL|RR)\.lift", "stiffness_N_per_m", scale=1.4)]
    for leg, f in SPREAD_FACTORS.items():
        edits += [Edit(rf"legs\.{leg}\.(swing|lift)", "stiffness_N_per_m", scale=f),
                  Edit(rf"legs\.{leg}\.(swing|lift)", "force_per_volt_N_per_V", scale=f),
                  Edit(rf"legs\.{leg}", "reflected_inertia_swing_kg", scale=2 - f),
                  Edit(rf"legs\.{leg}", "reflected_inertia_lift_kg", scale=2 - f)]
    return Variant("spread", "lift benders x1.4; FL x0.8, FR x1.2, RL x0.9, RR x1.1 on bender "
                   "stiffness and force per volt, reflected inertia x(2 - f)", tuple(edits))
