"""RUN.png and the gait video of a whole-robot run (hamrgen.report.run).

The trajectory is real: 0.1 s of the default robot on its floor, open loop (a trot-phased
sine about u_0 through the DAC), recorded the way ``hamrgen run`` records it. The estimate
and reference are the truth plus offsets (the figure only plots them).
"""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hamrgen.errors import TrajectoryError, UserError
from hamrgen.plant.whole_robot import WholeRobotPlant, u0_volts
from hamrgen.report import run as run_report
from hamrgen.report.run import NoGLError, gait_video, run_figure, stride_speeds_mm_per_s
from hamrgen.robot.load import load

REPO = Path(__file__).resolve().parents[1]
FREQ_HZ = 30.0
SECONDS = 0.1


def record_run(seconds: float) -> dict:
    robot = load(None)
    pl = WholeRobotPlant(robot, noise=False)
    n = int(round(seconds * robot.loop_hz))
    u0 = u0_volts(pl).ravel()
    # trot phasing: diagonal pairs (FL, RR) and (FR, RL) in antiphase, lift 90 deg ahead
    phase = np.repeat([0.0, np.pi, np.pi, 0.0], 2) + np.tile([0.0, np.pi / 2], 4)
    rec: dict[str, list] = {}
    sample = pl.last_sample
    for k in range(n):
        t = k * robot.period_s
        tr = pl.truth()
        dac = pl.electronics.volts_to_dac((u0 + 60.0 * np.sin(2 * np.pi * FREQ_HZ * t + phase))[None])
        for key, val in (("t_s", t), ("body_pos_m", tr.body_pos_m), ("body_quat", tr.body_quat),
                         ("body_vel_m_per_s", tr.body_vel_m_per_s),
                         ("body_omega_rad_per_s", tr.body_omega_rad_per_s),
                         ("feet_world_m", tr.feet_world_m),
                         ("contact_force_world_N", tr.contact_force_world_N),
                         ("in_contact", tr.in_contact), ("q_m", tr.q_m[0]),
                         ("leg_xz_m", tr.leg_xz_m[0]), ("vm_counts", sample.vm_counts[0]),
                         ("v_counts", sample.v_counts[0]), ("dac_counts", dac[0]),
                         ("i_m_A", tr.i_m_A[0]), ("vm_V", tr.vm_V[0]), ("qpos", pl.data.qpos)):
            rec.setdefault(key, []).append(np.array(val, copy=True))
        sample = pl.step(dac)
    traj = {k: np.array(v) for k, v in rec.items()}
    for k in ("vm_counts", "v_counts", "dac_counts"):
        traj[k] = traj[k].astype(np.uint16)
    traj["feet_vel_world_m_per_s"] = np.gradient(traj["feet_world_m"], traj["t_s"], axis=0)
    traj["q_hat_m"] = traj["q_m"] + 0.3e-6
    traj["q_ref_m"] = traj["q_m"] - 2e-6
    traj["leg_xz_hat_m"] = traj["leg_xz_m"] + 1e-6
    traj.update(mjcf=pl.xml, gait="trot", freq_Hz=FREQ_HZ, mode="open-loop coupled")
    return traj


@pytest.fixture(scope="module")
def traj() -> dict:
    return record_run(SECONDS)


def test_run_figure_from_the_npz_round_trip(traj, tmp_path):
    npz = tmp_path / "RUN.npz"
    np.savez_compressed(npz, **traj)
    with np.load(npz) as z:          # scalars and strings come back as 0-d arrays
        loaded = {k: z[k] for k in z.files}
    png = tmp_path / "RUN.png"
    metrics = {"locomotion": {"v_mm_per_s": -41.7, "nu": -0.15, "sigma": 0.62,
                              "epsilon": 0.004, "window_s": [0.0, 0.0667]},
               "tipped_over": {"t_s": 0.05, "edge": "rear"}}    # marked on the speed panel
    run_figure(loaded, metrics, png)
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size == (1200, 750)
    assert {p.name for p in tmp_path.iterdir()} == {"RUN.npz", "RUN.png"}   # no temp left
    assert run_report._headline(metrics) == "v = -41.7 mm/s, ν = -0.150, σ = 0.620, ε = 0.004"
    assert run_report._headline(None) == ""


def test_run_figure_names_a_missing_or_misshaped_array(traj, tmp_path):
    bad = {k: v for k, v in traj.items() if k != "body_vel_m_per_s"}
    with pytest.raises(TrajectoryError, match="'body_vel_m_per_s' is missing"):
        run_figure(bad, None, tmp_path / "RUN.png")
    bad = dict(traj, q_m=traj["q_m"][:, :4])
    with pytest.raises(TrajectoryError, match=r"trajectory\['q_m'\]: shape"):
        run_figure(bad, None, tmp_path / "RUN.png")
    assert not list(tmp_path.iterdir())


def test_stride_speeds_are_the_displacement_per_stride():
    t = np.arange(2501) / 2500.0
    x = 0.05 * t + 1e-3 * np.sin(2 * np.pi * 30.0 * t) ** 2    # 50 mm/s, an in-stride wobble
    edges, v = stride_speeds_mm_per_s(t, x, 30.0)
    assert v.size == 30 and edges.size == 31
    # the wobble comes back every stride: only the boundaries' rounding to ticks is left
    assert np.allclose(v, 50.0, atol=0.1) and np.allclose(np.diff(edges), 1 / 30.0, atol=4e-4)
    assert not np.allclose(np.diff(x[::40]) / np.diff(t[::40]), 0.05, atol=1e-3)
    assert stride_speeds_mm_per_s(t[:50], x[:50], 30.0)[1].size == 0


def _egl_expected() -> bool:
    backend = os.environ.get("MUJOCO_GL", "egl").lower() or "egl"
    return backend == "egl" and ctypes.util.find_library("EGL") is not None


@pytest.mark.skipif(not _egl_expected(), reason="no libEGL here (the no-GL path is tested below)")
def test_gait_video_tracks_the_chassis_in_slow_motion(traj, tmp_path):
    out = gait_video(traj["mjcf"], traj["qpos"], traj["t_s"], tmp_path / "RUN.mp4", fps=30,
                     slowdown=2.0, width=160, height=120, label="trot 30 Hz")
    assert out == tmp_path / "RUN.gif" and out.exists()
    assert {p.name for p in tmp_path.iterdir()} == {"RUN.gif"}
    with Image.open(out) as im:
        # 0.0996 s of run x 2 at 100/3 fps (30 ms frames): 7 frames
        assert im.n_frames == 7 and im.info["duration"] == 30 and im.size == (160, 120)
        frames = []
        for i in range(im.n_frames):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB"), dtype=int))
    assert out.stat().st_size < 200_000
    # the chassis (blue) stays in the middle of the picture although the body moved: a
    # camera fixed at the start sees it drift by ~8 px here, the tracking one by ~2 px
    moved_mm = 1e3 * np.linalg.norm(traj["body_pos_m"][-1, :2] - traj["body_pos_m"][0, :2])
    assert moved_mm > 2.0
    centre = []
    for f in (frames[0], frames[-1]):
        blue = (f[..., 2] > f[..., 0] + 60) & (f[..., 2] > 100)
        assert blue.sum() > 500
        ys, xs = np.nonzero(blue)
        centre.append(np.array([xs.mean(), ys.mean()]))
        assert np.all(np.abs(centre[-1] - [80, 60]) < 10), centre
    assert np.linalg.norm(centre[1] - centre[0]) < 4.0, centre
    # and the floor under it moves: the frames differ
    assert np.abs(frames[0] - frames[-1]).mean() > 1.0


def _fail_like_egl(*args, **kwargs):
    raise RuntimeError("Cannot initialize a EGL device display. This likely means that your "
                       "EGL driver does not support the PLATFORM_DEVICE extension")


def test_no_gl_is_a_one_line_user_error_and_writes_nothing(traj, tmp_path, monkeypatch):
    import mujoco.egl   # here, not at collection: it sets PYOPENGL_PLATFORM=egl
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setattr(mujoco.egl, "GLContext", _fail_like_egl)
    with pytest.raises(NoGLError) as err:
        gait_video(traj["mjcf"], traj["qpos"], traj["t_s"], tmp_path / "RUN.gif")
    msg = str(err.value)
    assert isinstance(err.value, UserError) and "\n" not in msg
    for part in ("no OpenGL (EGL/OSMesa)", "Cannot initialize a EGL device display",
                 "libegl1", "MUJOCO_GL", "the run's other outputs were written"):
        assert part in msg, (part, msg)
    assert not list(tmp_path.iterdir())
    # rendering switched off, and a backend name MuJoCo does not know: the same error
    for value, part in (("off", "disabled by MUJOCO_GL=off"), ("vulkan", "'vulkan' is not")):
        monkeypatch.setenv("MUJOCO_GL", value)
        with pytest.raises(NoGLError, match=part):
            gait_video(traj["mjcf"], traj["qpos"], traj["t_s"], tmp_path / "RUN.gif")
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None,
                    reason="OSMesa is installed here: its context would be created")
def test_a_backend_without_its_library_gives_the_error_not_a_traceback(tmp_path):
    """A real failure: MUJOCO_GL=osmesa where libOSMesa is missing (own process: the GL
    platform PyOpenGL binds is fixed per process)."""
    code = f"""
import numpy as np, mujoco
from hamrgen.report.run import NoGLError, gait_video
xml = "<mujoco><worldbody><geom name='floor' type='plane' size='1 1 .1'/></worldbody></mujoco>"
try:
    gait_video(xml, np.zeros((3, 0)), np.array([0.0, 0.1, 0.2]), {str(tmp_path / 'v.gif')!r})
except NoGLError as e:
    print("NOGL", e)
"""
    env = dict(os.environ, MUJOCO_GL="osmesa", PYTHONPATH=str(REPO))
    env.pop("PYOPENGL_PLATFORM", None)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr   # no traceback at all
    assert proc.stdout.startswith("NOGL no OpenGL (EGL/OSMesa)"), proc.stdout + proc.stderr
    assert "MUJOCO_GL=osmesa" in proc.stdout and proc.stdout.count("\n") == 1
    assert not list(tmp_path.iterdir())
