"""The offline design: an identification -> estimators, LQR gains, references, feed-forward.

Everything the on-board loop needs is computed here from an
:class:`~hamrgen.ident.identification.Identification` and the board's electronics
specification (bias, limits, DAC/ADC scales, loop rate). The plant's physical parameters
are never read.

Options say what they invalidate: :class:`~hamrgen.ident.identification.IdentOptions`
(records, seed) change the identification; :class:`DesignOptions` (weights, noise scales,
gate, recovery) change the gains only; :class:`ReferenceSet` (gaits, frequencies, shape)
changes the references and their feed-forward only.
"""

from __future__ import annotations

import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from functools import cached_property, partial
from typing import Callable

import control
import numpy as np

from hamrgen.design.controller import Controller, design_controller
from hamrgen.design.estimator import Estimator, design_estimator
from hamrgen.design.anchor import idle_threshold_m, innovation_limit_V, reference_threshold_m
from hamrgen.design.landing import landing_innovation_V, landing_ticks
from hamrgen.design.stance import stance_load_V, supported_fraction
from hamrgen.design.guard import GUARDED
from hamrgen.design.learning import (LEARNED, LearningPlan, body_time_constant_s, checked_loops, dc_gain_m_per_V,
                                     leak_m_per_V, plan_reference)
from hamrgen.design.feedforward import Feedforward, periodic_feedforward
from hamrgen.design.references import (TABLE1_AMPLITUDE_M, GaitSpec, Reference,
                                       build_reference)
from hamrgen.ident.calibration import ChannelCalibration
from hamrgen.ident.ffmodel import FeedforwardModel
from hamrgen.ident.identification import Identification
from hamrgen.ident.model import TransmissionModel
from hamrgen.plant.body_modes import floating_base_modes
from hamrgen.plant.drives import STRIDE_FREQS_HZ
from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot
from hamrgen.errors import DesignError

Progress = Callable[[str], None]


#: the anchoring veto's latch, ticks: longer than any anchor window (it is released when
#: the lift leaves its window), within a 16-bit count
ANCHOR_LATCH_TICKS = 65535
#: the anchoring veto applies (and latches) only after this many time constants of an
#: anchored stretch (the model-trusting filter's slowest error mode); before, the
#: innovation is the estimate converging onto the model: one, the error down to 1/e.
#: Measured on the default robot (docs/design.md, "The veto, latched"): after 1 tick the
#: rig's changed leakage locks the anchor out (23.7 % at 12 s), after 2-3 time constants
#: the whole robot's 10 Hz sine keeps 7-14 %; after one both hold
ARM_TIME_CONSTANTS = 1.0


#: stop_guard's value for "chosen from the robot's runs" (hamrgen.whole.guard_choice)
STOP_GUARD_AUTO = "auto"


@dataclass(frozen=True)
class DesignOptions:
    """Gains and estimator tuning. ``None``: chosen for the robot (docs/design.md,
    "Tuning"): searched against the float loop's validation metrics
    (:func:`hamrgen.tuning.tune`), or derived from the robot's own data. A number
    overrides (``k_i = 0``: no integral action, the paper's law)."""

    k_p: float | None = None   # LQR weight on position error, 1/m^2 (searched)
    k_d: float | None = None   # LQR weight on velocity error, (s/m)^2 (derived from k_p and
                               # the body's slowest mode)
    k_u: float = 1.0           # LQR weight on drive, 1/V^2: the unit the others are scaled to
    k_i: float | None = None   # LQR weight on the integrated position error, 1/m^2: None,
                               # derived (integral action on the lifts, off on the rig's
                               # fixed floor; docs/design.md "Integral action"); 0: none,
                               # the paper's law
    process_noise_scale: float | None = None  # multiplier of W^p (searched)
    innovation_gate_V: float | None = None    # innovations beyond skip the update (derived)
    recovery_process_noise_scale: float = 1.0  # after a gated tick: the identified W^p itself
    recovery_s: float | None = None  # how long the recovery gain is used, s (derived)
    # Anchoring (docs/design.md, "Anchoring"): the recovery gain is also used where the leg
    # is in the air, its predicted lift position in the top ``anchor_fraction`` of its
    # reference's stroke and both innovations within ``anchor_sigmas`` of the
    # model-trusting filter's; 0: never
    anchor_fraction: float = 0.3
    anchor_sigmas: float = 3.0
    # a veto latched to the end of its anchor window (a contact shows in the innovation
    # where it begins, not while it lasts); False: the veto acts on its own tick only
    anchor_latch: bool = True
    # Landings and the gate (hamrgen.design.landing): a closure no longer than a landing
    # can cause uses the innovation clipped to the gate and no recovery gain; False: every
    # gated tick drops its measurement and starts the recovery (the earlier rule)
    landing_clip: bool = True
    # A stride-phase learning feed-forward on the running robot (hamrgen.design.learning,
    # docs/design.md): "off", "lift" (the lift actuators, which carry the body) or "both";
    # learned harmonics up to ``learn_cut_Hz`` (None: the body's slowest floating-base
    # mode, :func:`slowest_body_mode_Hz`) and only those that converge on every checked
    # loop (in air and in contact); learned on the references whose body never flies
    learning: str = "lift"
    learn_cut_Hz: float | None = None
    # Which actuators integral action (k_i > 0) integrates: "lift" (the lifts, which carry
    # the body's weight in stance: half the integrators, the same running robot) or "both"
    # (docs/design.md, "Integral action")
    integral: str = "lift"
    # The stop guard (hamrgen.design.guard, docs/design.md): outside the references'
    # envelope the command pushes an actuator back from its hard stop, with the whole drive
    # range at the nearer stop: "lift" (the transmissions a landing pushes), "both", or
    # "off" (the paper's law: its engaged loop is not stable; docs/design.md "The stop
    # guard"), or "auto" (the default): the lifts' guard on the references whose run on the
    # whole robot under the law holds a lift past its stop and which the guard then helps,
    # chosen by hamrgen.whole.guard_choice where a design is made with the body in reach
    # (the build, `hamrgen design`, the API); the design layer alone resolves it to "off"
    stop_guard: str = "auto"
    # The references the guard acts on (their keys, e.g. "pronk-10Hz"); empty: every
    # reference. The others run the paper's law, command for command (docs/design.md, "The
    # guard on the references that need it")
    stop_guard_refs: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.stop_guard not in ("off", STOP_GUARD_AUTO, *GUARDED):
            raise DesignError(f"design option stop_guard = {self.stop_guard!r}: give 'off', "
                              f"'{STOP_GUARD_AUTO}', {', '.join(repr(k) for k in GUARDED)}")
        refs = self.stop_guard_refs
        if not isinstance(refs, (list, tuple)) or not all(isinstance(k, str) for k in refs):
            raise DesignError(f"design option stop_guard_refs = {refs!r}: give a list of reference "
                              "keys, e.g. [\"pronk-10Hz\"] (empty: every reference)")
        # one spelling per choice (a design file's list, any order, repeats): one hash, one reuse
        object.__setattr__(self, "stop_guard_refs", tuple(sorted(set(refs))))
        if refs and self.stop_guard == "off":
            raise DesignError(f"design option stop_guard_refs = {list(refs)}: the stop guard is "
                              "off; give stop_guard = 'lift' (or 'both') with it")
        if refs and self.stop_guard == STOP_GUARD_AUTO:
            raise DesignError(f"design option stop_guard_refs = {list(refs)}: stop_guard = "
                              f"'{STOP_GUARD_AUTO}' chooses the references from the robot's runs; "
                              "give stop_guard = 'lift' (or 'both') to name them yourself")
        if self.learning not in ("off", *LEARNED):
            raise DesignError(f"design option learning = {self.learning!r}: give 'off', "
                              f"{', '.join(repr(k) for k in LEARNED)}")
        if self.integral not in INTEGRATED:
            raise DesignError(f"design option integral = {self.integral!r}: give "
                              f"{', '.join(repr(k) for k in INTEGRATED)}")
        if self.learn_cut_Hz is not None and not (
                isinstance(self.learn_cut_Hz, (int, float)) and np.isfinite(self.learn_cut_Hz)
                and self.learn_cut_Hz >= 0):
            raise DesignError(f"design option learn_cut_Hz = {self.learn_cut_Hz!r}: must be >= 0 Hz "
                              "(or null: the body's slowest floating-base mode)")

    @property
    def resolved(self) -> bool:
        return None not in (self.k_p, self.k_d, self.k_i, self.process_noise_scale,
                            self.innovation_gate_V, self.recovery_s)


#: integral action's actuators by option value (0 swing, 1 lift)
INTEGRATED = {"lift": (1,), "both": (0, 1)}


#: Starting values where nothing searched or derived them (docs/design.md, "Tuning"):
#: the centre of the process-noise search grid and the gate's value on the embedded robot.
NOMINAL_PROCESS_NOISE_SCALE = 1e8
NOMINAL_GATE_V = 30.0
#: Bryson's rule for the LQR position weight: the tolerated position error is this
#: fraction of the largest reference amplitude, against 1 V of drive (k_u = 1 / V^2).
POSITION_TOLERANCE_FRACTION = 0.02


def nominal_k_p(reference_set: "ReferenceSet") -> float:
    """Bryson's rule on the references' amplitudes, rounded to the decade (the centre
    of the k_p search)."""
    amp = max([TABLE1_AMPLITUDE_M[g] for g in reference_set.gaits] or [TABLE1_AMPLITUDE_M["sine"]])
    return 10.0 ** round(np.log10(1.0 / (POSITION_TOLERANCE_FRACTION * amp) ** 2))


def derived_k_d(k_p: float, robot: Robot) -> float:
    """Velocity weight: Bryson's rule with the body's slowest floating-base mode as the
    velocity scale, k_d = k_p / w_b^2 (w_b = 2 pi f_b): a velocity error costs what a
    position error of the same size at that mode costs. Below w_b the position term
    rules, as before; at and above it the LQR damps the leg against its reference, which is
    what keeps stance legs that track their references from feeding the body's modes
    (docs/design.md, "The velocity weight"). f_b is the description's own
    (:func:`slowest_body_mode_Hz`)."""
    w = 2.0 * math.pi * slowest_body_mode_Hz(robot)
    return k_p / w ** 2


def slowest_body_mode_Hz(robot: Robot) -> float:
    """The lowest of the description's floating-base modes (heave, roll, pitch of the body
    standing on its floor: :func:`hamrgen.plant.body_modes.floating_base_modes`, computed
    once per description), Hz."""
    return min(m.freq_Hz for m in floating_base_modes(robot).modes)


#: Integral action's time constant T_i, the larger of two floors: INTEGRAL_TIME_RATIO x the
#: proportional loop's slowest closed-loop time constant (integral action slower than the
#: loop it trims keeps the loop's phase margin), and INTEGRAL_STRIDES strides of the
#: fastest reference (the integral trims the stance load's mean over strides; faster, it
#: chases each landing's impact, which varies from stride to stride, and on the running
#: robot made the 50 Hz trot's error erratic: docs/design.md, "Integral action").
INTEGRAL_TIME_RATIO = 2.0
INTEGRAL_STRIDES = 2.0


def derived_k_i(ident: Identification, k_p: float, k_d: float, k_u: float,
                reference_set: "ReferenceSet") -> tuple[float, dict]:
    """Weight on the integrated position error: k_p / T_i^2, so that an error held for
    T_i ticks costs what the same position error costs (Bryson's rule on the integral),
    with T_i in ticks as above. Returns k_i and the derivation's figures."""
    taus = []
    for m in ident.models:
        c = design_controller(m, k_p, k_d, k_u, ident.board.v_min_V, ident.board.v_max_V)
        rho = float(np.max(np.abs(np.linalg.eigvals(m.A - m.B @ c.L))))
        taus.append(-1.0 / np.log(rho))
    loop_floor = INTEGRAL_TIME_RATIO * max(taus)
    freqs = list(reference_set.freqs_Hz) if reference_set.gaits else []
    stride_floor = INTEGRAL_STRIDES * ident.robot.loop_hz / max(freqs) if freqs else 0.0
    t_i = max(loop_floor, stride_floor)
    return k_p / t_i ** 2, {"tau_closed_loop_ticks": round(max(taus), 3),
                            "loop_floor_ticks": round(loop_floor, 3),
                            "stride_floor_ticks": round(stride_floor, 3),
                            "integral_time_ticks": round(t_i, 3)}


def recovery_time_constants_s(ident: Identification, recovery_process_noise_scale: float
                              ) -> np.ndarray:
    """Time constant (s) of the recovery filter's slowest error mode, per transmission:
    -h / ln(rho) with rho the spectral radius of (I - K H) A of the recovery gain."""
    h = ident.robot.period_s
    return np.array([h * error_time_constant_ticks(
        design_estimator(m, *ident.leg_calibration(i), recovery_process_noise_scale))
        for i, m in enumerate(ident.models)])


def error_time_constant_ticks(e) -> float:
    """Time constant, ticks, of estimator ``e``'s slowest error mode: -1 / ln(rho), rho
    the spectral radius of (I - K H) A."""
    rho = float(np.max(np.abs(np.linalg.eigvals((np.eye(e.A.shape[0]) - e.K @ e.H) @ e.A))))
    return -1.0 / np.log(rho)


def derived_recovery_s(ident: Identification, gate_V: float,
                       recovery_process_noise_scale: float) -> tuple[float, dict]:
    """How long the recovery gain is used after the last gated tick: long enough for the
    recovery filter's slowest error mode to bring the largest error the gate lets through
    (an innovation of ``gate_V``; the ADC's full scale when the gate is open) down to one
    ADC LSB, i.e. tau ln(gate / LSB), rounded up to whole ticks. Returns the duration and
    the derivation's figures (docs/design.md, "Innovation gate")."""
    board, h = ident.board, ident.robot.period_s
    largest_V = min(gate_V, board.adc_max * board.adc_lsb_V)
    tau = float(recovery_time_constants_s(ident, recovery_process_noise_scale).max())
    ticks = int(np.ceil(tau / h * np.log(max(largest_V / board.adc_lsb_V, np.e))))
    return ticks * h, {"tau_ms": 1e3 * tau, "largest_error_V": largest_V,
                       "adc_lsb_V": board.adc_lsb_V, "ticks": ticks}


def resolve(ident: Identification, options: DesignOptions,
            reference_set: "ReferenceSet") -> tuple[DesignOptions, dict[str, str]]:
    """``options`` with every ``None`` filled by its nominal or derived value, and where
    each value came from ('option', 'nominal', 'derived')."""
    src: dict[str, str] = {}
    vals = {}
    for name, nominal in (("k_p", lambda: nominal_k_p(reference_set)),
                          ("process_noise_scale", lambda: NOMINAL_PROCESS_NOISE_SCALE),
                          ("innovation_gate_V", lambda: NOMINAL_GATE_V)):
        given = getattr(options, name)
        vals[name] = given if given is not None else nominal()
        src[name] = "option" if given is not None else "nominal"
    vals["k_d"] = options.k_d if options.k_d is not None else derived_k_d(vals["k_p"], ident.robot)
    src["k_d"] = "option" if options.k_d is not None else "derived"
    vals["k_i"] = (options.k_i if options.k_i is not None else
                   derived_k_i(ident, vals["k_p"], vals["k_d"], options.k_u, reference_set)[0])
    src["k_i"] = "option" if options.k_i is not None else "derived"
    if options.recovery_s is not None:
        vals["recovery_s"] = options.recovery_s
    else:
        vals["recovery_s"] = derived_recovery_s(ident, vals["innovation_gate_V"],
                                                options.recovery_process_noise_scale)[0]
    src["recovery_s"] = "option" if options.recovery_s is not None else "derived"
    src["k_u"] = src["recovery_process_noise_scale"] = "option"
    if options.stop_guard == STOP_GUARD_AUTO:
        # the law until the whole robot's runs choose (hamrgen.whole.guard_choice)
        vals["stop_guard"] = "off"
        src["stop_guard"] = src["stop_guard_refs"] = "auto: the law (no runs of the body chose)"
    return replace(options, **vals), src


@dataclass(frozen=True)
class ReferenceSet:
    """The references a design carries: every gait at every stride frequency, one shape."""

    gaits: tuple[str, ...] = ("trot", "pronk")
    freqs_Hz: tuple[float, ...] = STRIDE_FREQS_HZ
    s1: float = 60.0
    s2: float = -25.0
    s3: float = 50.0

    def specs(self) -> list[GaitSpec]:
        return [GaitSpec(g, f, self.s1, self.s2, self.s3) for g in self.gaits for f in self.freqs_Hz]


@dataclass(frozen=True)
class Design:
    """A complete design: what it was designed from, and everything designed."""

    identification: Identification
    options: DesignOptions          # resolved: every value a number
    reference_set: ReferenceSet
    estimators: tuple[Estimator, ...]
    controllers: tuple[Controller, ...]
    references: dict[str, Reference] = field(default_factory=dict)
    feedforward: dict[str, list[Feedforward]] = field(default_factory=dict)
    requested: DesignOptions | None = None  # as asked (None: chosen for the robot)
    tuning: dict = field(default_factory=dict)  # where each value came from, the search's record

    @property
    def robot(self) -> Robot:
        return self.identification.robot

    @property
    def calibration(self) -> tuple[ChannelCalibration, ...]:
        return self.identification.calibration

    @property
    def models(self) -> tuple[TransmissionModel, ...]:
        return self.identification.models

    @property
    def ff_models(self) -> tuple[FeedforwardModel, ...]:
        return self.identification.ff_models

    @property
    def board(self) -> Board:
        return self.identification.board

    @property
    def u0_V(self) -> float:
        return self.board.u0_V

    @property
    def adc_offsets_V(self) -> tuple[np.ndarray, np.ndarray]:
        return self.identification.adc_offsets_V

    @cached_property
    def recovery_estimators(self) -> tuple[Estimator, ...]:
        """The recovery filter of each transmission: the same models and calibration with
        process-noise scale ``recovery_process_noise_scale`` (the DARE again, so nothing
        extra is stored)."""
        ident = self.identification
        return tuple(design_estimator(m, *ident.leg_calibration(i),
                                      self.options.recovery_process_noise_scale)
                     for i, m in enumerate(self.models))

    @property
    def recovery_gains(self) -> np.ndarray:
        """Kalman gains (4, 6, 2) of the recovery filter. Used for ``recovery_s`` after the
        innovation gate closed and while anchored: its error dynamics settle in
        milliseconds, where the nominal filter's slowest error mode takes ~20 s
        (docs/design.md, section 4)."""
        return np.stack([e.K for e in self.recovery_estimators])

    @property
    def anchoring(self) -> bool:
        return self.options.anchor_fraction > 0

    @cached_property
    def anchor_innovation_V(self) -> np.ndarray:
        """(4, 2): the innovations within which a tick may anchor (hamrgen.design.anchor)."""
        return np.stack([innovation_limit_V(e, self.options.anchor_sigmas)
                         for e in self.recovery_estimators])

    @property
    def anchor_idle_m(self) -> np.ndarray:
        """(4,): the lift position above which a disabled core anchors."""
        return np.full(len(self.robot.legs), idle_threshold_m(TABLE1_AMPLITUDE_M["sine"],
                                                              self.options.anchor_fraction))

    @property
    def anchor_latch_ticks(self) -> int:
        """How long a veto holds the anchor off, ticks (0: no latch). The latch is cleared
        when the lift leaves its anchor window, so this only has to outlast any window,
        of any reference or operator's sine: ANCHOR_LATCH_TICKS (26 s at 2.5 kHz) does."""
        return ANCHOR_LATCH_TICKS if self.anchoring and self.options.anchor_latch else 0

    @property
    def anchor_arm_ticks(self) -> int:
        """Anchored ticks before the veto applies (and latches): ARM_TIME_CONSTANTS of the
        model-trusting filter's slowest error mode, after which a veto is the model
        failing (a landing), not the estimate still converging (docs/design.md, "The
        veto, latched")."""
        tau = max(error_time_constant_ticks(e) for e in self.recovery_estimators)
        return int(np.ceil(ARM_TIME_CONSTANTS * tau))

    @cached_property
    def landing_ticks(self) -> int:
        """The longest gate closure treated as a landing (0: none; hamrgen.design.landing):
        derived from the filters, the references and the gate."""
        if not self.options.landing_clip:
            return 0
        return landing_ticks(self.estimators, list(self.references.values()),
                             self.options.innovation_gate_V)

    @cached_property
    def landing_innovation_V(self) -> np.ndarray:
        """(4, 2): the largest innovation a landing can cause, per leg and channel."""
        return landing_innovation_V(self.estimators, list(self.references.values()))

    def anchor_threshold_m(self, key: str) -> np.ndarray:
        """(4,): the lift position above which reference ``key`` anchors."""
        ref = self.references[key]
        return np.array([reference_threshold_m(ref.x_ref[leg, :, 2], self.options.anchor_fraction)
                         for leg in range(len(self.robot.legs))])

    def stop_guard_on(self, key: str) -> bool:
        """The stop guard acts on reference ``key``: the option is on and
        ``stop_guard_refs`` is empty or names it."""
        o = self.options
        return o.stop_guard in GUARDED and (not o.stop_guard_refs or key in o.stop_guard_refs)

    @property
    def stop_guard_per_reference(self) -> bool:
        """The guard acts on some references only: the core selects it per reference (a
        list that names every reference is the guard on all of them, with no table)."""
        return self.options.stop_guard in GUARDED and any(not self.stop_guard_on(k)
                                                        for k in self.references)

    @property
    def learning(self) -> bool:
        """The design has a learned term: the option is on and a reference learns (its
        body never flies); a design whose references all fly has no learning code."""
        return self.options.learning != "off" and any(
            self.learning_plan(k).learned for k in self.references)

    @property
    def learned_actuators(self) -> tuple[int, ...]:
        return LEARNED[self.options.learning] if self.learning else ()

    @cached_property
    def learning_tau_body_s(self) -> float:
        return body_time_constant_s(self.robot)

    @cached_property
    def learning_cut_Hz(self) -> float:
        """The learned harmonics' cut: the option, or the body's slowest floating-base mode."""
        cut = self.options.learn_cut_Hz
        return float(cut) if cut is not None else slowest_body_mode_Hz(self.robot)

    def learning_plan(self, key: str) -> LearningPlan:
        """The learned term of reference ``key`` (hamrgen.design.learning): none where the
        reference's body flies part of the stride (no leg down)."""
        cache = self.__dict__.setdefault("_learning_plans", {})
        if key not in cache:
            ref = self.references[key]
            cache[key] = plan_reference(self, ref.spec.freq_Hz, self.learning_cut_Hz,
                                        LEARNED.get(self.options.learning, ()), self.learning_tau_body_s,
                                        self.learning_loops,
                                        supported=supported_fraction(ref) >= 1.0)
        return cache[key]

    @cached_property
    def learning_loops(self) -> list:
        """Per transmission: the identified in-air model and the contact family's models
        the learning is checked on (hamrgen.design.learning.CONTACT_FAMILY)."""
        return [checked_loops(m.A, m.B, self.robot.period_s) for m in self.models]

    @cached_property
    def learning_leak_m_per_V(self) -> np.ndarray:
        """(4, 2): c of the learning error e - c du, per transmission and actuator."""
        return np.stack([[leak_m_per_V(t) for t in dc_gain_m_per_V(self, i)]
                         for i in range(len(self.models))])

    @property
    def recovery_ticks(self) -> int:
        return int(round(self.options.recovery_s * self.robot.loop_hz))

    def reference(self, spec: GaitSpec) -> tuple[Reference, list[Feedforward]]:
        """The reference of ``spec`` and its per-leg feed-forward."""
        return self.references[spec.key], self.feedforward[spec.key]

    def estimator_statespace(self, leg: str) -> control.StateSpace:
        """Augmented estimator plant (A, [B, 0], H, [0, D]) of one leg as a StateSpace.

        Inputs: (V_{k-1} + V_k)/2 - u_0 (2), then the measurement inputs u (10); outputs V^m (2).
        """
        e = self.estimators[self.robot.legs.index(leg)]
        B = np.hstack([e.B, np.zeros((6, e.D.shape[1]))])
        D = np.hstack([np.zeros((2, 2)), e.D])
        return control.ss(e.A, B, e.H, D, self.robot.period_s)


def design(identification: Identification, options: DesignOptions = DesignOptions(),
           reference_set: ReferenceSet = ReferenceSet(), progress: Progress | None = None,
           reuse: Design | None = None, tuning: dict | None = None,
           requested: DesignOptions | None = None) -> Design:
    """Estimators, controllers, references and feed-forward for ``identification``.

    ``options``' ``None`` values take their nominal or derived values (:func:`resolve`);
    :func:`hamrgen.tuning.tune` searches them first and passes its record as
    ``tuning``. ``reuse``: a previous design of the same identification; its references
    and feed-forward are kept when ``reference_set`` is unchanged (they do not depend on
    the gains), and its gains when the resolved options are. ``requested``: the options
    as the user gave them, when ``options`` are a search's result (default: ``options``).
    """
    say = progress or (lambda s: None)
    ident = identification
    check_guarded_references(options, [s.key for s in reference_set.specs()])
    requested = requested or options
    options, sources = resolve(ident, options, reference_set)
    tuning = {"sources": sources, **(tuning or {})}
    if reuse is not None and reuse.identification is not ident:
        reuse = None
    if reuse is not None and reuse.options == options:
        ests, ctls = reuse.estimators, reuse.controllers
    else:
        board = ident.board
        ests = tuple(design_estimator(m, *ident.leg_calibration(i), options.process_noise_scale)
                     for i, m in enumerate(ident.models))
        ctls = tuple(design_controller(m, options.k_p, options.k_d, options.k_u, board.v_min_V,
                                       board.v_max_V, options.k_i, INTEGRATED[options.integral])
                     for m in ident.models)
    out = Design(ident, options, reference_set, ests, ctls, requested=requested, tuning=tuning)
    if reuse is not None and reuse.reference_set == reference_set:
        out.references.update(reuse.references)
        out.feedforward.update(reuse.feedforward)
        return out
    specs = list(reference_set.specs())
    solve = partial(_solve_reference, out.robot, out.board, out.ff_models)
    workers = min(len(specs), os.cpu_count() or 1)
    # CasADi's solves hold the GIL: one process per core (a worker of the tuning search,
    # which reuses the references anyway, solves its own in line)
    parallel = workers > 1 and multiprocessing.parent_process() is None
    with ProcessPoolExecutor(max_workers=workers) if parallel else nullcontext() as pool:
        for spec, (ref, ffs) in zip(specs, pool.map(solve, specs) if pool else map(solve, specs)):
            out.references[spec.key], out.feedforward[spec.key] = ref, ffs
            say(f"reference and feed-forward {spec.key}")
    return out


def check_guarded_references(options: DesignOptions, keys) -> None:
    """DesignError unless every key of ``options.stop_guard_refs`` is one of ``keys`` (the
    design's references; :func:`design` checks its reference set's before any work, and
    a design file is checked when it is read)."""
    keys = list(keys)
    if not keys:      # no references yet (identification alone): nothing to guard or check
        return
    unknown = [k for k in options.stop_guard_refs if k not in keys]
    if unknown:
        raise DesignError(f"design option stop_guard_refs names {', '.join(unknown)}, not a "
                          f"reference of this design: give some of {', '.join(keys)}")


def add_reference(des: Design, spec: GaitSpec) -> None:
    """Build a reference and its per-leg feed-forward into ``des``."""
    des.references[spec.key], des.feedforward[spec.key] = _solve_reference(
        des.robot, des.board, des.ff_models, spec)


def _solve_reference(robot: Robot, board: Board, ff_models, spec: GaitSpec
                     ) -> tuple[Reference, list[Feedforward]]:
    ref = build_reference(robot, spec)
    n = int(round(robot.loop_hz / spec.freq_Hz))
    ffs = [periodic_feedforward(ffm, ref.stride_ticks(i, n), board.v_min_V, board.v_max_V)
           for i, ffm in enumerate(ff_models)]
    return ref, ffs


def estimation_floor(des: Design) -> dict:
    """What the sensing allows the estimate, worst channel: the steady-state (a-posteriori)
    position error of the optimal filter at the identified noise (the recovery filter: the
    DARE with the identified W^p itself), as a share of the estimator experiment's sine
    (peak to peak 2 A, ``TABLE1_AMPLITUDE_M['sine']``), percent. A sensing limit on E_est is
    claimed only where this exceeds the bound (report.md, Physical limits)."""
    amp = TABLE1_AMPLITUDE_M["sine"]
    rows = []
    for e in des.recovery_estimators:
        S = e.H @ e.P @ e.H.T + e.N
        post = e.P - e.P @ e.H.T @ np.linalg.solve(S, e.H @ e.P)
        for act, i in (("swing", 0), ("lift", 2)):
            rows.append((100 * float(np.sqrt(max(post[i, i], 0.0))) / (2 * amp), f"{e.leg}.{act}"))
    value, channel = max(rows)
    return {"name": f"estimation floor ({channel})", "value": value, "unit": "%",
            "channel": channel,
            "text": (f"the optimal filter's steady-state position error at the identified noise "
                     f"(its DARE) is {value:.2f} % of a {2 * amp * 1e6:.0f} um sine's peak to "
                     "peak")}


def drive_limit(des: Design) -> dict | None:
    """How much of the drive range about u_0 the feed-forward uses, worst reference and
    actuator (near 1 the references ask for what the actuators can barely give), and per
    reference its worst actuator (``per_reference``: key -> {use, channel, by_actuator}).

    Where the description has a body, each trot and pronk actuator kind's entry also holds
    ``with_weight``: the share of the range its feed-forward would take with the body's
    weight carried in stance at the reference (the command less :func:`stance_load_V`;
    docs/design.md, "The body's weight on the stance legs"). Above 1 the drive cannot hold
    the running robot's legs on that reference at all; below it, it can, and a
    running-robot shortfall is the controller's."""
    head = des.board.headroom_V
    weighted = _with_weight_use(des)
    rows = [(float(np.abs(ff.cmd_V[:, a] - des.u0_V).max()) / head, key, f"{leg}.{act}")
            for key, ffs in des.feedforward.items() for leg, ff in zip(des.robot.legs, ffs)
            for a, act in enumerate(("swing", "lift"))]
    if not rows:
        return None
    per_ref: dict[str, dict] = {}
    for use, key, channel in rows:
        entry = per_ref.setdefault(key, {"use": -1.0, "channel": None, "by_actuator": {}})
        if use > entry["use"]:
            entry["use"], entry["channel"] = use, channel
        # per actuator kind too: a failing swing metric is judged on the swing's drive
        act = channel.split(".")[1]
        kind = entry["by_actuator"].setdefault(act, {"use": -1.0, "channel": None})
        if use > kind["use"]:
            kind["use"], kind["channel"] = use, channel
        w = weighted.get((key, channel))
        if w is not None and w > kind.get("with_weight", -1.0):
            kind["with_weight"], kind["with_weight_channel"] = w, channel
    use, key, channel = max(rows)
    return {"name": f"drive used by the feed-forward ({key}, {channel})", "value": use,
            "unit": "of the range about u_0", "headroom_V": head, "per_reference": per_ref,
            "text": f"the feed-forward of {key} drives {channel} to {100 * use:.0f} % of the "
                    f"{head:g} V available about u_0"}


def _with_weight_use(des: Design) -> dict[tuple[str, str], float]:
    """(reference key, channel) -> the share of the drive range about u_0 its feed-forward
    would take with the body's weight carried in stance; empty without a body, and no
    entry for the sine (no stance)."""
    if not des.robot.data.get("body"):
        return {}
    head = des.board.headroom_V
    out = {}
    for key, ffs in des.feedforward.items():
        ref = des.references[key]
        if ref.spec.gait not in ("trot", "pronk"):
            continue
        loads = stance_load_V(des.robot, des.identification, ref, ffs[0].cmd_V.shape[0])
        for leg, ff, load in zip(des.robot.legs, ffs, loads):
            for a, act in enumerate(("swing", "lift")):
                out[(key, f"{leg}.{act}")] = float(np.abs(ff.cmd_V[:, a] - load[:, a]
                                                          - des.u0_V).max()) / head
    return out
