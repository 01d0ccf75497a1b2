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

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import control
import numpy as np

from hamrgen.design.controller import Controller, design_controller
from hamrgen.design.estimator import Estimator, design_estimator
from hamrgen.design.feedforward import Feedforward, periodic_feedforward
from hamrgen.design.references import TABLE_POINTS, GaitSpec, Reference, build_reference
from hamrgen.ident.calibration import ChannelCalibration
from hamrgen.ident.ffmodel import FeedforwardModel
from hamrgen.ident.identification import Identification
from hamrgen.ident.model import TransmissionModel
from hamrgen.plant.drives import STRIDE_FREQS_HZ
from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot

Progress = Callable[[str], None]


@dataclass(frozen=True)
class DesignOptions:
    """Gains and estimator tuning (defaults: the embedded robot's validated design)."""

    k_p: float = 1e11          # LQR weight on position error, 1/m^2
    k_d: float = 1e3           # LQR weight on velocity error, (s/m)^2
    k_u: float = 1.0           # LQR weight on drive, 1/V^2
    process_noise_scale: float = 1e8  # see docs/design.md: trades drift in air against contact
    innovation_gate_V: float = 30.0   # innovations beyond this skip the update (docs/design.md)
    recovery_process_noise_scale: float = 1.0  # gain after a gated tick: trusts the model
    recovery_s: float = 0.2           # how long after the last gated tick it is used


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
    options: DesignOptions
    reference_set: ReferenceSet
    estimators: tuple[Estimator, ...]
    controllers: tuple[Controller, ...]
    references: dict[str, Reference] = field(default_factory=dict)
    feedforward: dict[str, list[Feedforward]] = field(default_factory=dict)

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
    def recovery_gains(self) -> np.ndarray:
        """Kalman gains (4, 6, 2) of the recovery filter: the same models and calibration
        with process-noise scale ``recovery_process_noise_scale`` (the DARE again, so
        nothing extra is stored). Used for ``recovery_s`` after the innovation gate closed:
        its error dynamics settle in milliseconds, where the nominal filter's slowest
        error mode takes ~20 s (docs/design.md, section 4)."""
        ident = self.identification
        return np.stack([design_estimator(m, *ident.leg_calibration(i),
                                          self.options.recovery_process_noise_scale).K
                         for i, m in enumerate(self.models)])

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
           reuse: Design | None = None) -> Design:
    """Estimators, controllers, references and feed-forward for ``identification``.

    ``reuse``: a previous design of the same identification; its references and
    feed-forward are kept when ``reference_set`` is unchanged (they do not depend on the
    gains), and its gains when ``options`` are.
    """
    say = progress or (lambda s: None)
    ident = identification
    if reuse is not None and reuse.identification is not ident:
        reuse = None
    if reuse is not None and reuse.options == options:
        ests, ctls = reuse.estimators, reuse.controllers
    else:
        board = ident.board
        ests = tuple(design_estimator(m, *ident.leg_calibration(i), options.process_noise_scale)
                     for i, m in enumerate(ident.models))
        ctls = tuple(design_controller(m, options.k_p, options.k_d, options.k_u, board.v_min_V,
                                       board.v_max_V) for m in ident.models)
    out = Design(ident, options, reference_set, ests, ctls)
    if reuse is not None and reuse.reference_set == reference_set:
        out.references.update(reuse.references)
        out.feedforward.update(reuse.feedforward)
        return out
    for spec in reference_set.specs():
        say(f"reference and feed-forward {spec.key}")
        add_reference(out, spec)
    return out


def add_reference(des: Design, spec: GaitSpec) -> None:
    """Build a reference and its per-leg feed-forward into ``des``."""
    robot = des.robot
    board = des.board
    ref = build_reference(robot, spec)
    n = int(round(robot.loop_hz / spec.freq_Hz))
    ph = np.arange(n) / n
    grid = np.arange(TABLE_POINTS + 1) / TABLE_POINTS
    ffs = []
    for i, ffm in enumerate(des.ff_models):
        # reference sampled at the stride's ticks, in the leg's own phase
        x_leg = np.stack([np.interp(ph, grid, np.r_[ref.x_ref[i, :, j], ref.x_ref[i, 0, j]])
                          for j in range(4)], axis=1)
        ffs.append(periodic_feedforward(ffm, x_leg, board.v_min_V, board.v_max_V))
    des.references[spec.key] = ref
    des.feedforward[spec.key] = ffs
