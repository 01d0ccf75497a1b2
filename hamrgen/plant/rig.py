"""The rig's plant behind the firmware's interface: DAC counts in, ADC counts out.

A :class:`RobotPlant` holds ``B`` independent robots (N_LEGS transmissions each, every one
with its own true parameters; the legs on single-leg surfaces, or in the air) and steps
all of their transmissions in lockstep with one native call per tick, with the
timing of :class:`hamrgen.plant.base.Plant`, the interface it shares with the whole robot
(``make_plant(robot, "rig", ...)`` of :mod:`hamrgen.plant.factory` builds it).

Ground truth (``truth()``) is for evaluation only: the firmware never sees it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hamrgen.plant.base import AdcSample
from hamrgen.plant.compiled import compiled_plant
from hamrgen.plant.from_robot import transmission_params
from hamrgen.plant.linearize import equilibrium
from hamrgen.plant.params import PARAM_INDEX, STATE_INDEX
from hamrgen.plant.transmission import OUTPUT_LAYOUT
from hamrgen.robot.load import Robot
from hamrgen.plant.electronics import Electronics
from hamrgen.robot.shape import N_CHANNELS, N_LEGS


_Q = [STATE_INDEX["q_swing_m"], STATE_INDEX["q_lift_m"]]
_QD = [STATE_INDEX["qdot_swing_m_per_s"], STATE_INDEX["qdot_lift_m_per_s"]]
_VM = [STATE_INDEX["vm_swing_V"], STATE_INDEX["vm_lift_V"]]
_V = [STATE_INDEX["v_swing_V"], STATE_INDEX["v_lift_V"]]
_CONTACT = PARAM_INDEX["contact_on"]
_GROUND = PARAM_INDEX["ground_offset_m"]


@dataclass(frozen=True)
class NativeInterface:
    """A plant's native stepping interface (see :meth:`RobotPlant.native_interface`)."""

    tick_address: int          # int tick(int n, const double *x, const double *u, const double *p, double *out)
    x: np.ndarray              # (4 B, n_states) state, C-contiguous float64
    x_scratch: np.ndarray      # same shape, scratch
    params: np.ndarray         # (4 B, n_params)
    n_states: int
    col_vm: tuple[int, int]    # state columns of V^m, V and q per actuator (swing, lift)
    col_v: tuple[int, int]
    col_q: tuple[int, int]
    electronics: Electronics
    rng: np.random.Generator | None


@dataclass(frozen=True)
class Truth:
    """Ground truth at the current tick (evaluation only)."""

    q_m: np.ndarray               # (B, 8) actuator deflections
    qdot_m_per_s: np.ndarray      # (B, 8) actuator velocities
    vm_V: np.ndarray              # (B, 8) amplifier-side voltage V^m
    v_V: np.ndarray               # (B, 8) actuator voltage V
    leg_xz_m: np.ndarray          # (B, 4, 2) leg-tip l^x, l^z relative to rest
    foot_m: np.ndarray            # (B, 4, 3) leg tip in the hip frame
    contact_force_N: np.ndarray   # (B, 4, 3) ground force on the leg tip
    i_m_A: np.ndarray             # (B, 8) motional current


def _as_list(robots: Robot | Sequence[Robot], batch: int | None) -> list[Robot]:
    if isinstance(robots, Robot):
        return [robots] * (1 if batch is None else batch)
    out = list(robots)
    if batch is not None and batch != len(out):
        raise ValueError(f"batch={batch} but {len(out)} robots were given")
    if not out:
        raise ValueError("no robots given")
    return out


class TransmissionPlant:
    """``N`` independent transmissions, each with its own parameter vector, in lockstep.

    The electrical-level plant (voltages in, state out) beneath :class:`RobotPlant`; also
    what identification experiments and throughput benchmarks drive directly.
    """

    def __init__(self, params: np.ndarray, period_s: float, substeps: int,
                 x0: np.ndarray | None = None):
        self.params = np.ascontiguousarray(np.atleast_2d(np.asarray(params, float)))
        self.period_s = period_s
        self._plant = compiled_plant(period_s, substeps)
        if x0 is None:
            x0 = np.stack([equilibrium(p) for p in self.params])
        self.x0 = np.ascontiguousarray(x0, dtype=float)
        self.reset()

    @property
    def n(self) -> int:
        return self.params.shape[0]

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Start from ``x0`` (N, N_STATES), default rest at u_0."""
        self.x = np.ascontiguousarray(self.x0 if x0 is None else x0, dtype=float).copy()
        self._buf = np.empty_like(self.x)

    def step(self, v_cmd_V: np.ndarray) -> np.ndarray:
        """Hold amplifier commands ``v_cmd_V`` (N, 2) over one tick; returns the new state."""
        self._plant.step(self.x, np.ascontiguousarray(v_cmd_V, dtype=float), self.params,
                         out=self._buf)
        self.x, self._buf = self._buf, self.x
        return self.x

    def outputs(self) -> np.ndarray:
        """Ground-truth outputs of the current state (columns: ``OUTPUT_LAYOUT``)."""
        return self._plant.outputs(self.x, self.params)


class RobotPlant:
    """``B`` simulated robots stepped in lockstep.

    Parameters
    ----------
    robots : a Robot (replicated ``batch`` times) or a sequence of Robots (one per
        instance). All must share the loop rate and plant substeps.
    batch : number of instances when a single Robot is given.
    contact : ground contact on/off, a bool for all or a sequence of B bools.
    seed : seed of the ADC noise generator; the same seed gives the same run.
    noise : False samples the ADCs without noise (offsets and quantisation remain).
    """

    def __init__(self, robots: Robot | Sequence[Robot], batch: int | None = None,
                 contact: bool | Sequence[bool] = False, seed: int = 0, noise: bool = True):
        self.robots = _as_list(robots, batch)
        rates = {(r.loop_hz, r.data["loop"]["plant_substeps"]) for r in self.robots}
        if len(rates) != 1:
            raise ValueError(f"robots in one batch must share loop rate and substeps, got {rates}")
        (rate, substeps), = rates
        self.period_s = 1.0 / rate
        self.electronics = Electronics.from_robots(self.robots)
        self.seed = seed
        self.noise = noise
        cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for r in self.robots:  # replicated robots share one equilibrium computation
            if id(r) not in cache:
                p = np.stack([transmission_params(r, leg) for leg in r.legs])
                cache[id(r)] = (p, np.stack([equilibrium(pi) for pi in p]))
        self._tp = TransmissionPlant(
            np.concatenate([cache[id(r)][0] for r in self.robots]), self.period_s, substeps,
            x0=np.concatenate([cache[id(r)][1] for r in self.robots]))
        self.set_contact(contact)
        self.reset()

    @property
    def batch(self) -> int:
        return len(self.robots)

    @property
    def tick(self) -> int:
        """Ticks simulated since the last reset."""
        return self._tick

    @property
    def time_s(self) -> float:
        return self._tick * self.period_s

    @property
    def params(self) -> np.ndarray:
        """True parameter vectors, shape (4 B, N_PARAMS) (a copy: evaluation only)."""
        return self._tp.params.copy()

    @property
    def state(self) -> np.ndarray:
        """Plant state, shape (4 B, N_STATES) (a copy: evaluation only)."""
        return self._tp.x.copy()

    def set_param(self, name: str, value: float) -> None:
        """Change true parameter ``name`` (``hamrgen.plant.params.PARAM_NAMES``) of every
        transmission, effective from the next tick: a plant that has moved away from the
        one the design was calibrated on (tests and benchmarks: a leakage change after
        calibration, say)."""
        if name not in PARAM_INDEX:
            raise ValueError(f"unknown plant parameter {name!r}; see hamrgen.plant.params.PARAM_NAMES")
        self._tp.params[:, PARAM_INDEX[name]] = float(value)

    def set_contact(self, contact: bool | Sequence[bool] | np.ndarray,
                    ground_offset_m: float | np.ndarray | None = None) -> None:
        """Switch ground contact per robot (a bool, or B bools), effective from the next tick.

        ``ground_offset_m``: height of the surface relative to each leg tip's rest height
        (scalar, (B,) or (B, 4); negative is lower); None keeps the current surface.
        """
        c = np.broadcast_to(np.asarray(contact, dtype=bool).reshape(-1, 1), (self.batch, N_LEGS))
        self._tp.params[:, _CONTACT] = c.reshape(-1).astype(float)
        if ground_offset_m is not None:
            g = np.asarray(ground_offset_m, float)
            g = g.reshape(-1, 1) if g.ndim == 1 else g
            self._tp.params[:, _GROUND] = np.broadcast_to(g, (self.batch, N_LEGS)).reshape(-1)

    def reset(self) -> AdcSample:
        """Return every instance to rest at u_0 and restart the noise; returns the first sample."""
        self._tp.reset()
        self._rng = np.random.default_rng(self.seed)
        self._tick = 0
        return self._sample()

    def _sample(self) -> AdcSample:
        x = self._tp.x
        vm = x[:, _VM].reshape(self.batch, N_CHANNELS)
        v = x[:, _V].reshape(self.batch, N_CHANNELS)
        self.last_sample = AdcSample(*self.electronics.sample(vm, v, self._rng if self.noise else None))
        return self.last_sample

    def native_interface(self) -> "NativeInterface":
        """What a native closed loop (``hamrgen/sil/lockstep.py``) needs to step this plant in C
        with exactly the conversions of :meth:`step`: the batched tick, state and parameter
        arrays (shared, updated in place), state columns, electronics, noise generator."""
        tp = self._tp
        return NativeInterface(
            tick_address=tp._plant.tick_address, x=tp.x, x_scratch=tp._buf, params=tp.params,
            n_states=tp.x.shape[1], col_vm=tuple(_VM), col_v=tuple(_V), col_q=tuple(_Q),
            electronics=self.electronics, rng=self._rng if self.noise else None)

    def advance_native(self, n_ticks: int, vm_counts: np.ndarray, v_counts: np.ndarray) -> None:
        """Book ``n_ticks`` stepped natively, ending at this ADC sample."""
        self._tick += n_ticks
        self.last_sample = AdcSample(vm_counts.astype(np.int32), v_counts.astype(np.int32))

    def step(self, dac_counts: np.ndarray) -> AdcSample:
        """Hold ``dac_counts`` (B, 8) integers over one tick; return the ADC sample at its end."""
        dac = np.asarray(dac_counts)
        if dac.shape != (self.batch, N_CHANNELS):
            raise ValueError(f"dac_counts must have shape ({self.batch}, {N_CHANNELS}), got {dac.shape}")
        self._tp.step(self.electronics.dac_to_volts(dac).reshape(-1, 2))
        self._tick += 1
        return self._sample()

    def truth(self) -> Truth:
        """Ground truth of the current state."""
        x, b = self._tp.x, self.batch
        y = self._tp.outputs()
        return Truth(
            q_m=x[:, _Q].reshape(b, N_CHANNELS),
            qdot_m_per_s=x[:, _QD].reshape(b, N_CHANNELS),
            vm_V=x[:, _VM].reshape(b, N_CHANNELS),
            v_V=x[:, _V].reshape(b, N_CHANNELS),
            leg_xz_m=y[:, OUTPUT_LAYOUT["leg_xz_m"]].reshape(b, N_LEGS, 2),
            foot_m=y[:, OUTPUT_LAYOUT["foot_m"]].reshape(b, N_LEGS, 3),
            contact_force_N=y[:, OUTPUT_LAYOUT["contact_force_N"]].reshape(b, N_LEGS, 3),
            i_m_A=y[:, OUTPUT_LAYOUT["i_m_A"]].reshape(b, N_CHANNELS),
        )

    def truth_of(self, x: np.ndarray, chunk: int = 2048) -> Truth:
        """Ground truth of states this plant went through (T, B * legs, n_states), as
        :meth:`truth` gives it tick by tick, with a leading T axis (a native run's records:
        :class:`hamrgen.plant.openloop.OpenLoopRun`'s ``x``)."""
        T, b = x.shape[0], self.batch
        rows = x.reshape(T * b * N_LEGS, -1)
        y = np.empty((rows.shape[0], self._tp._plant.n_outputs))
        for a in range(0, T, chunk):
            z = slice(a * b * N_LEGS, min(a + chunk, T) * b * N_LEGS)
            y[z] = self._tp._plant.outputs(np.ascontiguousarray(rows[z]),
                                           np.tile(self._tp.params, (min(chunk, T - a), 1)))
        y = y.reshape(T, b * N_LEGS, -1)
        return Truth(
            q_m=x[..., _Q].reshape(T, b, N_CHANNELS),
            qdot_m_per_s=x[..., _QD].reshape(T, b, N_CHANNELS),
            vm_V=x[..., _VM].reshape(T, b, N_CHANNELS),
            v_V=x[..., _V].reshape(T, b, N_CHANNELS),
            leg_xz_m=y[..., OUTPUT_LAYOUT["leg_xz_m"]].reshape(T, b, N_LEGS, 2),
            foot_m=y[..., OUTPUT_LAYOUT["foot_m"]].reshape(T, b, N_LEGS, 3),
            contact_force_N=y[..., OUTPUT_LAYOUT["contact_force_N"]].reshape(T, b, N_LEGS, 3),
            i_m_A=y[..., OUTPUT_LAYOUT["i_m_A"]].reshape(T, b, N_CHANNELS),
        )

    def rest_dac(self) -> np.ndarray:
        """DAC counts nearest to u_0 = V_b / 2 on every channel, shape (B, 8)."""
        vb = self._tp.params[:, PARAM_INDEX["bias_V"]].reshape(self.batch, N_LEGS)[:, :1]
        return np.broadcast_to(self.electronics.volts_to_dac(vb / 2), (self.batch, N_CHANNELS)).copy()
