"""The whole robot: four transmissions (CasADi) coupled both ways to one MuJoCo body model.

MuJoCo owns the chassis (floating base) and the legs' rigid-body motion (``mjcf.py``); the
feet's floor is integrated with the transmissions (piezo force law, SFB inertia and
flexures, hard stops, sensing circuit: the one CasADi model the rest of hamrgen uses),
one physics substep at a time (``h = period / loop.whole_robot_substeps``, 4 RK4 steps
each). MuJoCo keeps only the chassis' own contact with the floor.

One substep ``k -> k+1`` (``h`` = 50 us on the default robot; Gauss-Seidel, the
transmissions first):

1. The floor's inputs at ``t_k`` (``_floor_inputs``): each foot's penetration, the floor
   normal in the hip frame (x fore, y outward, z up), the leg tip and its velocity, and the
   chassis' velocity at the tip over the substep (its ``t_k`` velocity extrapolated by the
   last substep's change: the ``v_{k+1}`` of MuJoCo's semi-implicit Euler step).
2. The transmissions step to ``t_{k+1}`` with the floor's penalty law along the substep
   (normal spring-damper; friction with stiction, an elastic-plastic bristle) loading the
   actuators through the leg-tip Jacobian, ``J(q)^T F``; their augmented state integrates
   each foot's impulse and the energy ledger's quadratures (``EXT_QUADRATURES``).
3. The chassis receives each foot's mean force over the substep (impulse / h) at its
   contact point, through the free joint, and the legs' inertial reaction as hinge forces
   ``armature * alpha_k`` (the large armature makes them prescribe the legs' motion);
   MuJoCo steps; the transmissions' leg angles and rates at ``t_{k+1}`` overwrite its
   hinges (the kinematic drive).

The body and the feet exchange the same momentum; the ledger (``ledger``) books every
energy flow (docs/plant-model.md, "Whole robot").

``substep`` below is the reference; ``whole_robot_native.c`` runs a tick's substeps in C
with the same arithmetic (used when the mujoco wheel ships its library and headers).

Interface: as :class:`hamrgen.plant.rig.RobotPlant` with a batch of one (``reset``,
``step(dac) -> AdcSample``, ``truth``, ``last_sample``, ``batch``, ``period_s``,
``set_contact``), so that a SIL harness drives it over the same 8-channel DAC/ADC
interface; ``native_interface`` hands a native loop (``hamrgen/whole/lockstep.c``) the
C tick (``hamr_whole_tick``: substeps and checks) and the truth record
(``hamr_whole_record``, Python reference ``record``). It is a pure function of (robot,
seed, options): the same inputs give the same trajectory.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path
from dataclasses import dataclass, fields
from functools import lru_cache
from itertools import accumulate
from typing import Sequence

import mujoco
import numpy as np

from hamrgen.errors import UserError
from hamrgen.plant.base import AdcSample
from hamrgen.plant.compiled import load_batched
from hamrgen.plant.electronics import Electronics
from hamrgen.plant.from_robot import transmission_params
from hamrgen.plant.linearize import equilibrium
from hamrgen.plant.mjcf import (ArenaSpec, leg_armature_kg_m2, leg_side, render_mjcf,
                                standing_height_m, whole_robot_substeps)
from hamrgen.plant.params import N_STATES, PARAM_INDEX, STATE_INDEX
from hamrgen.robot.shape import N_CHANNELS, N_LEGS
from hamrgen.plant.transmission import (EXT_INDEX, N_EXT_STATES, OUTPUT_LAYOUT,
                                        leg_pose_function, outputs_function, tick_function)
from hamrgen.robot.load import Robot
from hamrgen.robot.schema import LEG_NAMES

_Q = [STATE_INDEX["q_swing_m"], STATE_INDEX["q_lift_m"]]
_QD = [STATE_INDEX["qdot_swing_m_per_s"], STATE_INDEX["qdot_lift_m_per_s"]]
_VM = [STATE_INDEX["vm_swing_V"], STATE_INDEX["vm_lift_V"]]
_V = [STATE_INDEX["v_swing_V"], STATE_INDEX["v_lift_V"]]
#: the floor block of the parameter vector (params.py, "ext_*"): penetration, reference leg
#: tip position and velocity (6), chassis velocity at the tip (3), normal (3), k, b_n, k_t,
#: b_t, mu: consecutive, written with one slice per substep
_EXT0 = PARAM_INDEX["ext_pen_m"]
N_EXT = 18
_EXT_BLOCK = slice(_EXT0, _EXT0 + N_EXT)
assert PARAM_INDEX["ext_mu"] == _EXT0 + N_EXT - 1
#: the substep's clock and impulse in the augmented state (zeroed before every substep)
_CLOCK = EXT_INDEX["clock_s"]
_IMPULSE = slice(EXT_INDEX["impulse_x_Ns"], EXT_INDEX["impulse_z_Ns"] + 1)
assert _IMPULSE.start == _CLOCK + 1
_CONTACT = PARAM_INDEX["contact_on"]
N_POSE = 10  # psi, phi, psi_dot, phi_dot, foot x, y, z, foot velocity x, y, z (hip frame)
#: RK4 steps of the transmission per physics substep: the floor's linearisation (stiffness
#: and tangential damping on the foot's light arc mass, ~5 mg) needs |lambda h| < 2.8
RK4_PER_SUBSTEP = 4
G_M_PER_S2 = 9.81


def _full_inertia(m: mujoco.MjModel, d: mujoco.MjData, out: np.ndarray) -> None:
    """Dense joint-space inertia: MuJoCo 4 takes (m, d, dst), MuJoCo 3 (m, dst, qM)."""
    if hasattr(d, "qM"):
        mujoco.mj_fullM(m, out, d.qM)
    else:
        mujoco.mj_fullM(m, d, out)


class UnstableError(UserError):
    """The whole-robot simulation left its valid range (NaN, body through the floor...)."""


class _Substep:
    """Native batched one-substep transmission functions (cached per substep length)."""

    def __init__(self, h_s: float):
        tick = tick_function(h_s, RK4_PER_SUBSTEP, external=True)
        pose = leg_pose_function(N_EXT_STATES)
        outs = outputs_function(N_EXT_STATES)
        # the native substeps' library holds these very functions (the same source, in the
        # same order): one compile of the ~12k lines serves both paths
        try:
            native = _native(h_s)
        except RuntimeError:    # the MuJoCo-linked build failed: the Python path compiles its own
            native = None
        self.lib = native if native is not None else load_batched([tick, pose, outs], "hamr_whole")
        # raw pointers (the caller passes .ctypes.data of C-contiguous float64 arrays): the
        # checked ndpointer conversion costs ~20 us a call, more than the substep itself
        for name, n in (("hamr_plant_tick_ext_batch", 4), ("hamr_leg_pose_batch", 3),
                        ("hamr_plant_outputs_batch", 3)):
            fn = getattr(self.lib, name)
            fn.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * n
            fn.restype = ctypes.c_int
        self.tick = self.lib.hamr_plant_tick_ext_batch
        self.pose = self.lib.hamr_leg_pose_batch
        self.outs = self.lib.hamr_plant_outputs_batch
        self.n_outputs = outs.size1_out(0)


@lru_cache(maxsize=4)
def _substep(h_s: float) -> _Substep:
    return _Substep(h_s)


class _Cfg(ctypes.Structure):
    """``hamr_whole_cfg`` of whole_robot_native.c."""
    _fields_ = [("floating", ctypes.c_int), ("chassis", ctypes.c_int),
                ("leg_body", ctypes.c_int * N_LEGS), ("tip_site", ctypes.c_int * N_LEGS),
                ("qadr", (ctypes.c_int * 2) * N_LEGS), ("dadr", (ctypes.c_int * 2) * N_LEGS),
                ("armature", (ctypes.c_double * 2) * N_LEGS), ("side", ctypes.c_double * N_LEGS),
                ("hip", (ctypes.c_double * 3) * N_LEGS), ("floor_n", ctypes.c_double * 3),
                ("radius", ctypes.c_double), ("h", ctypes.c_double), ("ext0", ctypes.c_int),
                ("n_params", ctypes.c_int), ("n_states", ctypes.c_int), ("clock", ctypes.c_int)]


class _State(ctypes.Structure):
    """``hamr_whole_state`` of whole_robot_native.c: the coupling's carried state, shared
    with the Python path through numpy views."""
    _fields_ = [("pose", (ctypes.c_double * N_POSE) * N_LEGS),
                ("alpha", (ctypes.c_double * 2) * N_LEGS),
                ("force_world", (ctypes.c_double * 3) * N_LEGS),
                ("force_hip", (ctypes.c_double * 3) * N_LEGS),
                ("normal_hip", (ctypes.c_double * 3) * N_LEGS),
                ("arm_world", (ctypes.c_double * 3) * N_LEGS),
                ("rot", ctypes.c_double * 9), ("qvel_prev", ctypes.c_double * 6),
                ("floor_work_body_J", ctypes.c_double),
                ("pen", ctypes.c_double * N_LEGS), ("in_contact", ctypes.c_int * N_LEGS),
                ("cur", ctypes.c_int), ("timing", ctypes.c_int), ("t_mujoco_s", ctypes.c_double),
                ("t_trans_s", ctypes.c_double)]


class _Ctx(ctypes.Structure):
    """``hamr_whole_ctx`` of whole_robot_native.c: what ``hamr_whole_tick`` and
    ``hamr_whole_record`` need, behind one opaque pointer for a native loop."""
    _fields_ = [("m", ctypes.c_void_p), ("d", ctypes.c_void_p), ("c", ctypes.c_void_p),
                ("s", ctypes.c_void_p), ("x0", ctypes.c_void_p), ("x1", ctypes.c_void_p),
                ("v", ctypes.c_void_p), ("p", ctypes.c_void_p), ("n_sub", ctypes.c_int),
                ("chassis_geom", ctypes.c_int), ("col_q", ctypes.c_int * 2),
                ("col_qd", ctypes.c_int * 2), ("col_vm", ctypes.c_int * 2),
                ("col_v", ctypes.c_int * 2), ("out_im", ctypes.c_int), ("out_legxz", ctypes.c_int),
                ("fail_value", ctypes.c_double)]


#: One tick's record (``WholeRobotPlant.record``, ``hamr_whole_record``): its fields in
#: column order with their shapes; channels leg-major (swing, lift), feet in leg order; then
#: qpos (nq).
_RECORD_FIELDS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("q_m", (N_CHANNELS,)), ("qdot_m_per_s", (N_CHANNELS,)), ("vm_V", (N_CHANNELS,)),
    ("v_V", (N_CHANNELS,)), ("i_m_A", (N_CHANNELS,)), ("leg_xz_m", (N_LEGS, 2)),
    ("body_pos_m", (3,)), ("body_quat", (4,)), ("body_vel_m_per_s", (3,)),
    ("body_omega_rad_per_s", (3,)), ("feet_world_m", (N_LEGS, 3)),
    ("feet_vel_world_m_per_s", (N_LEGS, 3)), ("contact_force_world_N", (N_LEGS, 3)),
    ("in_contact", (N_LEGS,)),
)
_FIELD_COLUMNS = list(accumulate((math.prod(shape) for _, shape in _RECORD_FIELDS), initial=0))
#: name -> (first column, shape)
RECORD_LAYOUT: dict[str, tuple[int, tuple[int, ...]]] = {
    name: (c, shape) for (name, shape), c in zip(_RECORD_FIELDS, _FIELD_COLUMNS)}
RECORD_QPOS = _FIELD_COLUMNS[-1]   # first column of qpos
#: the record's columns as C macros (REC_Q_M, ..., REC_QPOS) for the native code that writes
#: (whole_robot_native.c) or reads it (hamrgen/whole/lockstep.c): prepended to their source
_COLUMNS = {**{name: c for name, (c, _) in RECORD_LAYOUT.items()}, "qpos": RECORD_QPOS}
RECORD_DEFINES = "".join(f"#define REC_{name.upper()} {c}\n" for name, c in _COLUMNS.items())
_R = {name: slice(c, c + math.prod(shape)) for name, (c, shape) in RECORD_LAYOUT.items()}

#: failure codes of ``hamr_whole_tick``
TICK_OK, TICK_EVAL_FAILED, TICK_NAN, TICK_CHASSIS_LOW = 0, 1, 2, 3


@dataclass(frozen=True)
class WholeNativeInterface:
    """What a native closed loop (``hamrgen/whole/lockstep.py``) needs to step this
    plant in C exactly as :meth:`WholeRobotPlant.step` does (see ``native_interface``)."""

    tick_address: int       # int hamr_whole_tick(void *ctx, const double *u /* 8 V */)
    record_address: int     # int hamr_whole_record(void *ctx, double *rec /* record_size */)
    context: int            # the hamr_whole_ctx both take
    record_size: int        # doubles per record: RECORD_QPOS + nq
    electronics: Electronics
    rng: np.random.Generator | None   # the ADC noise generator (None: noise off)
    hard_stop_m: np.ndarray  # (8,) hard-stop deflection per channel
    keep: object             # keeps the context's memory alive


@lru_cache(maxsize=4)
def _native(h_s: float):
    """``hamr_whole_substeps`` (whole_robot_native.c), linked against the mujoco wheel's
    libmujoco, with the transmission functions in the same library."""
    pkg = Path(mujoco.__file__).resolve().parent
    libs = sorted(pkg.glob("libmujoco.so*"))
    inc = pkg / "include"
    if not libs or not (inc / "mujoco" / "mujoco.h").is_file():
        return None
    src = (f"#define NL {N_LEGS}\n" + RECORD_DEFINES
           + (Path(__file__).resolve().parent / "whole_robot_native.c").read_text())
    lib = load_batched([tick_function(h_s, RK4_PER_SUBSTEP, external=True),
                        leg_pose_function(N_EXT_STATES), outputs_function(N_EXT_STATES)],
                       "hamr_whole_native", extra_source="\n" + src,
                       libs=("-std=gnu11", f"-I{inc}", str(libs[0]), f"-Wl,-rpath,{pkg}", "-lm"))
    fn = lib.hamr_whole_substeps
    fn.argtypes = [ctypes.c_void_p] * 8 + [ctypes.c_int]
    fn.restype = ctypes.c_int
    return lib


@dataclass(frozen=True)
class WholeTruth:
    """Ground truth of the whole robot at the current tick (evaluation only). The first
    fields match :class:`hamrgen.plant.rig.Truth` (batch of one); the rest are the body."""

    q_m: np.ndarray               # (1, 8) actuator deflections
    qdot_m_per_s: np.ndarray      # (1, 8)
    vm_V: np.ndarray              # (1, 8)
    v_V: np.ndarray               # (1, 8)
    leg_xz_m: np.ndarray          # (1, 4, 2) leg-tip l^x, l^z relative to rest (hip frame)
    foot_m: np.ndarray            # (1, 4, 3) leg tip in the hip frame
    contact_force_N: np.ndarray   # (1, 4, 3) ground force on the foot, hip frame
    i_m_A: np.ndarray             # (1, 8) motional current
    body_pos_m: np.ndarray        # (3,) chassis origin, world
    body_quat: np.ndarray         # (4,) chassis orientation (w, x, y, z)
    body_vel_m_per_s: np.ndarray  # (3,) chassis origin velocity, world
    body_omega_rad_per_s: np.ndarray  # (3,) chassis angular velocity, body frame
    feet_world_m: np.ndarray      # (4, 3) foot centres, world
    contact_force_world_N: np.ndarray  # (4, 3) ground force on each foot, world
    in_contact: np.ndarray        # (4,) bool


@dataclass(frozen=True)
class EnergyAudit:
    """Energy of the coupled system, J (see :meth:`WholeRobotPlant.energy`); the
    quadratures count from the plant's reset."""

    mechanical_J: float        # MuJoCo bodies: kinetic (without armature) + gravity
    ground_J: float            # elastic energy stored in the floor springs under the feet
    transmissions_J: float     # transmissions: kinetic, elastic, electric
    supplied_J: float          # electrical energy delivered by the drives
    dissipated_J: float        # dissipated inside the transmissions (circuits, damping, stops)
    stop_J: float = 0.0        # of which in the hard stops
    damping_J: float = 0.0     # of which by the actuators' and flexures' damping
    transmissions_mech_J: float = 0.0  # the mechanical part of transmissions_J
    actuator_work_J: float = 0.0   # the piezos' mechanical work on the transmissions
    floor_normal_J: float = 0.0    # dissipated by the floor's normal damping
    floor_tangential_J: float = 0.0  # dissipated by the floor's friction
    floor_work_leg_J: float = 0.0    # the floor force's work on the leg tips' motion about the hips
    floor_work_chassis_J: float = 0.0  # ... on the chassis' motion at the feet (the substep's velocity)
    floor_work_body_J: float = 0.0  # the floor's work on the body as MuJoCo's steps applied it


def ledger(e0: EnergyAudit, e1: EnergyAudit) -> dict[str, float]:
    """The energy ledger of a run from ``e0`` to ``e1``, J (docs/plant-model.md, "Energy
    ledger"). Electrical: the drives' energy in = the circuits' losses + the change of the
    electric store + the piezos' mechanical work on the transmissions. Mechanical: that
    work = every sink (the transmissions' damping and hard stops, the floor's normal
    damping with the touchdown impacts, its friction) + every store's change (the
    transmissions' kinetic and elastic energy, the floor's springs, the bodies' kinetic and
    potential energy). Besides the piezos, one source: the work the kinematic drive does on
    MuJoCo's leg bodies (``leg_drive_work_J``, the bodies' energy change beyond the floor's
    work on them as MuJoCo applied it: the coupling moves the legs as the transmissions do,
    and the transmissions do not feel the body's acceleration, so nothing pays for it).
    ``imbalance_J`` is what the ledger then leaves unaccounted for: the floor's work on the
    chassis as the transmissions integrated it against MuJoCo's (the coupling's own
    error), ``imbalance`` its share of the mechanical work."""
    d = {f.name: getattr(e1, f.name) - getattr(e0, f.name) for f in fields(EnergyAudit)}
    elec_store = d["transmissions_J"] - d["transmissions_mech_J"]
    circuit = d["dissipated_J"] - d["damping_J"] - d["stop_J"]
    out = {
        "electrical_in_J": d["supplied_J"], "circuit_losses_J": circuit,
        "electric_store_change_J": elec_store, "actuator_work_J": d["actuator_work_J"],
        "transmission_damping_J": d["damping_J"], "hard_stops_J": d["stop_J"],
        "floor_normal_J": d["floor_normal_J"], "floor_tangential_J": d["floor_tangential_J"],
        "transmission_store_change_J": d["transmissions_mech_J"],
        "floor_store_change_J": d["ground_J"], "body_energy_change_J": d["mechanical_J"],
        "floor_work_on_legs_J": d["floor_work_leg_J"],
        "floor_work_on_chassis_J": d["floor_work_chassis_J"],
        "floor_work_on_body_J": d["floor_work_body_J"],
        # the rest of the bodies' energy change: the kinematic drive's work on MuJoCo's leg
        # bodies (and the body's integration error)
        "leg_drive_work_J": d["mechanical_J"] - d["floor_work_body_J"],
    }
    out["electrical_imbalance_J"] = (d["supplied_J"] - circuit - elec_store
                                     - d["actuator_work_J"])
    sinks = d["damping_J"] + d["stop_J"] + d["floor_normal_J"] + d["floor_tangential_J"]
    stores = d["transmissions_mech_J"] + d["ground_J"] + d["mechanical_J"]
    out["imbalance_J"] = (d["actuator_work_J"] + out["leg_drive_work_J"] - sinks - stores)
    out["imbalance"] = out["imbalance_J"] / max(abs(d["actuator_work_J"]), 1e-300)
    return out


class WholeRobotPlant:
    """One simulated robot on its floor (MuJoCo) with its four transmissions (CasADi).

    Parameters
    ----------
    robot : the description; needs ``[body]`` and ``[arena]``.
    seed, noise : ADC noise generator seed; ``noise=False`` samples without noise.
    floating : False welds the chassis to the world (test rig for the legs).
    chassis_z_m : initial height of the chassis origin (default: feet just touching).
    drop_height_m : added to the initial height (a drop test).
    arena : floor parameters overriding ``[arena]``.
    params : (4, N_PARAMS) transmission parameter vectors overriding the robot's.
    native : step the substeps in C (whole_robot_native.c, the same arithmetic) when the
        mujoco wheel ships its headers and library; False uses the Python reference.
    """

    def __init__(self, robot: Robot, seed: int = 0, noise: bool = True, floating: bool = True,
                 chassis_z_m: float | None = None, drop_height_m: float = 0.0,
                 arena: ArenaSpec | None = None, params: np.ndarray | None = None,
                 native: bool = True):
        self.robot = robot
        self.robots = [robot]
        self.period_s = robot.period_s
        self.substeps = whole_robot_substeps(robot)
        self.h_s = self.period_s / self.substeps
        self.electronics = Electronics.from_robots([robot])
        self.seed, self.noise, self.floating = seed, noise, floating
        p = (np.stack([transmission_params(robot, leg) for leg in LEG_NAMES])
             if params is None else np.array(params, float))
        p[:, _CONTACT] = 0.0   # the floor below replaces the single-leg surface
        self.params = np.ascontiguousarray(p)
        self.x0 = np.stack([equilibrium(pi) for pi in self.params])
        self.arena = ArenaSpec.of(robot) if arena is None else arena
        z0 = standing_height_m(robot) if chassis_z_m is None else chassis_z_m
        # the feet's floor is integrated with the transmissions (module docstring): MuJoCo
        # keeps only the chassis' own contact with the floor
        self.xml = render_mjcf(robot, floating=floating, chassis_z_m=z0 + drop_height_m,
                               arena=self.arena, foot_contacts=False)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._fn = _substep(self.h_s)
        m = self.model
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
        # (swing, lift) qpos / dof addresses per leg: the pose function returns (psi, phi)
        self._qadr = np.array([[m.jnt_qposadr[jid(f"{leg}_{a}")] for a in ("swing", "lift")]
                               for leg in LEG_NAMES])
        self._dadr = np.array([[m.jnt_dofadr[jid(f"{leg}_{a}")] for a in ("swing", "lift")]
                               for leg in LEG_NAMES])
        m.dof_armature[self._dadr] = leg_armature_kg_m2(robot)   # the kinematic drive
        self._armature = m.dof_armature[self._dadr]
        gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        self._foot_geom = {gid(f"{leg}_foot"): i for i, leg in enumerate(LEG_NAMES)}
        self._floor_geom = gid("floor")
        self._chassis_geom = gid("chassis")
        self._chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
        self._side = np.array([leg_side(leg) for leg in LEG_NAMES])
        self._leg_bodies = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_leg")
                                     for leg in LEG_NAMES])
        slope = math.radians(self.arena.slope_deg)
        self._floor_normal = np.array([-math.sin(slope), 0.0, math.cos(slope)])
        self._law = np.array([self.arena.k_N_per_m, self.arena.b_Ns_per_m, self.arena.kt_N_per_m,
                              self.arena.bt_Ns_per_m, self.arena.mu])
        self._mirror = np.stack([np.ones(N_LEGS), self._side, np.ones(N_LEGS)], axis=1)
        self._hips = np.array([robot.data["body"]["legs"][leg]["hip_position_m"] for leg in LEG_NAMES])
        self._ext_block = np.zeros((N_LEGS, N_EXT))
        self._ff = np.zeros((N_LEGS, 2))
        self._radius = float(robot.data["body"]["foot_radius_m"])
        self._tip_sites = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_tip")
                                    for leg in LEG_NAMES])
        # the MJCF declares per leg lift then swing, legs in order: a hinge per channel, in
        # consecutive qpos/dofs
        self._q0, self._d0 = int(self._qadr[0, 1]), int(self._dadr[0, 1])
        hinges = np.arange(N_CHANNELS)
        self._leg_views = (np.array_equal(self._qadr[:, [1, 0]].ravel(), self._q0 + hinges)
                           and np.array_equal(self._dadr[:, [1, 0]].ravel(), self._d0 + hinges))
        self._qleg = np.zeros((N_LEGS, 2))   # (lift, swing) = (phi, psi) in MJCF order
        self._vleg = np.zeros((N_LEGS, 2))
        self._native_lib = _native(self.h_s) if native else None
        self._native = None if self._native_lib is None else self._native_lib.hamr_whole_substeps
        self.reset()

    # -- interface of RobotPlant --------------------------------------------------------
    @property
    def batch(self) -> int:
        return 1

    @property
    def tick(self) -> int:
        return self._tick

    @property
    def time_s(self) -> float:
        return self._tick * self.period_s

    def set_contact(self, contact: bool | Sequence[bool] | np.ndarray,
                    ground_offset_m: float | np.ndarray | None = None) -> None:
        """The whole robot always stands on its floor: contact must be on, and the floor is
        ``[arena]``'s (no single-leg surface offset)."""
        if not bool(np.all(np.asarray(contact, dtype=bool))) or ground_offset_m is not None:
            raise ValueError("the whole-robot plant always has its floor; the single-leg "
                             "surface (contact off, ground offset) exists only on the rig "
                             "(hamrgen.plant.rig.RobotPlant)")

    def native_interface(self) -> WholeNativeInterface:
        """The C tick and record of this plant's current run (valid until ``reset``), for
        a native loop that then books its ticks with :meth:`advance_native`. The loop must
        draw the ADC noise from ``rng`` as :meth:`step` does, (2, 1, 8) per tick."""
        if self._native is None:
            raise RuntimeError("this whole-robot plant has no native path (native=False, or "
                               "a mujoco wheel without libmujoco headers)")
        lib = self._native_lib
        addr = lambda f: ctypes.cast(f, ctypes.c_void_p).value  # noqa: E731
        return WholeNativeInterface(
            tick_address=addr(lib.hamr_whole_tick), record_address=addr(lib.hamr_whole_record),
            context=ctypes.addressof(self._ctx), record_size=RECORD_QPOS + self.model.nq,
            electronics=self.electronics, rng=self._rng if self.noise else None,
            hard_stop_m=self.hard_stop_m, keep=(self._ctx, self._cfg, self._st, self._xs))

    def advance_native(self, n_ticks: int, vm_counts: np.ndarray | None,
                       v_counts: np.ndarray | None) -> None:
        """Book ``n_ticks`` stepped natively (``native_interface``), ending at this ADC
        sample (None: the run failed, the last sample is left as it was)."""
        self._tick += n_ticks
        self._cur = self._st.cur
        self.x = self._xs[self._cur]
        if vm_counts is not None and v_counts is not None:
            self.last_sample = AdcSample(np.asarray(vm_counts, np.int32).reshape(1, N_CHANNELS),
                                         np.asarray(v_counts, np.int32).reshape(1, N_CHANNELS))

    def set_profiling(self, on: bool) -> None:
        """Start (and zero) or stop the native substeps' CPU-time counters
        (:meth:`native_times_s`); a profiling aid, not needed for stepping."""
        self._st.timing = int(bool(on))
        self._st.t_mujoco_s = self._st.t_trans_s = 0.0

    def native_times_s(self) -> dict[str, float]:
        """CPU time (this thread's) the native substeps spent since ``set_profiling(True)``: in MuJoCo
        (mj_step) and in the transmissions (the floor's inputs, RK4 substep, leg pose)."""
        return {"mujoco": self._st.t_mujoco_s, "transmissions": self._st.t_trans_s}

    def native_fail_value(self) -> float:
        """Detail of the last failed native tick: the chassis' depth below the floor, m."""
        return float(self._ctx.fail_value)

    @property
    def hard_stop_m(self) -> np.ndarray:
        """Hard-stop deflection of each channel (8,), leg-major (swing, lift)."""
        return np.array([[self.params[i, PARAM_INDEX[f"{a}_stop_m"]] for a in ("swing", "lift")]
                         for i in range(N_LEGS)]).ravel()

    def unstable_error(self, code: int, time_s: float, value: float = 0.0) -> UnstableError:
        """The error of a failed check (``TICK_NAN``, ``TICK_CHASSIS_LOW``) at ``time_s``."""
        if code == TICK_NAN:
            return UnstableError(f"whole-robot simulation diverged at t = {time_s:.4f} s (NaN in "
                                 "the state); lower the arena stiffness or raise "
                                 "loop.whole_robot_substeps")
        if code == TICK_CHASSIS_LOW:
            return UnstableError(f"at t = {time_s:.4f} s the chassis is {value * 1e3:.2f} mm "
                                 "below the floor")
        raise ValueError(f"no instability code {code}")

    def reset(self) -> AdcSample:
        """Rest at u_0, chassis at its initial pose, at rest; restart the noise."""
        mujoco.mj_resetData(self.model, self.data)
        # two state buffers (the plant's states and the quadratures, EXT_QUADRATURES)
        # swapped every substep; raw pointers kept (ctypes conversions cost more than the
        # arithmetic)
        self._xs = [np.zeros((N_LEGS, N_EXT_STATES)) for _ in range(2)]
        self._xs[0][:, :N_STATES] = self.x0
        self._ptr = [b.ctypes.data for b in self._xs]
        self._cur = 0
        self.x = self._xs[0]
        self._v_cmd = np.zeros((N_LEGS, 2))
        self._ptr_v = self._v_cmd.ctypes.data
        self._ptr_p = self.params.ctypes.data
        self._rates = np.zeros((N_LEGS, 2))
        # the coupling's carried state lives in one C struct, shared by both paths
        self._st = _State()
        st = self._st
        self._pose = np.ctypeslib.as_array(st.pose)
        self._alpha = np.ctypeslib.as_array(st.alpha)
        self._force_world = np.ctypeslib.as_array(st.force_world)
        self._force_hip = np.ctypeslib.as_array(st.force_hip)
        self._normal_hip = np.ctypeslib.as_array(st.normal_hip)
        self._arm_world = np.ctypeslib.as_array(st.arm_world)
        self._rot = np.ctypeslib.as_array(st.rot)
        self._qvel_prev = np.ctypeslib.as_array(st.qvel_prev)
        self._pen = np.ctypeslib.as_array(st.pen)
        self._in_contact = np.ctypeslib.as_array(st.in_contact)
        self._eval_pose(self.x, self._pose)
        self._ext_block[:, 13:18] = self._law
        self.params[:, _EXT_BLOCK] = self._ext_block
        if self._native is not None:
            self._cfg = self._make_cfg()
            self._native_args = [self.model._address, self.data._address,
                                 ctypes.addressof(self._cfg), ctypes.addressof(st),
                                 self._ptr[0], self._ptr[1], self._ptr_v, self._ptr_p]
            self._ctx = _Ctx(*self._native_args, self.substeps, self._chassis_geom,
                             (ctypes.c_int * 2)(*_Q), (ctypes.c_int * 2)(*_QD),
                             (ctypes.c_int * 2)(*_VM), (ctypes.c_int * 2)(*_V),
                             OUTPUT_LAYOUT["i_m_A"].start, OUTPUT_LAYOUT["leg_xz_m"].start, 0.0)
        self._sync_legs()
        mujoco.mj_forward(self.model, self.data)
        self._qvel_prev[:] = self.data.qvel[0:6] if self.floating else 0.0
        self._rng = np.random.default_rng(self.seed)
        self._tick = 0
        return self._sample()

    def step(self, dac_counts: np.ndarray) -> AdcSample:
        """Hold ``dac_counts`` (1, 8) over one tick; return the ADC sample at its end."""
        dac = np.asarray(dac_counts)
        if dac.shape != (1, N_CHANNELS):
            raise ValueError(f"dac_counts must have shape (1, {N_CHANNELS}), got {dac.shape}")
        self._run_tick(self.electronics.dac_to_volts(dac).reshape(N_LEGS, 2))
        return self._sample()

    def step_volts(self, v_cmd_V: np.ndarray) -> None:
        """Hold amplifier commands ``v_cmd_V`` (4, 2) over one tick (no DAC quantisation)."""
        self._run_tick(np.asarray(v_cmd_V, dtype=float).reshape(N_LEGS, 2))

    def _run_tick(self, v_cmd: np.ndarray) -> None:
        if self._native is None:
            for _ in range(self.substeps):
                self.substep(v_cmd)
        else:
            self._v_cmd[:] = v_cmd
            self._st.cur = self._cur
            if self._native(*self._native_args, self.substeps):
                raise RuntimeError("whole-robot native substep failed")
            self._cur = self._st.cur
            self.x = self._xs[self._cur]
        self._tick += 1
        self._check()

    def _make_cfg(self) -> _Cfg:
        c = _Cfg()
        c.floating = int(self.floating)
        c.chassis = int(self._chassis)
        for i in range(N_LEGS):
            c.leg_body[i] = int(self._leg_bodies[i])
            c.tip_site[i] = int(self._tip_sites[i])
            for j in range(2):
                c.qadr[i][j] = int(self._qadr[i, j])
                c.dadr[i][j] = int(self._dadr[i, j])
                c.armature[i][j] = float(self._armature[i, j])
            c.side[i] = float(self._side[i])
            for j in range(3):
                c.hip[i][j] = float(self._hips[i, j])
        for j in range(3):
            c.floor_n[j] = float(self._floor_normal[j])
        c.radius, c.h, c.ext0 = self._radius, self.h_s, _EXT0
        c.n_params, c.n_states, c.clock = self.params.shape[1], N_EXT_STATES, _CLOCK
        return c

    # -- the coupling ---------------------------------------------------------------------
    def substep(self, v_cmd: np.ndarray) -> None:
        """One physics substep of the coupled system (see the module docstring)."""
        m, d = self.model, self.data
        # 1. the floor under each foot at t_k; the transmissions integrate its law over the
        # substep (the clock and the impulse quadratures start at zero)
        self._floor_inputs()
        x = self._xs[self._cur]
        x[:, _CLOCK:_IMPULSE.stop] = 0.0
        self._v_cmd[:] = v_cmd
        if self._fn.tick(N_LEGS, self._ptr[self._cur], self._ptr_v, self._ptr_p,
                         self._ptr[1 - self._cur]):
            raise RuntimeError("transmission substep evaluation failed")
        self._cur = 1 - self._cur
        self.x = self._xs[self._cur]
        self._rates[:] = self._pose[:, 2:4]
        self._eval_pose(self.x, self._pose)
        np.subtract(self._pose[:, 2:4], self._rates, out=self._alpha)
        self._alpha *= 1.0 / self.h_s
        # 2. the chassis receives the mean force each foot received, at its contact point;
        # the legs' inertial reaction from their acceleration over this substep
        np.multiply(self.x[:, _IMPULSE], 1.0 / self.h_s, out=self._force_hip)
        fb = self._force_hip * self._mirror                  # body frame
        rot = self._rot.reshape(3, 3)
        self._force_world[:] = fb @ rot.T                    # R f per row
        self._in_contact[:] = (self._force_hip * self._normal_hip).sum(axis=1) > 0.0
        np.multiply(self._armature, self._alpha, out=self._ff)
        d.qfrc_applied[self._dadr] = self._ff
        if self.floating:
            fw, r = self._force_world, self._arm_world
            tw = np.cross(r, fw).sum(axis=0)
            d.qfrc_applied[0:3] = fw.sum(axis=0)
            d.qfrc_applied[3:6] = tw @ rot                   # R^T tau: the free joint's local frame
        mujoco.mj_step(m, d)
        # the floor's work on the body as MuJoCo's step applied it (the free joint's force
        # over the step's displacement h v_{k+1}), for the energy ledger
        if self.floating:
            self._st.floor_work_body_J += float(d.qfrc_applied[0:6] @ d.qvel[0:6]) * self.h_s
        self._sync_legs()

    def _eval_pose(self, x: np.ndarray, out: np.ndarray) -> None:
        xs = np.ascontiguousarray(x)
        assert xs.shape[1] == N_EXT_STATES
        if self._fn.pose(N_LEGS, xs.ctypes.data, self._ptr_p, out.ctypes.data):
            raise RuntimeError("leg pose evaluation failed")

    def _sync_legs(self) -> None:
        """The transmission's leg angles and rates drive MuJoCo's leg hinges."""
        self._qleg[:, 0] = self._pose[:, 1]
        self._qleg[:, 1] = self._pose[:, 0]
        self._vleg[:, 0] = self._pose[:, 3]
        self._vleg[:, 1] = self._pose[:, 2]
        if self._leg_views:
            self.data.qpos[self._q0:self._q0 + N_CHANNELS] = self._qleg.ravel()
            self.data.qvel[self._d0:self._d0 + N_CHANNELS] = self._vleg.ravel()
        else:
            self.data.qpos[self._qadr] = self._qleg[:, ::-1]
            self.data.qvel[self._dadr] = self._vleg[:, ::-1]

    def _chassis_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The chassis' position and rotation at the current state (the free joint's qpos:
        MuJoCo's xpos/xmat are those of the last forward pass)."""
        d = self.data
        if not self.floating:
            return d.xpos[self._chassis], d.xmat[self._chassis].reshape(3, 3)
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, d.qpos[3:7])
        return d.qpos[0:3], rot.reshape(3, 3)

    def _floor_inputs(self) -> None:
        """The floor's law inputs of each transmission at t_k (params.py, "ext_*"): the foot
        sphere's penetration, the leg tip and its velocity, the chassis' velocity at the
        tip and the floor normal, hip frame; and for the chassis' share the rotation and
        each contact point's arm from the chassis origin (world)."""
        d = self.data
        pos, rot = self._chassis_pose()
        self._rot[:] = rot.ravel()
        n = self._floor_normal
        tip_b, tip_rel = self._tips(rot)
        self._pen[:] = self._radius - (pos + tip_rel) @ n
        self._arm_world[:] = tip_rel - self._radius * n                 # contact point - origin
        self._normal_hip[:] = (rot.T @ n) * self._mirror
        blk = self._ext_block
        blk[:, 0] = self._pen
        blk[:, 1:7] = self._pose[:, 4:10]
        if self.floating:
            # (the free joint: world linear, body-frame angular velocity) the chassis'
            # velocity over the substep: its t_k velocity extrapolated by the
            # last substep's change, i.e. the v_{k+1} with which MuJoCo's semi-implicit
            # Euler step will move it (so that the floor's penetration here and in the
            # next substep's start agree to O(h^3))
            vq = d.qvel[0:6]
            vp = 2.0 * vq - self._qvel_prev
            self._qvel_prev[:] = vq
            w = vp[3:6]
            blk[:, 7:10] = (vp[0:3] @ rot + np.cross(w, tip_b)) * self._mirror
        else:
            blk[:, 7:10] = 0.0
        blk[:, 10:13] = self._normal_hip
        self.params[:, _EXT_BLOCK] = blk

    def _check(self) -> None:
        d = self.data
        t = self.time_s
        if not (math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum())) and
                math.isfinite(float(self.x.sum()))):
            raise self.unstable_error(TICK_NAN, t)
        n = d.ncon
        if n > 0:   # the feet's floor is the transmissions'; a contact is the chassis'
            geom, dist = d.contact.geom[:n], d.contact.dist[:n]
            low = (np.any(geom == self._chassis_geom, axis=1)) & (dist < -1e-3)
            if np.any(low):
                raise self.unstable_error(TICK_CHASSIS_LOW, t, float(-dist[low].min()))

    def _sample(self) -> AdcSample:
        vm = self.x[:, _VM].reshape(1, N_CHANNELS)
        v = self.x[:, _V].reshape(1, N_CHANNELS)
        self.last_sample = AdcSample(*self.electronics.sample(vm, v, self._rng if self.noise else None))
        return self.last_sample

    def rest_dac(self) -> np.ndarray:
        vb = self.params[0, PARAM_INDEX["bias_V"]]
        return np.broadcast_to(self.electronics.volts_to_dac(np.array([[vb / 2]])), (1, N_CHANNELS)).copy()

    # -- evaluation -----------------------------------------------------------------------
    def outputs(self) -> np.ndarray:
        out = np.empty((N_LEGS, self._fn.n_outputs))
        xs = np.ascontiguousarray(self.x)
        if self._fn.outs(N_LEGS, xs.ctypes.data, self.params.ctypes.data, out.ctypes.data):
            raise RuntimeError("plant output evaluation failed")
        return out

    def record(self) -> np.ndarray:
        """The current state as one record (``RECORD_LAYOUT``, then qpos): the Python
        reference of ``hamr_whole_record``, the same values bit for bit. Recomputes
        MuJoCo's kinematics and body velocities at the current state (derived quantities
        only, recomputed by the next mj_step), so the feet are those of this instant."""
        m, d, x = self.model, self.data, self.x
        y = self.outputs()
        r = np.empty(RECORD_QPOS + m.nq)
        r[_R["q_m"]] = x[:, _Q].ravel()
        r[_R["qdot_m_per_s"]] = x[:, _QD].ravel()
        r[_R["vm_V"]] = x[:, _VM].ravel()
        r[_R["v_V"]] = x[:, _V].ravel()
        r[_R["i_m_A"]] = y[:, OUTPUT_LAYOUT["i_m_A"]].ravel()
        r[_R["leg_xz_m"]] = y[:, OUTPUT_LAYOUT["leg_xz_m"]].ravel()
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        pose = slice(_R["body_pos_m"].start, _R["body_quat"].stop)    # the free joint's qpos
        twist = slice(_R["body_vel_m_per_s"].start, _R["body_omega_rad_per_s"].stop)   # its qvel
        if self.floating:
            r[pose] = d.qpos[0:7]
            r[twist] = d.qvel[0:6]
        else:
            r[_R["body_pos_m"]] = d.xpos[self._chassis]
            r[_R["body_quat"]] = d.xquat[self._chassis]
            r[twist] = 0.0
        vel = np.empty(6)
        feet, feet_vel = _R["feet_world_m"].start, _R["feet_vel_world_m_per_s"].start
        for i, site in enumerate(self._tip_sites):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, int(site), vel, 0)
            r[feet + 3 * i:feet + 3 * i + 3] = d.site_xpos[site]
            r[feet_vel + 3 * i:feet_vel + 3 * i + 3] = vel[3:6]
        r[_R["contact_force_world_N"]] = self._force_world.ravel()
        r[_R["in_contact"]] = self._in_contact
        r[RECORD_QPOS:] = d.qpos
        return r

    def truth(self) -> WholeTruth:
        x, d = self.x, self.data
        y = self.outputs()
        feet = np.stack([d.site_xpos[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE,
                                                        f"{leg}_tip")] for leg in LEG_NAMES])
        if self.floating:
            pos, quat = d.qpos[0:3].copy(), d.qpos[3:7].copy()
            vel, omega = d.qvel[0:3].copy(), d.qvel[3:6].copy()
        else:
            pos, quat = d.xpos[self._chassis].copy(), d.xquat[self._chassis].copy()
            vel, omega = np.zeros(3), np.zeros(3)
        return WholeTruth(
            q_m=x[:, _Q].reshape(1, N_CHANNELS), qdot_m_per_s=x[:, _QD].reshape(1, N_CHANNELS),
            vm_V=x[:, _VM].reshape(1, N_CHANNELS), v_V=x[:, _V].reshape(1, N_CHANNELS),
            leg_xz_m=y[:, OUTPUT_LAYOUT["leg_xz_m"]].reshape(1, N_LEGS, 2),
            foot_m=y[:, OUTPUT_LAYOUT["foot_m"]].reshape(1, N_LEGS, 3),
            contact_force_N=self._force_hip.copy().reshape(1, N_LEGS, 3),
            i_m_A=y[:, OUTPUT_LAYOUT["i_m_A"]].reshape(1, N_CHANNELS),
            body_pos_m=pos, body_quat=quat, body_vel_m_per_s=vel, body_omega_rad_per_s=omega,
            feet_world_m=feet, contact_force_world_N=self._force_world.copy(),
            in_contact=self._in_contact != 0)

    def _tips(self, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The leg tips in the chassis frame, and their offset from the chassis origin in the
        world frame (rotation ``rot``)."""
        tip_b = self._pose[:, 4:7] * self._mirror + self._hips
        return tip_b, tip_b @ rot.T

    def feet_penetration_m(self) -> np.ndarray:
        """Signed penetration of each foot sphere into the floor at the current state (4,)."""
        pos, rot = self._chassis_pose()
        return self._radius - (pos + self._tips(rot)[1]) @ self._floor_normal

    def energy(self) -> EnergyAudit:
        """Energy audit of the current state, with the quadratures since reset.

        The MuJoCo part is recomputed at the current state (``mj_forward``); the leg
        hinges' armature is not physical inertia and is left out.
        """
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        mfull = np.zeros((m.nv, m.nv))
        _full_inertia(m, d, mfull)
        mfull[np.diag_indices(m.nv)] -= m.dof_armature
        kin = 0.5 * float(d.qvel @ mfull @ d.qvel)
        pot = float(np.sum(m.body_mass * d.xipos[:, 2])) * G_M_PER_S2
        pen = np.maximum(self.feet_penetration_m(), 0.0)
        b0 = EXT_INDEX["bristle_x_m"]
        z = self.x[:, b0:b0 + 3]
        z_t = z - self._normal_hip * (z * self._normal_hip).sum(axis=1, keepdims=True)
        ground = float(0.5 * self.arena.k_N_per_m * np.sum(pen * pen)
                       + 0.5 * self.arena.kt_N_per_m * np.sum(z_t * z_t))
        y = self.outputs()
        trans = float(np.sum(y[:, OUTPUT_LAYOUT["energy_J"]]))
        mech = float(np.sum(y[:, OUTPUT_LAYOUT["mech_energy_J"]]))
        q = {name: float(np.sum(self.x[:, col])) for name, col in EXT_INDEX.items()}
        return EnergyAudit(kin + pot, ground, trans, q["supplied_J"], q["dissipated_J"],
                           q["stop_J"], q["damping_J"], mech, q["actuator_work_J"],
                           q["floor_normal_J"], q["floor_tangential_J"], q["floor_work_leg_J"],
                           q["floor_work_chassis_J"], float(self._st.floor_work_body_J))

    # -- state access (linearisation) -----------------------------------------------------
    def get_state(self) -> np.ndarray:
        """Full state: MuJoCo qpos, qvel, transmission states, the friction's bristles
        (4 x 3), the chassis' previous velocity (the floor's velocity prediction,
        ``_floor_inputs``)."""
        b0 = EXT_INDEX["bristle_x_m"]
        return np.concatenate([self.data.qpos, self.data.qvel, self.x[:, :N_STATES].ravel(),
                               self.x[:, b0:b0 + 3].ravel(), self._qvel_prev])

    def set_state(self, s: np.ndarray) -> None:
        m, d = self.model, self.data
        nq, nv = m.nq, m.nv
        d.qpos[:] = s[:nq]
        d.qvel[:] = s[nq:nq + nv]
        k = nq + nv
        self.x[:, :N_STATES] = s[k:k + N_LEGS * N_STATES].reshape(N_LEGS, N_STATES)
        k += N_LEGS * N_STATES
        b0 = EXT_INDEX["bristle_x_m"]
        self.x[:, b0:b0 + 3] = s[k:k + 3 * N_LEGS].reshape(N_LEGS, 3)
        self._qvel_prev[:] = s[k + 3 * N_LEGS:]
        self._eval_pose(self.x, self._pose)
        self._sync_legs()
        mujoco.mj_forward(m, d)


def u0_volts(plant: WholeRobotPlant) -> np.ndarray:
    """u_0 = V_b / 2 on every actuator, shape (4, 2)."""
    return np.full((N_LEGS, 2), 0.5 * plant.params[0, PARAM_INDEX["bias_V"]])


__all__ = ["WholeRobotPlant", "WholeTruth", "EnergyAudit", "UnstableError", "u0_volts",
           "WholeNativeInterface", "RECORD_LAYOUT", "RECORD_QPOS"]
