"""Float (numpy) reference of the on-board loop: estimator update (Eq. 15) and control law
(Eq. 17) for every transmission of a batch of robots, over the firmware's interface.

Per tick, given the raw ADC counts of V^m and V (B, 8): convert with the calibrated LSB
and offsets, run each transmission's estimator, apply the control law, and return DAC
counts (B, 8) (round half up, clipped to the DAC range) and the estimate. This is the
yardstick the fixed-point firmware is measured against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hamrgen.design.controller import Controller
from hamrgen.design.estimator import Estimator

N_LEGS = 4


@dataclass(frozen=True)
class LoopMatrices:
    """Per-transmission matrices stacked over the 4 legs."""

    A: np.ndarray   # (4, 6, 6)
    B: np.ndarray   # (4, 6, 2)
    H: np.ndarray   # (4, 2, 6)
    D: np.ndarray   # (4, 2, 10)
    K: np.ndarray   # (4, 6, 2)
    L: np.ndarray   # (4, 2, 4)
    u0_V: float
    v_min_V: float
    v_max_V: float
    offset_vm_V: np.ndarray  # (8,)
    offset_v_V: np.ndarray   # (8,)
    adc_lsb_V: float
    dac_lsb_V: float
    dac_max: int
    diel_a: np.ndarray       # (8,) dielectric low-pass pole exp(-h / tau_1) per channel
    gate_V: float = np.inf   # innovation gate: beyond it on either channel, no update
    K_recovery: np.ndarray | None = None   # (4, 6, 2) gain for recovery_ticks after a gated tick
    recovery_ticks: int = 0

    @classmethod
    def build(cls, est: list[Estimator], ctl: list[Controller], offset_vm_V, offset_v_V,
              adc_lsb_V: float, dac_lsb_V: float, dac_max: int, diel_a,
              gate_V: float = np.inf, K_recovery=None, recovery_ticks: int = 0) -> "LoopMatrices":
        st = lambda f: np.stack([f(e) for e in est])  # noqa: E731
        return cls(A=st(lambda e: e.A), B=st(lambda e: e.B), H=st(lambda e: e.H),
                   D=st(lambda e: e.D), K=st(lambda e: e.K), L=np.stack([c.L for c in ctl]),
                   u0_V=est[0].u0_V, v_min_V=ctl[0].v_min_V, v_max_V=ctl[0].v_max_V,
                   offset_vm_V=np.asarray(offset_vm_V, float), offset_v_V=np.asarray(offset_v_V, float),
                   adc_lsb_V=adc_lsb_V, dac_lsb_V=dac_lsb_V, dac_max=dac_max,
                   diel_a=np.asarray(diel_a, float), gate_V=float(gate_V),
                   K_recovery=None if K_recovery is None else np.asarray(K_recovery, float),
                   recovery_ticks=int(recovery_ticks))


class FloatLoop:
    """The float loop for ``batch`` robots sharing one design."""

    def __init__(self, m: LoopMatrices, batch: int = 1):
        self.m = m
        self.batch = batch
        self.reset()

    def reset(self) -> None:
        b = self.batch
        self.x_hat = np.zeros((b, N_LEGS, 6))       # state deviation from rest
        self._first = True
        self._vm_prev = np.zeros((b, N_LEGS, 2))
        self._v_prev = np.zeros((b, N_LEGS, 2))
        self._v1 = np.zeros((b, N_LEGS, 2))                  # dielectric low-pass of V
        self._cb_prev = np.zeros((b, N_LEGS, 2))
        self._recovery_left = np.zeros((b, N_LEGS), int)   # ticks of recovery gain left

    def step(self, vm_counts: np.ndarray, v_counts: np.ndarray, x_ref: np.ndarray,
             u_f_V: np.ndarray, feedback: bool = True) -> np.ndarray:
        """One tick. ``x_ref`` (B, 4, 4) and ``u_f_V`` (B, 4, 2); returns DAC counts (B, 8)."""
        m = self.m
        vm = (vm_counts * m.adc_lsb_V - m.offset_vm_V).reshape(self.batch, N_LEGS, 2)
        v = (v_counts * m.adc_lsb_V - m.offset_v_V).reshape(self.batch, N_LEGS, 2)
        u0 = m.u0_V
        cb = u0 * ((v - u0) / u0) ** 3
        if self._first:  # no previous sample yet: start as if at rest before
            self._vm_prev, self._v_prev = vm.copy(), v.copy()
            self._v1 = v.copy()
            self._cb_prev = cb
            self._first = False
        a = m.diel_a.reshape(N_LEGS, 2)
        v1 = a * self._v1 + (1 - a) * v
        u = np.concatenate([v, self._v_prev, self._vm_prev, v1 - self._v1, cb - self._cb_prev],
                           axis=2)   # (B, 4, 10) volts
        # process input over the last tick: the mean of its two V samples
        x_pred = (np.einsum("lij,blj->bli", m.A, self.x_hat)
                  + np.einsum("lij,blj->bli", m.B, 0.5 * (self._v_prev + v) - m.u0_V))
        innov = vm - np.einsum("lij,blj->bli", m.H, x_pred) - np.einsum("lij,blj->bli", m.D, u)
        self.innovation_V = innov   # (B, 4, 2), for diagnostics
        self.gated = np.any(np.abs(innov) > m.gate_V, axis=2)   # (B, 4)
        gated_innov = np.where(self.gated[..., None], 0.0, innov)
        x_new = x_pred + np.einsum("lij,blj->bli", m.K, gated_innov)
        if m.K_recovery is not None:
            x_rec = x_pred + np.einsum("lij,blj->bli", m.K_recovery, gated_innov)
            x_new = np.where((self._recovery_left > 0)[..., None], x_rec, x_new)
            self._recovery_left = np.where(self.gated, m.recovery_ticks,
                                           np.maximum(self._recovery_left - 1, 0))
        self.x_hat = x_new
        self._vm_prev, self._v_prev = vm, v
        self._v1, self._cb_prev = v1, cb
        cmd = u_f_V.copy()
        if feedback:
            cmd += np.einsum("lij,blj->bli", m.L, x_ref - self.x_hat[..., :4])
        cmd = np.clip(cmd, m.v_min_V, m.v_max_V).reshape(self.batch, 2 * N_LEGS)
        return np.clip(np.floor(cmd / m.dac_lsb_V + 0.5), 0, m.dac_max).astype(np.int32)


class FloatCore:
    """The float loop behind the firmware core's interface, for ``n`` instances.

    Same command, phase and table lookup as ``hamr_ctrl_step`` (the shared
    :class:`~hamrgen.codegen.twin.Sequencer`), with the design's float references and
    feed-forward at the table points where the core holds their integers: fixed and float
    runs differ only by the arithmetic. ``step(vm, v)`` -> DAC counts (n, 8); u_0 while
    disabled.
    """

    def __init__(self, des, core, n: int = 1):
        from hamrgen.codegen.twin import Sequencer
        from hamrgen.design.references import TABLE_POINTS

        from hamrgen.codegen.render import reference_tables

        tables = [reference_tables(des, r["key"]) for r in core.refs]
        self.xr_table = np.array([t[0] for t in tables])   # (R, 4, P, 4) m, m/s
        self.uf_table = np.array([t[1] for t in tables])   # (R, 4, P, 2) V
        self.seq = Sequencer([r["dphase"] for r in core.refs], [r["offsets"] for r in core.refs],
                             TABLE_POINTS, n)
        self.loop = FloatLoop(des.loop_matrices(), n)
        self.u0_counts = core.u0_counts
        self.n = n
        self.init()

    def init(self) -> None:
        self.loop.reset()
        self.seq.init()
        self.x_ref = np.zeros((self.n, N_LEGS, 4))

    def command(self, ref: int, enable: bool, which=slice(None)) -> int:
        return self.seq.command(ref, enable, which)

    def step(self, vm_counts: np.ndarray, v_counts: np.ndarray) -> np.ndarray:
        seq = self.seq
        seq.advance()
        idx = [seq.index(leg) for leg in range(N_LEGS)]
        xr = np.stack([self.xr_table[seq.ref, leg, idx[leg]] for leg in range(N_LEGS)], axis=1)
        uf = np.stack([self.uf_table[seq.ref, leg, idx[leg]] for leg in range(N_LEGS)], axis=1)
        self.x_ref = xr
        dac = self.loop.step(vm_counts, v_counts, xr, uf, feedback=True)
        return np.where(seq.enabled[:, None], dac, self.u0_counts).astype(np.int32)

    @property
    def q_hat_m(self) -> np.ndarray:
        """Estimated deflections (n, 8), channel order."""
        return self.loop.x_hat[:, :, [0, 2]].reshape(self.n, 2 * N_LEGS)

    @property
    def q_ref_m(self) -> np.ndarray:
        return self.x_ref[:, :, [0, 2]].reshape(self.n, 2 * N_LEGS)
