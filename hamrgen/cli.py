"""The ``hamrgen`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from hamrgen import __version__
from hamrgen.errors import UserError

ROBOT_HELP = ("robot description TOML file, or the name of an embedded robot "
              "(default: the embedded 'hamr')")


def _progress(quiet: bool, label: str):
    """Progress printer for long runs: a live line on a terminal, quarters otherwise."""
    if quiet:
        return None
    tty = sys.stderr.isatty()
    last = [-1]

    def report(done: int, total: int) -> None:
        pct = 100 * done // total
        if not tty and pct // 25 == last[0]:
            return
        last[0] = pct // 25
        end = "\r" if tty and done < total else "\n"
        print(f"{label}: {pct:3d}% ({done}/{total} ticks)", end=end, file=sys.stderr, flush=True)
    return report


def cmd_robot_show(args: argparse.Namespace) -> int:
    from hamrgen.robot.load import load
    from hamrgen.robot.show import render

    sys.stdout.write(render(load(args.robot)))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from hamrgen.atomic import staged
    from hamrgen.plots import plot_trajectory
    from hamrgen.robot.load import load
    from hamrgen.simulate import open_loop_sine
    from hamrgen.trajectory import save

    out = Path(args.out)
    if out.suffix != ".npz":
        raise UserError(f"--out {out}: the trajectory file must end in .npz")
    if out.is_dir():
        raise UserError(f"--out {out}: is a directory; give a file name ending in .npz")
    robot = load(args.robot)
    traj = open_loop_sine(robot, args.freq, args.amplitude_um * 1e-6, args.seconds,
                          contact=args.contact, seed=args.seed,
                          progress=_progress(args.quiet, "simulate"))
    png = out.with_suffix(".png")
    with staged([out, png]) as (tmp_npz, tmp_png):
        save(traj, tmp_npz)
        plot_trajectory(traj, tmp_png)
    if not args.quiet:
        q = traj.truth["q_m"]
        print(f"wrote {out} ({traj.n_ticks} ticks at {traj.loop_hz:g} Hz) and {png}")
        print(f"peak-to-peak deflection: swing {np.ptp(q[:, 0::2], axis=0).mean() * 1e6:.1f} um, "
              f"lift {np.ptp(q[:, 1::2], axis=0).mean() * 1e6:.1f} um (mean over legs)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="hamrgen",
        description="From a HAMR robot description to trusted on-board estimator and "
                    "controller firmware.")
    ap.add_argument("--version", action="version", version=f"hamrgen {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    robot = sub.add_parser("robot", help="inspect robot descriptions")
    rsub = robot.add_subparsers(dest="robot_command", metavar="SUBCOMMAND")
    rsub.required = True
    show = rsub.add_parser("show", help="print the resolved (validated) robot description")
    show.add_argument("--robot", default=None, metavar="FILE", help=ROBOT_HELP)
    show.set_defaults(func=cmd_robot_show)

    sim = sub.add_parser(
        "simulate", help="open-loop sinusoidal drive of the simulated robot",
        description="Drive all 8 actuators with u_0 + a sin(2 pi f t) (lift leading swing by "
                    "90 deg) and write the run as a trajectory file (NPZ, "
                    "docs/trajectory-format.md) plus a PNG plot beside it.")
    sim.add_argument("--robot", default=None, metavar="FILE", help=ROBOT_HELP)
    sim.add_argument("--freq", type=float, required=True, metavar="HZ", help="drive frequency")
    sim.add_argument("--amplitude-um", type=float, default=100.0, metavar="A",
                     help="nominal actuator deflection amplitude in um (default 100)")
    sim.add_argument("--contact", action="store_true", help="ground contact on")
    sim.add_argument("--seconds", type=float, default=1.0, metavar="S",
                     help="simulated duration (default 1 s)")
    sim.add_argument("--seed", type=int, default=0, help="ADC noise seed (default 0)")
    sim.add_argument("--out", required=True, metavar="FILE", help="trajectory file (.npz)")
    sim.add_argument("--quiet", action="store_true", help="no progress or summary output")
    sim.set_defaults(func=cmd_simulate)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except UserError as exc:
        print(f"hamrgen: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("hamrgen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
