"""The stop guard: a drive that pushes an actuator back from its hard stop
(docs/design.md, "The stop guard").

A landing drives a lift toward its stop: on the pronk at 10 Hz the rear feet land while
their lifts' reference is still raised (150 of the 200 um stroke), the floor pushes the
lift past its stop, and the paper's law, whose position gain is a few DAC counts per um,
leaves it there for 12-15 ms with most of the drive range unused. Nothing in the
references asks an actuator to go beyond their envelope, so the guard acts only outside
it, and there with all the drive the actuator has before the stop:

* **Where.** Each actuator's envelope [lo, hi] is the range of its position reference
  over every reference the core holds (the design's own), per leg. Inside it the guard
  is 0: it never changes the law on a tracked reference.
* **How hard.** Outside, the command falls by K (q_hat - hi) above the envelope (rises by
  K (lo - q_hat) below), K = (v_max - v_min) / margin, margin = stop - max(hi, -lo) the
  smaller gap between the envelope and the stops (the description's ``hard_stop_m``): at
  the nearer stop the guard asks for the whole drive range. Its drive is limited to that
  range (K margin), so its fixed-point bounds hold whatever the estimate does.
* **Which actuators.** "lift" (the transmissions the floor pushes at a landing), "both",
  or "off" (the paper's law; the loop with the guard engaged is not stable). The default,
  "auto", is "lift" on the references whose robot runs show a hold past the stop that the
  guard removes (hamrgen.whole.guard_choice), else "off". An actuator whose reference
  reaches its stop (margin <= 0) gets no guard.

No constant here is tuned: the envelope is the references', the gain the drive range over
the description's stop margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the guarded actuators by option value (0 swing, 1 lift)
GUARDED = {"lift": (1,), "both": (0, 1)}
#: x_ref's position column of each actuator (swing, lift)
_POSITION = (0, 2)


@dataclass(frozen=True)
class StopGuard:
    """One actuator's guard on one leg."""

    actuator: int          # 0 swing, 1 lift
    lo_m: float            # the references' envelope (deviation from rest)
    hi_m: float
    stop_m: float          # the description's hard stop, |q| beyond it
    margin_m: float        # stop - max(hi, -lo)
    gain_V_per_m: float    # (v_max - v_min) / margin

    @property
    def centre_m(self) -> float:
        return 0.5 * (self.hi_m + self.lo_m)

    @property
    def half_m(self) -> float:
        return 0.5 * (self.hi_m - self.lo_m)


def stop_guards(des, leg_index: int) -> tuple[StopGuard, ...]:
    """The guards of leg ``leg_index`` of design ``des`` (none without references or with
    ``stop_guard = "off"``)."""
    acts = GUARDED.get(des.options.stop_guard, ())
    if not acts or not des.references:
        return ()
    leg = des.robot.legs[leg_index]
    span_V = des.board.v_max_V - des.board.v_min_V
    out = []
    for a in acts:
        x = np.concatenate([np.asarray(r.x_ref)[leg_index, :, _POSITION[a]]
                            for r in des.references.values()])
        lo, hi = float(x.min()), float(x.max())
        stop = float(des.robot.data["legs"][leg]["swing" if a == 0 else "lift"]["hard_stop_m"])
        margin = stop - max(hi, -lo)
        if margin <= 0.0:
            continue
        out.append(StopGuard(a, lo, hi, stop, margin, span_V / margin))
    return tuple(out)


__all__ = ["GUARDED", "StopGuard", "stop_guards"]
