"""Render a validated robot description as TOML, with derived quantities as comments."""

from __future__ import annotations

import json
from typing import Any

from hamrgen.robot.load import Robot
from hamrgen.plant.body_modes import BODY_DYNAMICS_BAND_HZ, floating_base_modes
from hamrgen.plant.from_robot import transmission_params
from hamrgen.plant.linearize import resonances
from hamrgen.plant.mjcf import render_mjcf, total_mass_kg
from hamrgen.plant.standing import standing_margins


def _value(v: Any) -> str:
    if isinstance(v, str):
        # a JSON string literal is a valid TOML basic string (keep non-ASCII as is: TOML
        # has no surrogate-pair escapes)
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(data: dict[str, Any], comments: dict[str, list[str]] | None = None) -> str:
    """TOML text of a nested dict of scalars, lists and tables; ``comments`` maps a table's
    dotted name to comment lines written under its header."""
    comments = comments or {}
    lines: list[str] = []

    def emit(table: dict[str, Any], prefix: str) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        tables = {k: v for k, v in table.items() if isinstance(v, dict)}
        if prefix and (scalars or prefix in comments):
            lines.append(f"\n[{prefix}]")
            lines.extend(f"# {c}" for c in comments.get(prefix, []))
        for k, v in scalars.items():
            lines.append(f"{k} = {_value(v)}")
        for k, v in tables.items():
            emit(v, f"{prefix}.{k}" if prefix else k)

    emit(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def derived_comments(robot: Robot) -> dict[str, list[str]]:
    """Per-leg quantities that follow from the description (for reading, not for input)."""

    out: dict[str, list[str]] = {}
    vb = robot.data["drive"]["bias_V"]
    for leg in robot.legs:
        modes = resonances(transmission_params(robot, leg))
        text = ", ".join(f"{m.freq_Hz:.1f} Hz (zeta {m.damping:.3f})" for m in modes)
        out[f"legs.{leg}"] = [
            "derived: in-air modes of the plant linearised at u_0 with the drive circuit (DAC "
            f"command as input), not the identified V-input model's of report.md: {text}"]
        for act in ("swing", "lift"):
            a = robot.data["legs"][leg][act]
            c0, df = a["force_per_volt_N_per_V"], a["free_deflection_m"]
            out[f"legs.{leg}.{act}"] = [
                f"derived: alpha = 1/(2 c0) = {1 / (2 * c0):.1f} (m/s)/A; electrical stiffening "
                f"c0 V_b/(3 d_f) = {c0 * vb / (3 * df):.0f} N/m; R_s C = "
                f"{a['shunt_ohm'] * a['capacitance_F'] * 1e3:.2f} ms"]
    return out


def whole_robot_summary(robot: Robot) -> dict[str, Any]:
    """Derived whole-robot figures for reports: mass, standing sag and the floating-base
    modes (heave, roll, pitch) against the paper's body-dynamics band."""
    bm = floating_base_modes(robot)
    return {
        "total_mass_kg": total_mass_kg(robot),
        "standing_height_m": bm.standing_height_m,
        "standing_sag_m": bm.sag_m,
        "body_dynamics_band_Hz": list(BODY_DYNAMICS_BAND_HZ),
        "floating_base_modes": [{"mode": m.name, "freq_Hz": m.freq_Hz, "damping": m.damping,
                                 "in_body_dynamics_band": m.in_body_band} for m in bm.modes],
        "summary": bm.summary(),
        "standing_drive_fraction": {k: float(v) for k, v in standing_margins(robot).items()},
    }


def body_comments(robot: Robot) -> dict[str, list[str]]:
    """``robot show``'s derived lines for ``[body]``: the floating-base modes."""
    w = whole_robot_summary(robot)
    return {"body": [
        f"derived: total mass {w['total_mass_kg'] * 1e3:.3f} g; standing on u_0 the chassis "
        f"sinks {w['standing_sag_m'] * 1e3:.3f} mm to {w['standing_height_m'] * 1e3:.3f} mm",
        "derived: floating-base modes, coupled whole-robot model linearised about standing "
        f"at u_0: {w['summary']}",
        "derived: standing on four feet, the lifts hold the legs at rest height with "
        f"{min(w['standing_drive_fraction'].values()) * 100:.0f}-"
        f"{max(w['standing_drive_fraction'].values()) * 100:.0f} % of the drive's headroom "
        "about u_0 (hamrgen.plant.standing)"]}


def render_mjcf_text(robot: Robot) -> str:
    """The MJCF of ``robot`` (``hamrgen robot mjcf``)."""
    return render_mjcf(robot)


def render(robot: Robot) -> str:
    """The resolved description as loadable TOML, headed by its source."""
    head = (f"# robot '{robot.name}' resolved from {robot.source}\n"
            "# (values validated and in SI units; lines starting 'derived:' are computed)\n\n")
    return head + to_toml(robot.data, {**derived_comments(robot), **body_comments(robot)})
