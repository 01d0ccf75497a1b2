"""The stop guard (``--stop-guard lift``) against the paper's law on the default robot
and the variant family: the table of docs/design.md, "The stop guard" ("Across the variant
family"). Not a test.

Each robot is designed with ``hamrgen design --stop-guard off`` (the paper's law; reused
from ``--work`` when there). The guarded design is the same design with ``stop_guard =
"lift"``, reusing its identification and tuning, so the two differ by the guard alone. Every run is the compiled
firmware in charge of the whole robot (``hamrgen.whole.run``, the twin check left out for
speed: the firmware is the compiled C either way). Per robot, law and reference: the worst
of the seeds' E_track % from 0.2 s ; over the last 15 strides, and on the pronk the
longest hold past a hard stop.

Run: PYTHONPATH=. python benchmarks/stop_guard_variants.py [--robots default,noise3,...]
         [--refs pronk-10,...] [--seeds 0,1,2] [--seconds 3] [--work DIR]
         [--guard-refs pronk-10Hz] [--guard-only]
(the six variants of the docs' table, 6 references, 3 seeds: about 15 minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
from pathlib import Path

from hamrgen.design import artifact
from hamrgen.design.pipeline import design
from hamrgen.design.references import parse_reference_key, reference_key
from hamrgen.errors import DesignError
from hamrgen.robot.load import embedded_text
from hamrgen.robot.variants import apply, family
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, run
from hamrgen.whole.validation import parallel_map
from hamrgen.workspace import load_design

ROBOTS = "noise3,adc10,chassis15,floor4x,mu03,slope5"
REFS = "pronk-10,pronk-20,pronk-30,trot-10,trot-30,trot-50"


def _load(path: Path):
    des = load_design(path)
    return des[0] if isinstance(des, tuple) else des


def designs(name: str, work: Path, guard_refs: tuple[str, ...] = ()) -> tuple[Path, Path]:
    """(the law's design, the guarded one) of robot ``name`` ("default" or a variant); the
    guard on the references ``guard_refs`` alone (empty: every reference)."""
    folder = work / name
    folder.mkdir(parents=True, exist_ok=True)
    tag = "guarded" + "".join(f"-{k}" for k in guard_refs)
    law, guarded = folder / "design.json", folder / tag / "design.json"
    if not law.exists():
        variants = {v.name: v for v in family()}
        text = embedded_text("hamr") if name == "default" else apply(embedded_text("hamr"), variants[name])
        (folder / "robot.toml").write_text(text)
        # the paper's law (the default, auto, would choose a guard from the robot's runs)
        subprocess.run([sys.executable, "-m", "hamrgen", "design", "--robot", str(folder / "robot.toml"),
                        "--stop-guard", "off", "--out", str(law), "--quiet"], check=True)
    if not guarded.exists():
        des = _load(law)
        opt = {"stop_guard": "lift", "stop_guard_refs": guard_refs}
        new = design(des.identification, dataclasses.replace(des.options, **opt),
                     des.reference_set, reuse=des, tuning=getattr(des, "tuning", None),
                     requested=dataclasses.replace(des.requested, **opt))
        guarded.parent.mkdir(parents=True, exist_ok=True)
        artifact.save(new, guarded, {})
    return law, guarded


def one(job):
    path, gait, freq, seed, seconds = job
    r = run(_load(path), RunSpec(gait, freq, seconds=seconds, seed=seed), allow_hard_stop=True,
            check_twin=False)
    tr = r.trajectory
    t = tr["t_s"]
    last = round(float(t[-1]) - 15 / freq - 0.01, 2)
    first, end = (float(window_cycle_metric(tr["q_m"], tr["q_ref_m"], tr["q_ref_m"], t, freq, w, 15).max())
                  for w in (0.2, last))
    hs = r.metrics["hard_stop"]
    return first, end, (hs["held_s"] * 1e3 if hs else 0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", default=ROBOTS)
    ap.add_argument("--refs", default=REFS)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--work", type=Path, default=None, help="designs kept here (default: a temporary folder)")
    ap.add_argument("--guard-refs", default="", metavar="REFS",
                    help="the guard on these references alone (stop_guard_refs; default: every one)")
    ap.add_argument("--guard-only", action="store_true", help="the guarded design's rows alone")
    a = ap.parse_args()
    try:
        refs = [parse_reference_key(r) for r in a.refs.split(",")]
        guard_refs = tuple(reference_key(g, f) for g, f in (parse_reference_key(r)
                                                       for r in a.guard_refs.split(",") if r))
    except DesignError as exc:
        ap.error(str(exc))
    seeds = [int(s) for s in a.seeds.split(",")]
    with tempfile.TemporaryDirectory(prefix="hamr-guard-") as tmp:
        work = a.work or Path(tmp)
        print("| robot | law | " + " | ".join(f"{g} {f:g}" for g, f in refs) + " |")
        print("|---|---|" + "---|" * len(refs), flush=True)
        for name in a.robots.split(","):
            pair = list(zip(("the law", "guard" + (f" on {', '.join(guard_refs)}" if guard_refs else "")),
                            designs(name, work, guard_refs)))
            for law, path in pair[1:] if a.guard_only else pair:
                jobs = [(path, g, f, s, a.seconds) for g, f in refs for s in seeds]
                res = list(parallel_map(one, jobs, 2))
                cells = []
                for i, (g, f) in enumerate(refs):
                    mine = res[i * len(seeds):(i + 1) * len(seeds)]
                    cell = f"{max(x[0] for x in mine):.1f} ; {max(x[1] for x in mine):.1f}"
                    cells.append(cell + (f", {max(x[2] for x in mine):.1f} ms" if g == "pronk" else ""))
                print(f"| {name} | {law} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
