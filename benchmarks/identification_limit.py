"""Where the linear model class limits the identification fit (prints tables; not a test).

Free-run fit 100 (1 - NRMSE) %, worst state and leg, on sines in air at 10-50 Hz:

1. the identified N4SID model and the plant's own V-input linearisation at rest
   (``hamrgen.plant.linearize.voltage_input_model``), at 150, 100 and 50 um. Where both
   are low, no linear model with the actuator voltages as inputs does better: the
   identification is not the limit.
2. the same models on a plant with one nonlinearity removed (the flexures' large-rotation
   stiffening, the benders' cubic stiffness, both), and that plant's amplitude dependence
   (first-harmonic gain at 150 um relative to 30 um, the plant check of the Foundation
   issue, which asks for >= 3 %). The linearisation at rest does not depend on these
   cubic terms, so the models are the same. No stiffening makes both >= 3 % and >= 80 %.
3. the identified model on the closed-loop trot and pronk runs in air (float loop, the
   design's references and feed-forward; the run's DAC stream replayed on the rig without
   noise): the operating conditions are harder than the sines, not easier.

Run: python benchmarks/identification_limit.py [--design D.json]   (about 2 minutes)
"""

from __future__ import annotations

import argparse
import re

import numpy as np

from hamrgen.design import artifact
from hamrgen.design.pipeline import design
from hamrgen.ident.fits import linearised_models, record_fits, sine_fits
from hamrgen.ident.identification import identify
from hamrgen.plant.drives import sine_gains, small_signal_drive_V
from hamrgen.plant.from_robot import robot_params
from hamrgen.robot.load import load, parse

FREQS_HZ = (10.0, 20.0, 30.0, 40.0, 50.0)
VARIANTS = {
    "as described": {},
    "flexure stiffening 0.8 /rad^2": {"flexure_stiffening_per_rad2": "0.8"},
    "no flexure stiffening": {"flexure_stiffening_per_rad2": "0.0"},
    "no bender cubic stiffness": {"stiffness_cubic_per_m2": "0.0"},
    "neither": {"flexure_stiffening_per_rad2": "0.0", "stiffness_cubic_per_m2": "0.0"},
}


def variant(robot, edits: dict[str, str]):
    text = robot.text
    for key, value in edits.items():
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text)
        if n == 0:
            raise SystemExit(f"robot description has no key {key}")
    return parse(text, f"{robot.name} ({', '.join(edits) or 'as described'})")


def worst_fits(des, robot, amplitude_m: float) -> tuple[list[float], list[float]]:
    models = {"identified": list(des.models),
              "linearisation": linearised_models(des.identification, robot)}
    ident, lin = [], []
    for f in FREQS_HZ:
        r = sine_fits(des.identification, robot, f, amplitude_m, models, noise=False)
        ident.append(min(float(v.min()) for v in r["identified"].values()))
        lin.append(min(float(v.min()) for v in r["linearisation"].values()))
    return ident, lin


def gain_change_percent(robot) -> float:
    """Largest |gain(150 um) / gain(30 um) - 1| over 10-50 Hz, swing and lift, leg FL."""
    p = robot_params(robot)[:1]
    sub = robot.data["loop"]["plant_substeps"]
    worst = 0.0
    for f in FREQS_HZ:
        v = np.concatenate([small_signal_drive_V(p, f, 30e-6), small_signal_drive_V(p, f, 150e-6)])
        g, _ = sine_gains(np.concatenate([p, p]), robot.period_s, sub, f, v)
        worst = max(worst, float(np.abs(100 * (g[1] / g[0] - 1)).max()))
    return worst


def gait_fits(des, gait: str) -> list[float]:
    from hamrgen.plant.drives import SETTLE_CYCLES
    from hamrgen.plant.electronics import Electronics
    from hamrgen.plant.record import record_drive
    from hamrgen.sil.experiments import run_experiment

    robot = des.robot
    el = Electronics.from_robot(robot)
    out = []
    for f in FREQS_HZ:
        if f"{gait}-{f:g}Hz" not in des.references:
            out.append(float("nan"))
            continue
        run = run_experiment(des, f, False, gait)
        tr = record_drive(robot, el.dac_to_volts(run.dac), noise=False)
        start = int(round(SETTLE_CYCLES / f * robot.loop_hz))
        fits = record_fits(des.identification, tr, list(des.models), start)
        out.append(min(float(v.min()) for v in fits.values()))
    return out


def row(label: str, values: list[float]) -> str:
    return f"{label:52}" + "".join(f"{v:8.1f}" for v in values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default=None, help="design file (default: design the embedded robot)")
    args = ap.parse_args()
    des = artifact.load(args.design)[0] if args.design else design(identify(load()))
    head = f"{'':52}" + "".join(f"{f:>5.0f} Hz" for f in FREQS_HZ)
    print("# 1. free-run fit %, worst state and leg, noise-free sines in air")
    print(head)
    for amp in (150e-6, 100e-6, 50e-6):
        ident, lin = worst_fits(des, des.robot, amp)
        print(row(f"{amp * 1e6:.0f} um  identified", ident))
        print(row(f"{amp * 1e6:.0f} um  plant's linearisation", lin), flush=True)
    print("\n# 2. 150 um, plant variants; last column: gain change 30 -> 150 um, %")
    print(head + "   gain %")
    for label, edits in VARIANTS.items():
        robot = variant(des.robot, edits)
        ident, lin = worst_fits(des, robot, 150e-6)
        g = gain_change_percent(robot)
        print(row(f"{label}: identified", ident) + f"{g:9.2f}")
        print(row(f"{label}: plant's linearisation", lin), flush=True)
    print("\n# 3. identified model on the closed-loop runs in air (worst state and leg)")
    print(head)
    for gait in des.reference_set.gaits:
        print(row(f"{gait}, closed loop", gait_fits(des, gait)), flush=True)


if __name__ == "__main__":
    main()
