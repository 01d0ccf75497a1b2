"""The presentation of one whole-robot run (``hamrgen run``): RUN.png and the gait video.

- :func:`run_figure`: one PNG (Agg backend, no display): the body's path in the world x-y
  plane, its forward speed with the per-stride means, and one leg's estimate against the
  truth and the reference.
- :func:`gait_video`: the run's generalized positions replayed in MuJoCo and rendered
  offscreen (EGL by default, or whatever ``MUJOCO_GL`` names) by a camera that tracks the
  chassis, in slow motion, written as a GIF with Pillow. Where no OpenGL context can be
  created it raises :class:`NoGLError` (a :class:`~hamrgen.errors.UserError`): the caller
  reports it in one line and keeps the run's other outputs.

The trajectory is the dict of arrays docs/trajectory-format.md describes ("Whole-robot run").
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from pathlib import Path
from typing import Any, Iterator, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

from hamrgen.atomic import write_atomic  # noqa: E402
from hamrgen.errors import TrajectoryError, UserError  # noqa: E402
from hamrgen.robot.schema import LEG_NAMES  # noqa: E402
from hamrgen.robot.shape import N_CHANNELS  # noqa: E402
from hamrgen.whole.locomotion import yaw_rad  # noqa: E402

#: Default slow-motion factor of the video: a 30 Hz stride (33 ms) lasts 0.33 s on screen,
#: 10 frames at 30 fps; a 1 s run plays for 10 s.
DEFAULT_SLOWDOWN = 10.0
#: Default video size, pixels: keeps the GIF of a 1 s run well under 3 MB.
DEFAULT_WIDTH, DEFAULT_HEIGHT = 320, 240
#: Tracking camera: distance (m), azimuth and elevation (deg): a low side view that shows the
#: legs under the chassis.
CAMERA = (0.09, 110.0, -28.0)
#: Fog start and end, in units of the model's extent (fades the far floor's fine checker).
FOG_EXTENTS = (1.2, 3.0)
#: The floor texture's repeat is scaled by this: 0.5, squares twice as large (a smaller
#: GIF; they still show the motion).
FLOOR_CHECKER_SCALE = 0.5
#: Colours of the GIF's one palette.
GIF_COLOURS = 64
#: The leg whose estimate the figure shows, and how many strides of it (the end of the run).
FIGURE_LEG = "FL"
LEG_STRIDES = 3

_FIGURE_KEYS = ("t_s", "body_pos_m", "body_quat", "body_vel_m_per_s", "q_m")
_GL_OFF = ("disable", "disabled", "off", "false", "0")


class NoGLError(UserError):
    """No OpenGL context for offscreen rendering: the video cannot be made (the run's other
    outputs are unaffected)."""


# -- the figure ---------------------------------------------------------------------------

def _scalar(traj: Mapping[str, Any], key: str, default: Any = None) -> Any:
    """A scalar or string entry (a 0-d array once it went through an NPZ file)."""
    v = traj.get(key, default)
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v.item()
    return v


def stride_speeds_mm_per_s(t_s: np.ndarray, along_m: np.ndarray,
                           freq_Hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-stride mean speed from the displacement between stride boundaries.

    ``along_m`` (T,) the position along the heading. Returns (edges_s (n+1,),
    speeds_mm_per_s (n,)) for the n whole strides from t_s[0] (the ticks nearest the
    boundaries); both empty when the run is shorter than one stride.
    """
    t0 = float(t_s[0])
    n = int(math.floor((float(t_s[-1]) - t0) * freq_Hz + 1e-9))
    if n < 1:
        return np.empty(0), np.empty(0)
    # the tick nearest each boundary (t_s is uniform), as RUN.json's per-stride speeds
    dt = (float(t_s[-1]) - t0) / (len(t_s) - 1)
    idx = np.minimum(np.rint(np.arange(n + 1) / (freq_Hz * dt)).astype(int), len(t_s) - 1)
    edges = t_s[idx]
    return edges, 1e3 * np.diff(along_m[idx]) / np.diff(edges)


def _headline(metrics: Mapping[str, Any] | None) -> str:
    """'v = .. mm/s, nu = .., sigma = .., epsilon = ..' from RUN.json's metrics (top level or
    under 'locomotion'); the missing ones are left out."""
    if not metrics:
        return ""
    m = metrics.get("locomotion", metrics) if isinstance(metrics.get("locomotion"), Mapping) \
        else metrics
    parts = []
    for key, name, fmt in (("v_mm_per_s", "v", "{:.1f} mm/s"), ("nu", "ν", "{:.3f}"),
                           ("sigma", "σ", "{:.3f}"), ("epsilon", "ε", "{:.3g}")):
        val = m.get(key)
        if isinstance(val, (int, float)) and not isinstance(val, bool):
            parts.append(f"{name} = " + fmt.format(val))
    return ", ".join(parts)


def _need(traj: Mapping[str, Any], key: str, shape_tail: tuple[int, ...], t: int) -> np.ndarray:
    if key not in traj:
        raise TrajectoryError(f"trajectory: array {key!r} is missing; the run figure needs "
                              f"{', '.join(_FIGURE_KEYS)}")
    a = np.asarray(traj[key], dtype=float)
    if a.shape != (t,) + shape_tail:
        raise TrajectoryError(f"trajectory[{key!r}]: shape {a.shape}, expected "
                              f"{(t,) + shape_tail} (T = len(t_s))")
    return a


def run_figure(traj: Mapping[str, Any], metrics: Mapping[str, Any] | None, path: Path) -> None:
    """Write RUN.png: body path (world x-y, mm), forward speed (mm/s) with its per-stride
    means, and leg FL's q (um): truth, estimate and reference over the last strides.

    ``traj`` is the run's dict of arrays (docs/trajectory-format.md, "Whole-robot run");
    ``metrics`` RUN.json's metrics (optional: the title shows v, nu, sigma, epsilon and the
    speed panel the measurement window when given). Raises TrajectoryError on a missing or
    mis-shaped array.
    """
    t_s = np.asarray(traj.get("t_s", ()), dtype=float)
    if t_s.ndim != 1 or t_s.size < 2:
        raise TrajectoryError("trajectory['t_s']: needs a 1-d array of at least 2 ticks")
    n = t_s.size
    pos = _need(traj, "body_pos_m", (3,), n)
    quat = _need(traj, "body_quat", (4,), n)
    vel = _need(traj, "body_vel_m_per_s", (3,), n)
    q = _need(traj, "q_m", (N_CHANNELS,), n)
    gait = str(_scalar(traj, "gait", "run"))
    freq = _scalar(traj, "freq_Hz")
    freq_Hz = float(freq) if freq is not None else float("nan")
    mode = str(_scalar(traj, "mode", ""))

    fig = plt.figure(figsize=(12, 7.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.35))
    ax_path = fig.add_subplot(grid[:, 0])
    ax_v = fig.add_subplot(grid[0, 1])
    ax_q = fig.add_subplot(grid[1, 1])
    title = f"{gait} at {freq_Hz:g} Hz" + (f", {mode}" if mode else "")
    head = _headline(metrics)
    fig.suptitle(title + ("\n" + head if head else ""))

    # 1. path: equal axes so that a curve is seen as curved
    xy = pos[:, :2] * 1e3
    ax_path.plot(xy[:, 0], xy[:, 1], lw=1.2, color="C0", label="chassis origin")
    ax_path.plot(*xy[0], "o", color="C2", ms=8, label=f"start (t = {t_s[0]:.2f} s)")
    ax_path.plot(*xy[-1], "s", color="C3", ms=8, label=f"end (t = {t_s[-1]:.2f} s)")
    yaw = yaw_rad(quat)
    h0 = np.array([math.cos(yaw[0]), math.sin(yaw[0])])
    span = max(float(np.ptp(xy, axis=0).max()), 5.0)
    ax_path.annotate("", xy=xy[0] + 0.15 * span * h0, xytext=xy[0],
                     arrowprops=dict(arrowstyle="->", color="C2"))
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set(xlabel="world x [mm]", ylabel="world y [mm]",
                title="body path (arrow: initial heading)")
    ax_path.legend(fontsize=8, loc="best")
    ax_path.grid(alpha=0.3)

    # 2. forward speed: along the initial heading, as the metrics measure it
    v_fwd = 1e3 * (vel[:, :2] @ h0)
    ax_v.plot(t_s, v_fwd, lw=0.6, color="0.6", label="body velocity along initial heading")
    if math.isfinite(freq_Hz) and freq_Hz > 0:
        edges, vs = stride_speeds_mm_per_s(t_s, pos[:, :2] @ h0, freq_Hz)
        if vs.size:
            ax_v.stairs(vs, edges, color="C0", lw=2.0, baseline=None,
                        label=f"per-stride mean ({vs.size} strides)")
    m = (metrics or {}).get("locomotion", metrics or {})
    win = m.get("window_s") if isinstance(m, Mapping) else None
    if win is not None and len(win) == 2:
        ax_v.axvspan(float(win[0]), float(win[1]), color="C1", alpha=0.08,
                     label="metrics window")
    if isinstance(m, Mapping) and isinstance(m.get("v_mm_per_s"), (int, float)):
        ax_v.axhline(float(m["v_mm_per_s"]), color="C1", ls="--", lw=1.0,
                     label=f"v = {m['v_mm_per_s']:.1f} mm/s")
    tip = metrics.get("tipped_over") if isinstance(metrics, Mapping) else None
    if isinstance(tip, Mapping) and isinstance(tip.get("t_s"), (int, float)):
        # what the speed shows after it is a robot on its chassis
        ax_v.axvline(float(tip["t_s"]), color="C3", lw=1.5,
                     label=f"tipped over ({tip.get('edge', '?')} edge), t = {tip['t_s']:.2f} s")
    ax_v.axhline(0.0, color="k", lw=0.5)
    ax_v.set(xlabel="t [s]", ylabel="forward speed [mm/s]", title="forward speed")
    ax_v.legend(fontsize=8, loc="best")
    ax_v.grid(alpha=0.3)

    # 3. one leg's estimate vs truth: the last strides (a whole run is too dense to read)
    leg = LEG_NAMES.index(FIGURE_LEG)
    if math.isfinite(freq_Hz) and freq_Hz > 0:
        sel = t_s >= t_s[-1] - LEG_STRIDES / freq_Hz
    else:
        sel = np.ones(n, dtype=bool)
    tq = t_s[sel] * 1e3
    for c, (what, color) in enumerate((("swing", "C0"), ("lift", "C3"))):
        ch = 2 * leg + c
        truth = q[sel, ch] * 1e6
        ax_q.plot(tq, truth, color=color, lw=1.4, label=f"{what} truth")
        if "q_hat_m" in traj:
            est = _need(traj, "q_hat_m", (N_CHANNELS,), n)[sel, ch] * 1e6
            rms = float(np.sqrt(np.mean((est - truth) ** 2)))
            ax_q.plot(tq, est, color=color, lw=1.0, ls="--",
                      label=f"{what} estimate (rms err {rms:.2f} um)")
        if "q_ref_m" in traj:
            ax_q.plot(tq, _need(traj, "q_ref_m", (N_CHANNELS,), n)[sel, ch] * 1e6, color=color,
                      lw=0.9, ls=":", label=f"{what} reference")
    ax_q.set(xlabel="t [ms]", ylabel="actuator deflection q [um]",
             title=f"{FIGURE_LEG} actuators: estimate vs truth"
                   + (f" (last {LEG_STRIDES} strides)" if not sel.all() else ""))
    ax_q.legend(fontsize=7, ncol=3, loc="best")
    ax_q.grid(alpha=0.3)

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=100, format="png")
    plt.close(fig)
    write_atomic(Path(path), lambda fh: fh.write(buf.getvalue()))


# -- the video ----------------------------------------------------------------------------

def _no_gl(why: str) -> NoGLError:
    return NoGLError(
        f"no OpenGL (EGL/OSMesa) for the offscreen gait video ({why}): install libegl1 "
        "(with a GPU or Mesa driver) and set MUJOCO_GL=egl, or install libosmesa6 and set "
        "MUJOCO_GL=osmesa; the run's other outputs were written")


def _first_sentence(e: BaseException) -> str:
    """``Type: first sentence`` of an exception (OpenGL's messages run to several)."""
    text = str(e).strip().splitlines()[0] if str(e).strip() else "failed"
    return f"{type(e).__name__}: {text.split('. ')[0].rstrip('.')}"


def _make_context(width: int, height: int) -> Any:
    """An OpenGL context for the backend ``MUJOCO_GL`` names (EGL when unset), current.

    MuJoCo picks its own default context class when it is first imported, long before a
    run ends (hamrgen's plant imports it), and the default then is GLFW, which needs a
    display; so the context is made here, by name, rather than by ``mujoco.Renderer``.
    """
    backend = os.environ.get("MUJOCO_GL", "").strip().lower()
    if not backend:
        os.environ["MUJOCO_GL"] = backend = "egl"
    if backend in _GL_OFF:
        raise _no_gl(f"rendering is disabled by MUJOCO_GL={backend}")
    ctx = None
    try:
        # imported here: each module sets PYOPENGL_PLATFORM for itself when imported
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend in ("glfw", "glx", "enable", "enabled", "on", "true", "1"):
            from mujoco.glfw import GLContext
        else:
            raise _no_gl(f"MUJOCO_GL={backend!r} is not egl, osmesa or glfw")
        if isinstance(GLContext, type):
            # freed explicitly (_frames); a half-made context's own __del__ would print a
            # traceback at collection (OSMesa's does), which is no part of a clear message
            GLContext = type(f"_Owned{GLContext.__name__}", (GLContext,),
                             {"__del__": lambda self: None})
        ctx = GLContext(width, height)
        ctx.make_current()
    except NoGLError:
        raise
    except Exception as e:  # missing library, no device, no display: all mean "no GL"
        if ctx is not None:
            with contextlib.suppress(Exception):
                ctx.free()
        raise _no_gl(f"MUJOCO_GL={backend}: {_first_sentence(e)}") from e
    return ctx


def _frame_ticks(t_s: np.ndarray, frame_s: float, slowdown: float) -> np.ndarray:
    """Tick index shown in each video frame: frame j shows run time t_0 + j frame_s / slowdown
    (the nearest earlier tick)."""
    dur = float(t_s[-1] - t_s[0])
    n = int(math.floor(dur * slowdown / frame_s + 1e-9)) + 1
    want = t_s[0] + np.arange(n) * frame_s / slowdown
    return np.clip(np.searchsorted(t_s, want + 1e-12, side="right") - 1, 0, len(t_s) - 1)


def _video_look(model: mujoco.MjModel) -> None:
    """Visual-only settings of the replayed model (nothing here touches its physics)."""
    model.vis.quality.offsamples = 0            # no MSAA: see _frames
    model.vis.map.fogstart, model.vis.map.fogend = FOG_EXTENTS
    model.vis.rgba.fog = np.array([0.80, 0.84, 0.90, 1.0], np.float32)  # also the sky
    model.mat_texrepeat[:] *= FLOOR_CHECKER_SCALE


def _add_trail(scene: mujoco.MjvScene, dots_m: np.ndarray, floor_pos_m: np.ndarray,
               floor_mat: np.ndarray) -> None:
    """The chassis' path so far, as flat dots on the floor (the floor's checker alone does
    not show where the robot has been): ``dots_m`` (n, 3) chassis origins, projected onto
    the floor plane (it may be sloped) just above it."""
    normal = floor_mat.reshape(3, 3)[:, 2]
    size = np.array([4e-4, 4e-4, 2e-5])
    rgba = np.array([0.1, 0.6, 0.2, 1.0], np.float32)
    for p in dots_m:
        if scene.ngeom >= scene.maxgeom:
            return
        on_floor = p - float((p - floor_pos_m) @ normal) * normal + 3e-5 * normal
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], int(mujoco.mjtGeom.mjGEOM_CYLINDER),
                            size, on_floor, floor_mat, rgba)
        scene.ngeom += 1


def _frames(model: mujoco.MjModel, qpos: np.ndarray, t_s: np.ndarray, ticks: np.ndarray,
            width: int, height: int, slowdown: float, label: str) -> Iterator[Image.Image]:
    """Render the frames (RGB images) of ``ticks``: raises NoGLError before the first one
    where no context can be made."""
    ctx = _make_context(width, height)
    con = None
    try:
        try:
            con = mujoco.MjrContext(model, int(mujoco.mjtFontScale.mjFONTSCALE_100))
        except Exception as e:
            raise _no_gl(f"MuJoCo's render context: {_first_sentence(e)}") from e
        mujoco.mjr_setBuffer(int(mujoco.mjtFramebuffer.mjFB_OFFSCREEN), con)
        data = mujoco.MjData(model)
        scene = mujoco.MjvScene(model, maxgeom=2000)
        # software GL (Mesa's llvmpipe behind EGL) spends most of a frame on reflections and
        # multisampling and shadows (off: ~10 ms a frame, not ~120). Fog fades the far
        # floor: its fine checker is what makes a GIF big.
        scene.flags[int(mujoco.mjtRndFlag.mjRND_REFLECTION)] = 0
        scene.flags[int(mujoco.mjtRndFlag.mjRND_SHADOW)] = 0
        scene.flags[int(mujoco.mjtRndFlag.mjRND_SKYBOX)] = 0
        scene.flags[int(mujoco.mjtRndFlag.mjRND_FOG)] = 1
        opt = mujoco.MjvOption()
        cam = mujoco.MjvCamera()
        cam.type = int(mujoco.mjtCamera.mjCAMERA_TRACKING)
        cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
        cam.distance, cam.azimuth, cam.elevation = CAMERA
        viewport = mujoco.MjrRect(0, 0, width, height)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        # trail: 70 dots over the run, the chassis' origin (the free joint's qpos[0:3]);
        # none when the chassis is welded
        trail_idx = np.unique(np.linspace(0, len(t_s) - 1, 70).astype(int))
        free = model.njnt > 0 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
        floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        for k in ticks:
            data.qpos[:] = qpos[k]
            mujoco.mj_forward(model, data)
            mujoco.mjv_updateScene(model, data, opt, None, cam,
                                   int(mujoco.mjtCatBit.mjCAT_ALL), scene)
            if free and floor >= 0:
                _add_trail(scene, qpos[trail_idx[trail_idx <= k], 0:3],
                           data.geom_xpos[floor], data.geom_xmat[floor])
            mujoco.mjr_render(viewport, scene, con)
            mujoco.mjr_readPixels(rgb, None, viewport, con)
            img = Image.fromarray(np.flipud(rgb))
            draw = ImageDraw.Draw(img)
            text = f"t = {t_s[k] - t_s[0]:.3f} s   {slowdown:g}x slow motion"
            draw.rectangle((0, height - 14, width, height), fill=(20, 20, 20))
            draw.text((4, height - 13), text, fill=(255, 255, 255))
            if label:
                draw.rectangle((0, 0, width, 13), fill=(20, 20, 20))
                draw.text((4, 1), label, fill=(255, 255, 255))
            yield img
    finally:
        if con is not None:
            con.free()
        ctx.free()


def gait_video(mjcf: str, qpos: np.ndarray, t_s: np.ndarray, path: Path, fps: int = 30,
               slowdown: float = DEFAULT_SLOWDOWN, width: int = DEFAULT_WIDTH,
               height: int = DEFAULT_HEIGHT, label: str = "") -> Path:
    """Render the run offscreen and write it as an animated GIF; returns the path written
    (``path`` with the suffix ``.gif``).

    ``mjcf`` the model the run used, ``qpos`` (T, nq) its generalized positions at the
    ticks ``t_s`` (T,). The camera tracks the chassis; video time runs ``slowdown`` times
    slower than the run (stated in every frame); ``label`` (e.g. gait and frequency) is
    printed on top. The GIF's frame delay is a whole number of centiseconds, so ``fps``
    is rounded to 100/round(100/fps) and frames are sampled at that rate (the slow-motion
    factor stays exact). The OpenGL backend is ``MUJOCO_GL`` (set to ``egl`` when unset).

    Raises NoGLError (a UserError: the caller reports it and carries on) where no OpenGL
    context can be created, UserError on bad arguments; nothing is written then.
    """
    path = Path(path).with_suffix(".gif")
    qpos = np.asarray(qpos, dtype=float)
    t_s = np.asarray(t_s, dtype=float)
    if fps <= 0 or not slowdown > 0 or width < 16 or height < 16:
        raise UserError(f"gait_video: fps = {fps}, slowdown = {slowdown}, size = "
                        f"{width}x{height}; need fps > 0, slowdown > 0, size >= 16x16")
    try:
        model = mujoco.MjModel.from_xml_string(mjcf)
    except Exception as e:
        raise UserError(f"gait_video: the run's mjcf does not load in MuJoCo: {e}") from e
    if t_s.ndim != 1 or t_s.size < 2 or qpos.shape != (t_s.size, model.nq):
        raise TrajectoryError(f"gait_video: qpos {qpos.shape} and t_s {t_s.shape} must be "
                              f"(T, nq = {model.nq}) and (T,) with T >= 2")
    # the offscreen buffer is the model's <visual><global offwidth/offheight>
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    _video_look(model)
    delay_cs = max(2, round(100.0 / fps))      # browsers play delays below 20 ms slower
    ticks = _frame_ticks(t_s, delay_cs / 100.0, slowdown)
    # one palette for every frame, from the middle and the last frame (the trail's colour
    # first appears late): no flicker, no per-frame tables; no dithering, which would
    # defeat the GIF's LZW compression
    probe = np.concatenate([ticks[[len(ticks) // 2, -1]], ticks])
    frames: list[Image.Image] = []
    seen: list[Image.Image] = []
    palette: Image.Image | None = None
    # closing(): the GL context is freed here even when a frame fails, not at collection
    with contextlib.closing(_frames(model, qpos, t_s, probe, width, height, slowdown,
                                    label)) as rendered:
        for img in rendered:
            if len(seen) < 2:
                seen.append(img)
                continue
            if palette is None:
                both = Image.new("RGB", (width, 2 * height))
                both.paste(seen[0], (0, 0))
                both.paste(seen[1], (0, height))
                # octree keeps the legs' thin, saturated colour; median cut spends it on
                # the floor's shades
                palette = both.quantize(colors=GIF_COLOURS, method=Image.Quantize.FASTOCTREE)
            frames.append(img.quantize(palette=palette, dither=Image.Dither.NONE))
    write_atomic(path, lambda fh: frames[0].save(
        fh, format="GIF", save_all=True, append_images=frames[1:], duration=10 * delay_cs,
        loop=0, optimize=False))
    return path


__all__ = ["run_figure", "gait_video", "NoGLError", "stride_speeds_mm_per_s",
           "DEFAULT_SLOWDOWN"]
