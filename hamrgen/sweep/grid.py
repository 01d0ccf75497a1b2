"""The sweep's grid: robots x gaits x stride frequencies x shapes (S1, S2 | S3) x seeds.

The defaults are the paper's Table 1 exploration (hamr-parameters.md, "Gait grid"): S1 in
{50, 60, 70, 80} % T for both gaits, the trot's S2 in {-75, -50, -25, 0, 25} % A_L, the
pronk's S3 in {20, 35, 50, 65, 80} % T, f in {10, 20, 30, 40, 50} Hz; with two robots and one
seed, 400 trials. A :class:`Trial` is one whole-robot run; its :attr:`Trial.key` names it in
the database, so a re-run of the same grid finds what is done.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hamrgen.errors import UserError

GAITS = ("trot", "pronk")
DEFAULT_FREQS_HZ = (10.0, 20.0, 30.0, 40.0, 50.0)
DEFAULT_S1 = (50.0, 60.0, 70.0, 80.0)
DEFAULT_S2 = (-75.0, -50.0, -25.0, 0.0, 25.0)
DEFAULT_S3 = (20.0, 35.0, 50.0, 65.0, 80.0)
#: closed-loop trials, and the open-loop baselines run against the best of them
MODES = ("closed-loop", "open-loop coupled", "open-loop decoupled")


class SweepError(UserError):
    """A sweep that cannot be run as asked (exit 2)."""


@dataclass(frozen=True)
class Trial:
    """One whole-robot run of the sweep: a grid point, a seed and a mode."""

    robot: str                 # robot name (the design's robot is the plant)
    gait: str
    freq_Hz: float
    s1: float
    shape: float               # trot: S2 (% A_L); pronk: S3 (% T)
    seed: int = 0
    seconds: float | None = None   # None: settle + 15 measured strides (whole/run.py)
    mode: str = "closed-loop"
    origin: str = "grid"           # or the search that proposed it (optimise.py)

    @property
    def s2(self) -> float | None:
        return self.shape if self.gait == "trot" else None

    @property
    def s3(self) -> float | None:
        return self.shape if self.gait == "pronk" else None

    @property
    def open_loop(self) -> str | None:
        return None if self.mode == "closed-loop" else self.mode.split()[-1]

    @property
    def key(self) -> str:
        secs = "auto" if self.seconds is None else f"{self.seconds:g}s"
        shape = f"S2={self.shape:g}" if self.gait == "trot" else f"S3={self.shape:g}"
        tail = "" if self.origin == "grid" else f"/{self.origin}"
        return (f"{self.robot}/{self.gait}/{self.freq_Hz:g}Hz/S1={self.s1:g}/{shape}/"
                f"seed{self.seed}/{secs}/{self.mode}{tail}")


def _check_values(name: str, values: tuple[float, ...], lo: float, hi: float, meaning: str,
                  open_ends: bool) -> None:
    if not values:
        raise SweepError(f"{name}: empty; give at least one value (comma-separated)")
    for v in values:
        inside = (lo < v < hi) if open_ends else (lo <= v <= hi)
        if not math.isfinite(v) or not inside:
            rng = f"({lo:g}, {hi:g})" if open_ends else f"[{lo:g}, {hi:g}]"
            raise SweepError(f"{name} = {v:g}: {meaning} must be in {rng}; fix {name}")


@dataclass(frozen=True)
class Grid:
    """The sweep's axes (each non-empty); :meth:`trials` expands them, robot by robot."""

    robots: tuple[str, ...]
    gaits: tuple[str, ...] = GAITS
    freqs_Hz: tuple[float, ...] = DEFAULT_FREQS_HZ
    s1: tuple[float, ...] = DEFAULT_S1
    s2: tuple[float, ...] = DEFAULT_S2
    s3: tuple[float, ...] = DEFAULT_S3
    seeds: tuple[int, ...] = (0,)
    seconds: float | None = None

    def checked(self) -> "Grid":
        """The grid, or SweepError naming the first axis outside Table 1's meaning."""
        if not self.robots:
            raise SweepError("robots: empty; give at least one robot")
        if len(set(self.robots)) != len(self.robots):
            raise SweepError(f"robots: {', '.join(self.robots)}: a robot name appears twice; "
                             "give each robot once (names come from the descriptions)")
        return self.axes_checked()

    def axes_checked(self) -> "Grid":
        """:meth:`checked` without the robots (the CLI's check before it loads them)."""
        if not self.gaits:
            raise SweepError("gaits: empty; choose trot, pronk or both")
        for g in self.gaits:
            if g not in GAITS:
                raise SweepError(f"gaits: {g!r}: choose trot or pronk")
        _check_values("freqs", self.freqs_Hz, 0.0, 100.0, "the stride frequency (Hz)", True)
        # S1 is the retraction's share of the stride: 0 or 100 % leave no protraction
        _check_values("s1", self.s1, 0.0, 100.0, "the leg retraction period (% T)", True)
        if "trot" in self.gaits:
            _check_values("s2", self.s2, -100.0, 100.0, "the maximum leg adduction (% A_L)", False)
        if "pronk" in self.gaits:
            _check_values("s3", self.s3, 0.0, 100.0, "the leg adduction period (% T)", True)
        if not self.seeds:
            raise SweepError("seeds: empty; give at least one seed (e.g. 0)")
        if any(s < 0 for s in self.seeds):
            raise SweepError(f"seeds: {min(self.seeds)}: seeds must be >= 0")
        if self.seconds is not None and not (self.seconds > 0 and math.isfinite(self.seconds)):
            raise SweepError(f"seconds = {self.seconds:g}: give a positive simulated time")
        return self

    def shapes(self, gait: str) -> tuple[float, ...]:
        return self.s2 if gait == "trot" else self.s3

    def trials(self) -> list[Trial]:
        return [Trial(r, g, f, s1, sh, seed, self.seconds)
                for r in self.robots for g in self.gaits for f in self.freqs_Hz
                for s1 in self.s1 for sh in self.shapes(g) for seed in self.seeds]


def _parse_list(text: str, name: str, kind: type, what: str) -> tuple:
    out = []
    for item in text.split(","):
        if item.strip():
            try:
                out.append(kind(item))
            except ValueError:
                raise SweepError(f"{name} {text!r}: {item.strip()!r} is not {what}; give "
                                 f"comma-separated {what.split()[-1]}s") from None
    return tuple(out)


def parse_floats(text: str, name: str) -> tuple[float, ...]:
    """``"10,20, 30"`` -> (10.0, 20.0, 30.0); SweepError naming ``name`` on a bad item."""
    return _parse_list(text, name, float, "a number")


def parse_ints(text: str, name: str) -> tuple[int, ...]:
    return _parse_list(text, name, int, "an integer")


__all__ = ["Grid", "Trial", "SweepError", "GAITS", "MODES", "DEFAULT_FREQS_HZ", "DEFAULT_S1",
           "DEFAULT_S2", "DEFAULT_S3", "parse_floats", "parse_ints"]
