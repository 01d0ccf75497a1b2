"""Repetitive (stride-to-stride learning) feed-forward on the running robot: a prototype.

The firmware's law u = u_f + L (x_r - x_hat) gets a learned term du(phase) per actuator,
indexed by the reference's stride phase (the core's phase accumulator and leg offsets) and
learned from the firmware's own estimate error e = q_r - q_hat. It is held as the first H
harmonics of the stride (the table's Q-filter: an ideal zero-phase low-pass, so that the
analysis below is exact per harmonic) and updated once per stride of each leg:

    W_h <- q (W_h + gamma_a exp(j theta_h) E_h)      h = 0..H

with E_h the stride's Fourier coefficient of e, theta_h the phase lead (per harmonic, from
the identified closed loop), gamma_a the learning gain, q the forgetting factor.
Convergence per harmonic (LTI, the stride long against the loop's time constants):
|q (1 - gamma_a exp(j theta_h) T_aa(w_h))| < 1, T the closed loop from the learned command
to the position on the IDENTIFIED model (des.models[i].A/B, des.controllers[i].L, the
identified voltage lag), in air and with contact models (``analysis``).

The loop is the design's FLOAT loop (hamrgen.codegen.floatloop.FloatCore) stepped in Python
against hamrgen.plant.whole_robot.WholeRobotPlant, tick by tick (about 1 ms per tick on
this machine: 30 s of robot time takes ~75 s). The baseline ("before") is the compiled
firmware in the native lockstep (hamrgen.whole.run.run).

Parameters (derived_parameters, not tuned on the robot): Q keeps the harmonics below
F_CUT_HZ = 100 Hz (the air-phase lead keeps every added-stiffness contact model, r <= 3,
zeta <= 0.5, in the convergent half plane up to 110 Hz); gamma_a = g / |T_aa(0)| with
g = 1 / (5 tau_body f) (the learning 5x slower than the body's slowest mode, roll
20.3 Hz zeta 0.04, tau 0.196 s: g = 0.10 at 10 Hz ... 0.020 at 50 Hz); q = 1 - g/19
(5 % of the periodic error left); anti-windup: railed ticks teach nothing.
``--analysis`` prints the convergence numbers (per harmonic, and lifted over one stride with
contact on the stance ticks). Measured (30 s, seed 0, --anti-windup --warm 8: the table a
seed-100 run learned in 8 s is the starting RAM content): trot 10-30 and pronk 10-30 meet
16 % in both windows; trot 40/50 do not (the feed-forward makes their gait irregular: the
error left is non-periodic, also with the table frozen).

Run: PYTHONPATH=. python benchmarks/whole_robot_learning.py --design build/hamr/design.json
         [--refs trot-30,pronk-10] [--seconds 30] [--seed 0] [--anti-windup] [--warm 8]
         [--integral] [--baseline] [--analysis]
(about 1.6 s of wall time per second of robot time on one free core)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time

import numpy as np
import scipy.linalg as sl

from hamrgen.checks.fuzz import load_design
from hamrgen.design.references import parse_reference_key
from hamrgen.codegen.floatloop import FloatCore
from hamrgen.codegen.render import build_core
from hamrgen.design.pipeline import derived_k_i, design
from hamrgen.plant.whole_robot import WholeRobotPlant
from hamrgen.robot.shape import N_CHANNELS, N_LEGS
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, hard_stop_hold, run

# -- the identified closed loop ---------------------------------------------------------------


def _cont(A, B, h):
    n, m = B.shape
    M = np.zeros((n + m, n + m)); M[:n, :n] = A; M[:n, n:] = B; M[n:, n:] = np.eye(m)
    Lg = sl.logm(M).real / h
    return Lg[:n, :n], Lg[:n, n:]


def _disc(Ac, Bc, h):
    n, m = Bc.shape
    M = np.zeros((n + m, n + m)); M[:n, :n] = Ac; M[:n, n:] = Bc
    E = sl.expm(M * h)
    return E[:n, :n], E[:n, n:]


def contact_model(A, B, h, r=0.0, zeta=0.0, chans=(1,)):
    """The identified in-air model with contact at actuator a in ``chans``: an added
    stiffness r k_a and damping 2 zeta w_a m_a (ratios of the identified mode's own k/m:
    w_a^2 = -Ac[2a+1, 2a] of the continuous model)."""
    Ac, Bc = _cont(A, B, h)
    for a in chans:
        i = 2 * a + 1
        w2 = -Ac[i, 2 * a]
        Ac[i, 2 * a] -= r * w2
        Ac[i, 2 * a + 1] -= 2 * zeta * math.sqrt(w2)
    return _disc(Ac, Bc, h)


def closed_loop_T(A, B, L, ff, w, Li=None):
    """(len(w), 2, 2) closed loop from the learned command du (V) to q (m) at w rad/tick:
    x+ = A x + B (v + v+)/2 (the model's input is the tick's mean voltage), the identified
    lag v+ = a v + b c, c = du - L x (+ Li z, z+ = z - q with integral action; x_hat = x
    assumed). Returns T and the loop's spectral radius."""
    Acl, Bcl = _closed_step(A, B, L, ff, Li)
    m = Acl.shape[0]
    C = np.zeros((2, m)); C[0, 0] = 1; C[1, 2] = 1
    z = np.exp(1j * np.atleast_1d(w))
    T = np.array([C @ np.linalg.solve(zz * np.eye(m) - Acl, Bcl) for zz in z])
    return T, float(np.abs(np.linalg.eigvals(Acl)).max())


def _closed_step(A, B, L, ff, Li=None):
    """One closed-loop tick on [x(n), v(2)] (+ z(2) with integral action; L on the first 4
    states), input du."""
    n = A.shape[0]
    la, lb = np.diag(ff.lag_a), np.diag(ff.lag_b)
    integ = Li is not None and np.any(Li != 0)
    m = n + 2 + (2 if integ else 0)
    Lx = np.zeros((2, m)); Lx[:, :4] = L          # c = du - Lx s
    if integ:
        Lx[:, n + 2:] = -Li
    Acl = np.zeros((m, m)); Bcl = np.zeros((m, 2))
    Acl[n:n + 2] = -lb @ Lx; Acl[n:n + 2, n:n + 2] += la; Bcl[n:n + 2] = lb
    Acl[:n] = -0.5 * B @ lb @ Lx; Acl[:n, :n] += A; Acl[:n, n:n + 2] += 0.5 * B @ (np.eye(2) + la)
    Bcl[:n] = 0.5 * B @ lb
    if integ:
        Acl[n + 2:, n + 2:] = np.eye(2); Acl[n + 2, 0] = -1; Acl[n + 3, 2] = -1
    return Acl, Bcl


#: the contact range the analysis assumes (docs in the report): added stiffness at the
#: foot-pinned actuator up to 3x its own, damping ratio added 0-0.5
CONTACT_FAMILY = [dict(r=r, zeta=z) for r in (0.5, 1.0, 3.0) for z in (0.0, 0.2, 0.5)]


class Learning:
    """Chosen learning parameters of one design and reference (per actuator)."""

    def __init__(self, des, freq_Hz: float, f_cut_Hz: float, g: float, q: float,
                 lead: str = "air"):
        h = 1.0 / des.robot.loop_hz
        self.H = max(0, int(math.floor(f_cut_Hz / freq_Hz + 1e-9)))
        w = 2 * np.pi * freq_Hz * np.arange(self.H + 1) * h
        self.gamma = np.zeros(N_CHANNELS)
        self.lead = np.zeros((N_CHANNELS, self.H + 1), complex)
        self.rho = np.zeros((N_CHANNELS, self.H + 1))         # worst |q(1 - g e^{j th} T)|
        for leg in range(N_LEGS):
            A, B = des.models[leg].A, des.models[leg].B
            L, ff = des.controllers[leg].L, des.identification.ff_models[leg]
            Li = des.controllers[leg].Li
            T_air, _ = closed_loop_T(A, B, L, ff, w, Li)
            T_p0, _ = closed_loop_T(A, B, L, ff, 0.0)        # the proportional loop at DC
            Ts = [T_air] + [closed_loop_T(*contact_model(A, B, h, chans=(0, 1), **kw), L, ff, w, Li)[0]
                            for kw in CONTACT_FAMILY]
            for a in range(2):
                c = 2 * leg + a
                t_air = T_air[:, a, a]
                self.gamma[c] = g / abs(T_p0[0, a, a])
                self.lead[c] = np.exp(-1j * np.angle(t_air)) if lead == "air" else 1.0
                self.rho[c] = np.max([np.abs(q * (1 - self.gamma[c] * self.lead[c] * T[:, a, a]))
                                      for T in Ts], axis=0)
        self.q = q


class LearningCore(FloatCore):
    """FloatCore with the learned term added to the feed-forward (before the drive clamp)."""

    def __init__(self, des, core, learn: Learning | None, du_max_V: float,
                 headroom_V: float | None = None, anti_windup: bool = False, W0=None):
        super().__init__(des, core, 1)
        self.learn = learn
        H = 0 if learn is None else learn.H
        self.h = np.arange(H + 1)
        self.W = np.zeros((N_CHANNELS, H + 1), complex)
        self.E = np.zeros((N_CHANNELS, H + 1), complex)
        self.count = np.zeros(N_LEGS)
        self.prev_phi = np.zeros(N_LEGS)
        self.du_max_V = du_max_V
        self.norms: list[float] = []          # ||W|| after each FL stride update
        self.started = False
        self.headroom_V = headroom_V
        self.anti_windup = anti_windup
        self.dac_limits = core.programs[0].dac_limits
        if W0 is not None:
            self.W[:] = W0
        self.v_lo, self.v_hi = des.board.v_min_V, des.board.v_max_V

    def phases(self) -> np.ndarray:
        seq = self.seq
        mask = np.uint64(2 ** 32 - 1)
        ph = (seq.phase[0] + seq.offsets[seq.ref[0]]) & mask
        return ph.astype(float) / 2.0 ** 32

    def step(self, vm_counts, v_counts):
        seq = self.seq
        seq.advance()
        idx = [seq.index(leg) for leg in range(N_LEGS)]
        xr = np.stack([self.xr_table[seq.ref, leg, idx[leg]] for leg in range(N_LEGS)], axis=1)
        uf = np.stack([self.uf_table[seq.ref, leg, idx[leg]] for leg in range(N_LEGS)], axis=1)
        phi = self.phases()
        basis = np.exp(2j * np.pi * np.outer(np.repeat(phi, 2), self.h))     # (8, H+1)
        du = np.zeros(N_CHANNELS)
        if self.learn is not None and seq.enabled[0]:
            coef = self.W * np.where(self.h > 0, 2.0, 1.0)
            du = np.clip(np.real(np.sum(coef * basis, axis=1)), -self.du_max_V, self.du_max_V)
            if self.headroom_V is not None:   # u_f + du inside the drive, with room for feedback
                ufl = uf.reshape(N_CHANNELS)
                du = np.clip(du, self.v_lo + self.headroom_V - ufl, self.v_hi - self.headroom_V - ufl)
        self.x_ref, self.u_f_V = xr, uf
        ath = np.where(seq.enabled[:, None], self.ath_table_m[seq.ref], self.ath_idle_m[None, :])
        dac = self.loop.step(vm_counts, v_counts, xr, uf + du.reshape(1, N_LEGS, 2),
                             feedback=True, resync=seq.resync, run=seq.enabled, anchor_m=ath,
                             guard_on=True if self.guard_table is None else self.guard_table[seq.ref])
        self.du = du
        if self.learn is not None and seq.enabled[0]:
            e = (self.q_ref_m - self.q_hat_m)[0]                              # (8,)
            wrapped = phi < self.prev_phi
            if self.started:
                for leg in np.flatnonzero(wrapped & (self.count > 0)):
                    for c in (2 * leg, 2 * leg + 1):
                        Eh = self.E[c] / self.count[leg]
                        self.W[c] = self.learn.q * (self.W[c] + self.learn.gamma[c]
                                                    * self.learn.lead[c] * Eh)
                    self.E[2 * leg:2 * leg + 2] = 0.0
                    self.count[leg] = 0
                    if leg == 0:
                        self.norms.append(float(np.sqrt(np.sum(np.abs(self.W) ** 2))))
            self.started = True
            if self.anti_windup:
                # conditional learning: a tick whose command sits on a drive rail teaches
                # nothing (more learned drive could not move it), as the integrator's
                # anti-windup does
                lo, hi = self.dac_limits
                e = e * ((dac[0] > lo) & (dac[0] < hi))
            self.E += e[:, None] * np.conj(basis)
            self.count += 1
            self.prev_phi = phi
        return np.where(seq.enabled[:, None], dac, self.u0_counts).astype(np.int32)


def run_learning(des, core, gait: str, freq: float, seconds: float, seed: int,
                 learn: Learning | None, du_max_V: float, headroom_V: float | None = None,
                 anti_windup: bool = False, W0=None) -> dict:
    keys = [r["key"] for r in core.refs]
    ref = keys.index(f"{gait}-{freq:g}Hz")
    plant = WholeRobotPlant(des.robot, seed=seed)
    fc = LearningCore(des, core, learn, du_max_V, headroom_V, anti_windup, W0)
    fc.command(ref, True)
    n = int(round(seconds * des.robot.loop_hz))
    q = np.empty((n, N_CHANNELS)); qh = np.empty_like(q); qr = np.empty_like(q)
    du = np.empty_like(q); dac = np.empty((n, N_CHANNELS), np.int32)
    s = plant.last_sample
    for k in range(n):
        q[k] = plant.record()[0:N_CHANNELS]
        d = fc.step(s.vm_counts, s.v_counts)
        qh[k], qr[k], du[k], dac[k] = fc.q_hat_m[0], fc.q_ref_m[0], fc.du, d[0]
        s = plant.step(d.reshape(1, N_CHANNELS))
    t = np.arange(n) * plant.period_s
    return {"t_s": t, "q_m": q, "q_hat_m": qh, "q_ref_m": qr, "du_V": du, "dac": dac,
            "norms": np.array(fc.norms), "hard_stop_m": plant.hard_stop_m,
            "period_s": plant.period_s, "W": fc.W.copy()}


def windows(tr: dict, freq: float) -> dict:
    t = tr["t_s"]
    out = {}
    T = t[-1]
    for name, t0 in (("0.2", 0.2), ("20", max(20.0, T - 15 / freq - 0.01)) if T > 20.5 else ("end", T - 15 / freq - 0.01)):
        et = window_cycle_metric(tr["q_m"], tr["q_ref_m"], tr["q_ref_m"], t, freq, t0, 15)
        ec = window_cycle_metric(tr["q_hat_m"], tr["q_ref_m"], tr["q_ref_m"], t, freq, t0, 15)
        out[name] = (round(float(et.max()), 1), round(float(ec.max()), 1),
                     "sl"[int(np.argmax(et)) % 2])
    hold = hard_stop_hold(tr["q_m"], tr["hard_stop_m"], tr["period_s"])
    out["hard_stop_held_ms"] = 0.0 if hold is None else round(hold["held_s"] * 1e3, 1)
    return out


def loaded_model(A, B, h, mu, fb_Hz=187.0, zeta=0.05, chans=(0, 1)):
    """The other contact model: the stance body share as a reflected mass mu x the actuator's
    own, on the floor spring (body-on-floor resonance fb_Hz: sqrt(k_floor / (m/4)) of the
    description, 187 Hz; the standing heave mode is 159 Hz), mode damping zeta. States
    x(4), then (y, y') per loaded actuator."""
    Ac, Bc = _cont(A, B, h)
    n = 4 + 2 * len(chans)
    A2 = np.zeros((n, n)); B2 = np.zeros((n, 2)); A2[:4, :4] = Ac; B2[:4] = Bc
    wb = 2 * np.pi * fb_Hz
    for j, a in enumerate(chans):
        kc, cc = mu * wb ** 2, 2 * zeta * mu * wb       # per unit actuator mass
        y, yd, i = 4 + 2 * j, 5 + 2 * j, 2 * a + 1
        A2[y, yd] = 1
        A2[i, 2 * a] -= kc; A2[i, 2 * a + 1] -= cc; A2[i, y] += kc; A2[i, yd] += cc
        A2[yd, 2 * a] += kc / mu; A2[yd, 2 * a + 1] += cc / mu
        A2[yd, y] -= kc / mu; A2[yd, yd] -= cc / mu
    return _disc(A2, B2, h)


def lifted_radius(des, leg: int, freq: float, learn: "Learning", stance: np.ndarray,
                  contact) -> float:
    """Spectral radius of the learning's stride-to-stride map q (I - gamma R A T S) for one
    leg whose stride is air on the flight ticks and ``contact`` = (A_c, B_c) on the stance
    ticks (a periodic, time-varying loop in periodic steady state; T lifted over the stride;
    S synthesises du from the table's harmonics, A analyses the error into them). Extra
    contact states (a body share) ride with the leg in the air (no force at touchdown)."""
    h = 1.0 / des.robot.loop_hz
    N = len(stance)
    A, B = des.models[leg].A, des.models[leg].B
    L, ff = des.controllers[leg].L, des.identification.ff_models[leg]
    Acn, Bcn = contact
    n = Acn.shape[0]
    Aa = np.zeros((n, n)); Ba = np.zeros((n, 2)); Aa[:4, :4] = A; Ba[:4] = B
    Li = des.controllers[leg].Li
    Aair, Bair = _closed_step(Aa, Ba, L, ff, Li)
    if n > 4:                                  # y := q, y' := q' in the air
        R = np.eye(Aair.shape[0]); R[4:n, :] = 0
        for j in range((n - 4) // 2):
            R[4 + 2 * j, 2 * j] = R[5 + 2 * j, 2 * j + 1] = 1
        Aair, Bair = R @ Aair, R @ Bair
    Acon, Bcon = _closed_step(Acn, Bcn, L, ff, Li)
    m = Acon.shape[0]
    G = np.zeros((m, 2 * N)); Phi = np.eye(m); Phis, Gs = [np.eye(m)], [G.copy()]
    for k in range(N):
        Ak, Bk = (Acon, Bcon) if stance[k] else (Aair, Bair)
        G = Ak @ G; G[:, 2 * k:2 * k + 2] += Bk
        Phi = Ak @ Phi
        Phis.append(Phi); Gs.append(G.copy())
    x0 = np.linalg.solve(np.eye(m) - Phi, Gs[N])
    C = np.zeros((2, m)); C[0, 0] = 1; C[1, 2] = 1
    T = np.vstack([C @ (Phis[k] @ x0 + Gs[k]) for k in range(N)])     # (2N, 2N), rows k*2+a
    H, P = learn.H, 2 * learn.H + 1
    phi = np.arange(N) / N
    S1 = np.stack([np.ones(N)] + [f(2 * np.pi * hh * phi) for hh in range(1, H + 1)
                                  for f in (lambda x: 2 * np.cos(x), lambda x: -2 * np.sin(x))], 1)
    A1 = np.stack([np.ones(N)] + [f(2 * np.pi * hh * phi) for hh in range(1, H + 1)
                                  for f in (np.cos, lambda x: -np.sin(x))], 0) / N
    S = np.zeros((2 * N, 2 * P)); An = np.zeros((2 * P, 2 * N)); Rm = np.zeros((2 * P, 2 * P))
    for a in range(2):
        S[a::2, a * P:(a + 1) * P] = S1; An[a * P:(a + 1) * P, a::2] = A1
        c = 2 * leg + a
        Rm[a * P, a * P] = learn.gamma[c] * learn.lead[c][0].real
        for hh in range(1, H + 1):
            z = learn.gamma[c] * learn.lead[c][hh]; i = a * P + 2 * hh - 1
            Rm[i:i + 2, i:i + 2] = [[z.real, -z.imag], [z.imag, z.real]]
    M = learn.q * (np.eye(2 * P) - Rm @ An @ T @ S)
    return float(np.abs(np.linalg.eigvals(M)).max())


def analysis(des) -> None:
    """Print the convergence analysis of the derived parameters on the identified loop."""
    h = 1.0 / des.robot.loop_hz
    f = np.arange(0, 301, 10.0); w = 2 * np.pi * f * h
    worst = {"added stiffness": np.ones(len(f)), "loaded body": np.ones(len(f))}
    for leg in range(N_LEGS):
        A, B = des.models[leg].A, des.models[leg].B
        L, ff = des.controllers[leg].L, des.identification.ff_models[leg]
        Ta, rad = closed_loop_T(A, B, L, ff, w, des.controllers[leg].Li)
        if leg == 0:
            ph = np.degrees(np.unwrap(np.angle(Ta[:, 1, 1])))
            m = -np.polyfit(f[:11], ph[:11], 1)[0] / 360 / h
            print(f"air loop (FL): spectral radius {rad:.4f}; |T(0)| swing {abs(Ta[0, 0, 0]):.3g}, "
                  f"lift {abs(Ta[0, 1, 1]):.3g} m/V; lift phase 0..100 Hz by 10: "
                  f"{np.round(ph[:11]).astype(int).tolist()} deg; best constant lead {m:.1f} ticks")
        fams = {"added stiffness": [contact_model(A, B, h, chans=(0, 1), **kw) for kw in CONTACT_FAMILY],
                "loaded body": [loaded_model(A, B, h, mu, zeta=z) for mu in (3.0, 10.0, 30.0)
                                for z in (0.05, 0.5)]}
        for name, models in fams.items():
            for Am, Bm in models:
                Acl, Bcl = _closed_step(Am, Bm, L, ff, des.controllers[leg].Li)
                nn = Acl.shape[0]
                C = np.zeros((2, nn)); C[0, 0] = 1; C[1, 2] = 1
                Tc = np.array([C @ np.linalg.solve(np.exp(1j * x) * np.eye(nn) - Acl, Bcl) for x in w])
                for a in range(2):
                    worst[name] = np.minimum(worst[name], np.cos(np.angle(Tc[:, a, a])
                                                                 - np.angle(Ta[:, a, a])))
    for name, c in worst.items():
        bad = np.flatnonzero(c <= 0)
        print(f"{name}: worst cos(phase error of the air lead), 0..150 Hz by 10: "
              f"{np.round(c[:16], 2).tolist()}; leaves the half plane at "
              f"{f[bad[0]] if len(bad) else None} Hz")
    for fr in (10.0, 20.0, 30.0, 40.0, 50.0):
        p = derived_parameters(des, fr)
        lr = Learning(des, fr, p["f_cut_Hz"], p["g"], p["q"])
        N = int(round(des.robot.loop_hz / fr))
        rows = []
        for duty in (0.3, 0.5, 0.7):
            stance = np.arange(N) / N < duty
            for leg in (0, 3):
                A, B = des.models[leg].A, des.models[leg].B
                rows.append(("stiff", max(lifted_radius(des, leg, fr, lr, stance,
                                                        contact_model(A, B, h, chans=(0, 1), **kw))
                                          for kw in CONTACT_FAMILY)))
                rows.append(("body", max(lifted_radius(des, leg, fr, lr, stance,
                                                       loaded_model(A, B, h, mu)) for mu in (3.0, 10.0, 30.0))))
        st = max(r for k, r in rows if k == "stiff"); bd = max(r for k, r in rows if k == "body")
        print(f"{fr:g} Hz: H {lr.H}, g {p['g']}, q {p['q']}: LTI rho air+stiffness family max "
              f"{lr.rho.max():.4f}; lifted stride (stance duty 0.3-0.7): stiffness {st:.4f}, "
              f"loaded body {bd:.4f}", flush=True)


def with_integral(des):
    """The design with integral action (k_i derived, benchmarks/whole_robot_integral.py's
    rule): same identification, references, feed-forward, estimator."""
    k_i = derived_k_i(des.identification, des.options.k_p, des.options.k_d, des.options.k_u,
                      des.reference_set)[0]
    return design(des.identification, dataclasses.replace(des.options, k_i=k_i),
                  des.reference_set, reuse=des)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--refs", default="trot-30,pronk-10")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--f-cut", type=float, default=None, help="Q-filter cut-off, Hz (default: derived)")
    ap.add_argument("--g", type=float, default=None, help="gain fraction of 1/|T(0)| (default: derived)")
    ap.add_argument("--q", type=float, default=None, help="forgetting factor (default: derived)")
    ap.add_argument("--du-max", type=float, default=112.5)
    ap.add_argument("--headroom", type=float, default=None,
                    help="keep u_f + du this far inside the drive limits, V")
    ap.add_argument("--anti-windup", action="store_true", help="no learning on railed ticks")
    ap.add_argument("--warm", type=float, default=0.0,
                    help="start from the table a training run (seed 100) of this many seconds learned")
    ap.add_argument("--baseline", action="store_true", help="also the compiled firmware, no learning")
    ap.add_argument("--float-baseline", action="store_true", help="also the float loop, no learning")
    ap.add_argument("--out", default=None, help="json of the results")
    ap.add_argument("--analysis", action="store_true", help="print the convergence analysis only")
    ap.add_argument("--integral", action="store_true",
                    help="on the design with integral action (k_i derived) instead of the paper's law")
    args = ap.parse_args()
    des = load_design(args.design)
    if args.integral:
        des = with_integral(des)
    if args.analysis:
        analysis(des)
        return
    core = build_core(des)
    results = {}
    for key in args.refs.split(","):
        gait, freq = parse_reference_key(key)
        row = {}
        if args.baseline:
            r = run(des, RunSpec(gait, freq, seconds=args.seconds, seed=args.seed),
                    allow_hard_stop=True, check_twin=False)
            row["fixed, no learning"] = windows({**r.trajectory, "hard_stop_m": WholeRobotPlant(des.robot).hard_stop_m,
                                                 "period_s": 1 / des.robot.loop_hz}, freq)
        if args.float_baseline:
            tr = run_learning(des, core, gait, freq, args.seconds, args.seed, None, 0.0)
            row["float, no learning"] = windows(tr, freq)
        p = derived_parameters(des, freq)
        fc = args.f_cut if args.f_cut is not None else p["f_cut_Hz"]
        g = args.g if args.g is not None else p["g"]
        q = args.q if args.q is not None else p["q"]
        learn = Learning(des, freq, fc, g, q)
        t0 = time.perf_counter()
        W0 = None
        if args.warm > 0:
            W0 = run_learning(des, core, gait, freq, args.warm, 100, learn, args.du_max,
                              args.headroom, args.anti_windup)["W"]
        tr = run_learning(des, core, gait, freq, args.seconds, args.seed, learn, args.du_max,
                          args.headroom, args.anti_windup, W0)
        w = windows(tr, freq)
        nm = tr["norms"]
        k = len(nm)
        w["W_norm_V"] = [round(float(nm[int(i)]), 1) for i in np.linspace(0, k - 1, 7)] if k else []
        w["du_max_V"] = round(float(np.abs(tr["du_V"]).max()), 1)
        w["params"] = {"H": learn.H, "f_cut_Hz": fc, "g": g, "q": q,
                       "rho_max": round(float(learn.rho.max()), 3)}
        w["wall_s"] = round(time.perf_counter() - t0, 1)
        row["learning"] = w
        results[key] = row
        print(key, json.dumps(row), flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=1)


#: the body's slowest mode, `hamrgen robot show` (the description's body on its floor,
#: linearised about standing): roll 20.3 Hz at zeta 0.04, so tau = 1 / (zeta w) = 0.196 s
BODY_TAU_S = 1.0 / (0.04 * 2 * math.pi * 20.3)
#: the learning's time constant against it (time-scale separation: the gait settles onto
#: its new periodic orbit before the table moves appreciably)
SEPARATION = 5.0
#: the periodic error the forgetting factor may leave, fraction
RESIDUAL = 0.05
#: the Q-filter's cut-off: the highest frequency at which the air-phase-compensated learning
#: still converges for every contact model of CONTACT_FAMILY (analysis(): 100-120 Hz)
F_CUT_HZ = 100.0


def derived_parameters(des, freq: float) -> dict:
    """gamma = g / |T_aa(0)|, g = 1 / (tau_L f) with tau_L = SEPARATION x the body's slowest
    time constant (one stride's update removes the fraction g of the periodic error at low
    harmonics: 1/g strides = tau_L seconds); q = 1 - g RESIDUAL / (1 - RESIDUAL) (the
    steady-state periodic error left, (1 - q) / (1 - q + g q), is RESIDUAL)."""
    g = min(0.5, 1.0 / (SEPARATION * BODY_TAU_S * freq))
    q = 1.0 - g * RESIDUAL / (1.0 - RESIDUAL)
    return {"f_cut_Hz": F_CUT_HZ, "g": round(g, 4), "q": round(q, 5)}


if __name__ == "__main__":
    main()
