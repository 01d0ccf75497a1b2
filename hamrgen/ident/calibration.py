"""Sensor calibration (paper, Calibration section), from recorded or simulated runs.

Per actuator channel:

1. Offsets and noise, from a record at rest (drive held at u_0, "zero input"): the mean of
   each ADC reading minus the commanded voltage is its offset (removed from all later
   readings); the variance of the mean-subtracted readings gives N^H (V^m) and N^D (V),
   at least the quantisation noise LSB^2 / 12. At rest a constant input is not dithered
   when the ADC noise is below an LSB, so the mean is biased by up to half an LSB: the
   V^m offset is corrected from the moving record in step 2.
2. Sensor law, from a record with ground truth (the displacement sensor; the simulation's
   truth plays that role), over the identification multisine (5-200 Hz, in air). The law
   i_m = (V^m - V)/R_s - beta C dV/dt - V/R, qdot = alpha i_m, is discretised by
   integrating it over one tick (a charge balance) instead of differencing V. The shunt
   current changes within a tick (R_s C ~ 1.5 ms against h = 0.4 ms), so the paper's
   backward difference of V costs about 10 points of fit; the charge form does not. With
   the DAC holding each command and the amplifier settling within the tick,

       q_k - q_{k-1} = g1 (V^m_k - V_{k-1}) + g2 (V^m_{k-1} - V_{k-1}) + g3 (V_k - V_{k-1})
                       + g5 (V1_k - V1_{k-1}) + g6 (cb(V_k) - cb(V_{k-1}))

   * g1 + g2 = alpha h / R_s: the integral of V^m over the tick, split by the amplifier's
     settling; g3 = -alpha (beta C + h / (2 R_s)).
   * Only differences appear: a constant level (u_0, an offset error) gives no increment,
     so the position estimate cannot drift (the DC leakage this ignores is below 1e-4 of
     the shunt current at rest).
   * The capacitance is frequency dependent (dielectric relaxation): V1 is V through a
     first-order low-pass of time constant tau_1, chosen by a grid search on the fit;
     g5 carries the relaxing part of the charge.
   * The capacitance is voltage dependent: cb(V) = u_0 ((V - u_0)/u_0)^3 carries the
     charge's cubic part.

   The g's come from least squares against the true increments, summed over blocks of
   10 ms (the estimator integrates the increments, so slow errors matter most, while
   per-tick residuals are dominated by ADC noise). With the board's nominal R_s they give
   alpha, the effective capacitance beta C, and from the relaxing branch the actuator's
   effective C and parallel R at 10 and 50 Hz (the paper's voltage- and frequency-
   dependent C and R). The DC leakage itself is below one ADC LSB of shunt drop and is not
   resolved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hamrgen.errors import IdentificationError
from hamrgen.trajectory import Trajectory


BLOCK = 25
TAU1_GRID_S: tuple[float, ...] = (0.5e-3, 1e-3, 2e-3, 3e-3, 5e-3, 8e-3, 13e-3, 20e-3, 50e-3)


@dataclass(frozen=True)
class ChannelCalibration:
    """Calibration of one actuator's sensing channel (SI units)."""

    offset_vm_V: float
    offset_v_V: float
    noise_var_vm_V2: float     # N^H
    noise_var_v_V2: float      # N^D
    g1: float                  # m/V: V^m_k - V_{k-1}
    g2: float                  # m/V: V^m_{k-1} - V_{k-1}
    g3: float                  # m/V: V_k - V_{k-1}
    g5: float                  # m/V: dielectric branch increment
    g6: float                  # m/V: cubic charge increment
    tau1_s: float              # dielectric relaxation time constant
    offset_vm_motion_V: float  # correction of the rest record's V^m offset from the moving record
    alpha_m_per_s_per_A: float
    capacitance_F: float       # effective high-frequency beta C
    capacitance_10Hz_F: float  # effective C at 10 and 50 Hz (with the relaxing part)
    capacitance_50Hz_F: float
    resistance_10Hz_ohm: float | None  # effective parallel R at 10 and 50 Hz (dielectric
    resistance_50Hz_ohm: float | None  # loss); None where the fit shows no loss
    fit_percent: float         # 100 (1 - NRMSE) of the increment fit
    fit_backward_difference_percent: float  # the paper's velocity form, for comparison


def lowpass(v: np.ndarray, a: float) -> np.ndarray:
    """First-order low-pass along axis 0: y_k = a y_{k-1} + (1 - a) v_k, y_0 = v_0."""
    y = np.empty_like(v, dtype=float)
    y[0] = v[0]
    for k in range(1, v.shape[0]):
        y[k] = a * y[k - 1] + (1 - a) * v[k]
    return y


def cubic_V(v: np.ndarray, u0_V: float) -> np.ndarray:
    """cb(V) = u_0 ((V - u_0) / u_0)^3, volts."""
    return u0_V * ((v - u0_V) / u0_V) ** 3


def features(vm: np.ndarray, v: np.ndarray, u0_V: float, tau1_s: float, h_s: float) -> np.ndarray:
    """Regressors of the sensor law for ticks 1..T-1 of one channel, shape (T-1, 5)."""
    v1 = lowpass(v, float(np.exp(-h_s / tau1_s)))
    cb = cubic_V(v, u0_V)
    return np.c_[vm[1:] - v[:-1], vm[:-1] - v[:-1], v[1:] - v[:-1], np.diff(v1), np.diff(cb)]


def readings_V(traj: Trajectory, offsets: tuple[np.ndarray, np.ndarray] | None = None,
               ) -> tuple[np.ndarray, np.ndarray]:
    """V^m and V in volts (T, 8) from ADC counts, offsets removed when given."""
    lsb = float(traj.meta["adc_lsb_V"])
    vm = traj.adc_vm_counts * lsb
    v = traj.adc_v_counts * lsb
    if offsets is not None:
        vm = vm - offsets[0]
        v = v - offsets[1]
    return vm, v


def offsets_and_noise(rest: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(offset_vm, offset_v, var_vm, var_v), each (8,), from a record at rest."""
    cmd = rest.dac_counts * float(rest.meta["dac_lsb_V"])
    if np.ptp(rest.dac_counts, axis=0).max() != 0:
        raise IdentificationError("calibration: the rest record must hold the drive constant (zero input)")
    vm, v = readings_V(rest)
    # In motion a reading is at least as noisy as its quantisation (LSB^2 / 12); at rest
    # an ADC whose noise is below an LSB shows less (a constant input is not dithered),
    # or more (it sits on a code boundary): the floor keeps the estimator from trusting
    # a coarse ADC more than it can be trusted.
    q = float(rest.meta["adc_lsb_V"]) ** 2 / 12
    return (vm.mean(0) - cmd.mean(0), v.mean(0) - cmd.mean(0), np.maximum(vm.var(0), q),
            np.maximum(v.var(0), q))


def sensor_law(traj: Trajectory, offsets: tuple[np.ndarray, np.ndarray], shunt_ohm: np.ndarray,
               u0_V: float) -> list[dict[str, float]]:
    """Least-squares sensor-law coefficients per channel against ``traj``'s true increments."""
    if "q_m" not in traj.truth:
        raise IdentificationError("calibration needs ground-truth deflection (q_m) in the record "
                        "(a displacement sensor)")
    vm, v = readings_V(traj, offsets)
    q = traj.truth["q_m"]
    h = 1.0 / traj.loop_hz
    out = []
    for c in range(vm.shape[1]):
        y = np.diff(q[:, c])
        if np.std(y) == 0 or np.std(v[:, c]) < 1e-3:
            raise IdentificationError(f"calibration of channel {c}: the record does not excite it")
        # Fit increments over blocks of BLOCK ticks (10 ms at 2.5 kHz): the estimator integrates these
        # increments, so slow errors matter most, while per-tick residuals are dominated by
        # ADC noise; over a block the V terms telescope and the noise averages.
        best = None
        nb = len(y) // BLOCK
        yb = y[:nb * BLOCK].reshape(nb, BLOCK).sum(axis=1)
        for tau1 in TAU1_GRID_S:
            F = features(vm[:, c], v[:, c], u0_V, tau1, h)
            # a constant column: the increment a residual V^m - V offset would add
            Xb = np.c_[F[:nb * BLOCK].reshape(nb, BLOCK, -1).sum(axis=1), np.full(nb, BLOCK)]
            g, *_ = np.linalg.lstsq(Xb, yb, rcond=None)
            res_b = float(np.linalg.norm(yb - Xb @ g))
            if best is None or res_b < best[0]:
                best = (res_b, tau1, g)
        _, tau1, g = best
        g1, g2, g3, g5, g6, c0 = (float(x) for x in g)
        # The rest record's mean reading is biased by up to half an LSB when the ADC
        # noise is below an LSB (nothing dithers a constant input); the moving record is
        # dithered by the motion. An offset error e of V^m - V adds (g1 + g2) e to every
        # increment, which the estimator would integrate into a position drift, so the
        # constant column measures it and the V^m offset takes it up.
        dvm = -c0 / (g1 + g2) if g1 + g2 > 0 else 0.0
        vm_c = vm[:, c] - dvm
        res = float(np.linalg.norm(y - features(vm_c, v[:, c], u0_V, tau1, h) @ g[:5]))
        alpha = shunt_ohm[c] * (g1 + g2) / h
        if g1 <= 0 or alpha <= 0:
            raise IdentificationError(f"calibration of channel {c}: sensor-law fit gave g1={g1:.3g}, "
                            f"alpha={alpha:.3g}; both must be positive (is the channel wired?)")
        norm = float(np.linalg.norm(y - y.mean()))
        # The relaxing branch: i_1 = C_1 dV1/dt with V1 = V low-passed by tau_1, so
        # C_1 = -g5 / alpha; it adds C_1 / (1 + (w tau)^2) to C and a loss conductance
        # C_1 w^2 tau / (1 + (w tau)^2) (the frequency-dependent C and R of the actuator).
        c1 = -g5 / alpha
        cap_hf = -g3 / alpha - h / (2 * shunt_ohm[c])
        at = {}
        for f in (10.0, 50.0):
            wt = 2 * np.pi * f * tau1
            at[f"capacitance_{f:g}Hz_F"] = float(cap_hf + c1 / (1 + wt ** 2))
            g_loss = c1 * (2 * np.pi * f) * wt / (1 + wt ** 2)
            at[f"resistance_{f:g}Hz_ohm"] = float(1 / g_loss) if g_loss > 0 else None
        # The paper's form, qdot = c1 (V^m - V) - c2 V - c3 dV (backward difference), for the record.
        qd = np.diff(q[:, c]) / h
        Xp = np.c_[vm_c[1:] - v[1:, c], -v[1:, c], -(v[1:, c] - v[:-1, c])]
        cp, *_ = np.linalg.lstsq(Xp, qd, rcond=None)
        fit_p = 100 * (1 - np.linalg.norm(qd - Xp @ cp) / np.linalg.norm(qd - qd.mean()))
        out.append({"g1": g1, "g2": g2, "g3": g3, "g5": g5, "g6": g6, "tau1_s": tau1,
                    "offset_vm_motion_V": float(dvm),
                    "alpha_m_per_s_per_A": float(alpha),
                    "capacitance_F": float(cap_hf), **at,
                    "fit_percent": 100 * (1 - res / norm),
                    "fit_backward_difference_percent": float(fit_p)})
    return out


def calibrate(rest: Trajectory, excited: Trajectory, shunt_ohm: np.ndarray,
              u0_V: float) -> list[ChannelCalibration]:
    """Full per-channel calibration from a rest record and an excited record with truth."""
    ovm, ov, nvm, nv = offsets_and_noise(rest)
    law = sensor_law(excited, (ovm, ov), shunt_ohm, u0_V)
    return [ChannelCalibration(float(ovm[c] + law[c]["offset_vm_motion_V"]), float(ov[c]),
                               float(nvm[c]), float(nv[c]), **law[c])
            for c in range(len(law))]
