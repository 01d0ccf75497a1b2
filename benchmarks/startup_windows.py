"""The running robot's start-up: the worst channel's E_track over the paper's 15-stride
window started every 0.1 s from the enable, per seed, and one channel's stride-mean command
and error (its DC) beside the error's rms about that mean (its periodic part). It shows
whether a reference that fails the verdict's window from 0.2 s fails it for good or only
while its gait settles (docs/design.md, "The trot at 50 Hz: the gait's start-up").
``--gains`` also runs the same design with its LQR weights scaled (the identification,
references and feed-forward reused), first window ; last 15 strides. Not a test.

Run: PYTHONPATH=. python benchmarks/startup_windows.py --design build/hamr/design.json
         [--ref trot-50Hz] [--seconds 3] [--seeds 0,1,2] [--channel RL.lift]
         [--gains k_d*0.3,k_d*3,k_p*2,k_p*0.5]
(trot 50 Hz, 3 seeds, 3 s, the four gain variants: under a minute on 2 cores)
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from hamrgen.design.pipeline import design
from hamrgen.design.references import parse_reference_key
from hamrgen.errors import DesignError
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, run
from hamrgen.whole.validation import parallel_map
from hamrgen.workspace import load_design

STRIDES = 15          # the paper's window
STEP_S = 0.1          # window starts


def _design(path: str):
    des = load_design(path)
    return des[0] if isinstance(des, tuple) else des


def gain_factor(gain: str) -> tuple[str, float]:
    """("k_p" or "k_d", F > 0) of ``k_p*F`` / ``k_d*F``; ValueError otherwise."""
    name, _, factor = gain.partition("*")
    f = float(factor)
    if name not in ("k_p", "k_d") or not (math.isfinite(f) and f > 0):
        raise ValueError(gain)
    return name, f


def scaled(des, gain: str):
    """The design with ``k_p*F`` (k_d scaled with it: the derived ratio kept) or ``k_d*F``."""
    name, f = gain_factor(gain)
    o = des.options
    over = {"k_p": {"k_p": f * o.k_p, "k_d": f * o.k_d}, "k_d": {"k_d": f * o.k_d}}[name]
    return design(des.identification, dataclasses.replace(o, **over), des.reference_set, reuse=des)


def one(job) -> dict:
    path, gain, gait, freq, seed, seconds, ch = job
    des = _design(path)
    if gain != "nominal":
        des = scaled(des, gain)
    tr = run(des, RunSpec(gait, freq, seconds=seconds, seed=seed), allow_hard_stop=True,
             check_twin=False).trajectory
    t = tr["t_s"]
    span = STRIDES / freq + 2 * float(t[1] - t[0])
    starts = np.arange(0.0, float(t[-1]) - span, STEP_S)
    win = [float(window_cycle_metric(tr["q_m"], tr["q_ref_m"], tr["q_ref_m"], t, freq, s, STRIDES).max())
           for s in starts]
    last = math.floor(100 * (float(t[-1]) - span)) / 100
    end = float(window_cycle_metric(tr["q_m"], tr["q_ref_m"], tr["q_ref_m"], t, freq, last, STRIDES).max())
    e_um = 1e6 * (tr["q_ref_m"][:, ch] - tr["q_m"][:, ch])
    cmd_V = tr["fw_dac_counts"][:, ch] * des.board.dac_lsb_V
    ptp_um = 1e6 * float(np.ptp(tr["q_ref_m"][:, ch]))
    stride = np.floor(t * freq + 1e-9).astype(int)      # each tick's stride, by time
    strides = []
    for k in range(int(stride[-1])):                     # whole strides only
        at = stride == k
        strides.append((k / freq, float(cmd_V[at].mean()), float(e_um[at].mean()),
                        100 * float(np.std(e_um[at])) / ptp_um))
    first = float(window_cycle_metric(tr["q_m"], tr["q_ref_m"], tr["q_ref_m"], t, freq, 0.2, STRIDES).max())
    return {"starts": starts.tolist(), "windows": win, "first": first, "last": end, "strides": strides}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--ref", default="trot-50Hz")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--channel", default="RL.lift", help="LEG.swing or LEG.lift (default RL.lift)")
    ap.add_argument("--gains", default="", help="k_p*F,k_d*F,...: the same design with scaled weights")
    a = ap.parse_args()
    try:
        gait, freq = parse_reference_key(a.ref)
    except DesignError as exc:
        ap.error(str(exc))
    des = _design(a.design)
    leg, _, act = a.channel.partition(".")
    if leg not in des.robot.legs or act not in ("swing", "lift"):
        ap.error(f"--channel {a.channel!r}: write LEG.swing or LEG.lift, LEG one of {', '.join(des.robot.legs)}")
    ch = 2 * des.robot.legs.index(leg) + (act == "lift")
    try:
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError:
        ap.error(f"--seeds {a.seeds!r}: write whole numbers, e.g. 0,1,2")
    gains = ["nominal"] + [g for g in a.gains.split(",") if g]
    for g in gains[1:]:
        try:
            gain_factor(g)
        except ValueError:
            ap.error(f"--gains {g!r}: write k_p*F or k_d*F with F > 0, e.g. k_d*0.3")
    least = 0.2 + STRIDES / freq + 2 / des.robot.loop_hz
    if a.seconds < least:
        ap.error(f"--seconds {a.seconds:g}: the window from 0.2 s needs {STRIDES} strides after it: "
                 f"give at least {least:.3f} s at {freq:g} Hz")
    jobs = [(a.design, g, gait, freq, s, a.seconds, ch) for g in gains for s in seeds]
    res = list(parallel_map(one, jobs, 2))
    nominal = res[:len(seeds)]
    print(f"## {gait} {freq:g} Hz: worst channel E_track %, 15-stride windows from t (seeds {a.seeds})\n")
    print("| from | " + " | ".join(f"seed {s}" for s in seeds) + " |\n|---|" + "---|" * len(seeds))
    for i, s in enumerate(nominal[0]["starts"]):
        print(f"| {s:.1f} s | " + " | ".join(f"{r['windows'][i]:.1f}" for r in nominal) + " |")
    print(f"\n## {a.channel}, seed {seeds[0]}: per stride (every third)\n")
    print("| t | command mean V | error mean um | error rms about its mean, % of the stroke |\n|---|---|---|---|")
    for t0, c, e, ac in nominal[0]["strides"][::3]:
        print(f"| {t0:.2f} s | {c:.1f} | {e:+.1f} | {ac:.1f} |")
    print("\n## gains: worst of the seeds, E_track % from 0.2 s ; over the last 15 strides\n")
    print("| weights | E_track |\n|---|---|")
    for k, g in enumerate(gains):
        mine = res[k * len(seeds):(k + 1) * len(seeds)]
        print(f"| {g} | {max(r['first'] for r in mine):.1f} ; {max(r['last'] for r in mine):.1f} |")


if __name__ == "__main__":
    main()
