"""The simulated world: the PA-10 and a scene's objects in MuJoCo, rendered offscreen.

Needs the ``[sim]`` extra (``pip install "rpdhmm[sim]"``: MuJoCo, and
imageio with its ffmpeg for MP4 video); nothing else in rpdhmm imports this
module. MuJoCo compiles the shipped URDF itself (``mujoco.MjSpec``: one
source for Pinocchio, KDL and MuJoCo, so the kinematics cannot drift apart;
MuJoCo fuses the fixed base and flange links, the flange is ``link7``);
:class:`SimWorld` adds the gripper, the held object and the boxes of a
:class:`rpdhmm.robot.world.World`, a table, lights and a camera.

Execution is **kinematic playback plus collision queries**, not position
control: the joint trajectory from IK is set posture by posture at its
timing (``JointTrajectory.times``) and MuJoCo's collision detection reports
the contacts of each posture. The URDF has no published inertias and the
PA-10's servo gains are not public, so a simulated position controller
would add tracking errors of invented dynamics to the motion the measures
are about; playback shows the planned motion exactly. The success measures
themselves are geometric (:func:`rpdhmm.robot.world.check_execution`, with
Pinocchio's collision library); :meth:`SimWorld.contacts` is MuJoCo's view of
the same postures.

Rendering is offscreen through EGL (``MUJOCO_GL=egl``, set here unless the
environment chose one; OSMesa is the fallback MuJoCo names).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - exercised only without mujoco
    raise ImportError('rpdhmm.robot.sim needs MuJoCo, which is not installed: '
                      'pip install "rpdhmm[sim]"') from exc

from .. import robots as _robots
from . import _checks as check
from .world import GRIPPER_LENGTH, World, gripper_boxes

__all__ = ["SimWorld", "keyframe_strip", "video_format", "write_video"]

_COLOURS = {
    "trajector": (0.20, 0.45, 0.85, 1.0),
    "landmark": (0.85, 0.30, 0.20, 1.0),
    "object": (0.55, 0.55, 0.55, 1.0),
    "support": (0.62, 0.48, 0.32, 1.0),
    "table": (0.70, 0.56, 0.40, 1.0),
    "board": (0.93, 0.91, 0.86, 1.0),
    "gripper": (0.25, 0.25, 0.28, 1.0),
}


class SimWorld:
    """A :class:`~rpdhmm.robot.world.World` in MuJoCo: the PA-10 of the
    shipped URDF, its gripper holding the trajector, the world's boxes.

    ``width`` x ``height`` is the rendered image size in pixels.
    """

    def __init__(self, world: World, *, tool_offset: float = GRIPPER_LENGTH,
                 width: int = 480, height: int = 360) -> None:
        if not isinstance(world, World):
            check.reject("robot.SimWorld", "world", "a World from build_world",
                         check.describe(world), TypeError)
        self.world = world
        self.tool_offset = check.nonnegative(tool_offset, "robot.SimWorld", "tool_offset")
        spec = mujoco.MjSpec.from_string(_robots.urdf_text(_robots.PA10_URDF))
        # kinematic playback: the masses only have to be valid, not right
        spec.compiler.boundmass = 1e-3
        spec.compiler.boundinertia = 1e-6
        spec.visual.global_.offwidth = max(width, 640)
        spec.visual.global_.offheight = max(height, 480)
        flange = spec.body("link7")
        for name, c, h in gripper_boxes(world.carried_half, self.tool_offset):
            flange.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=h, pos=c,
                            rgba=_COLOURS["gripper"])
        flange.add_geom(name="carried", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=world.carried_half, pos=[0.0, 0.0, self.tool_offset],
                        rgba=_COLOURS["trajector"])
        wb = spec.worldbody
        for b in world.boxes:
            role = b.kind
            if b.kind == "object" and b.owner == world.landmark:
                role = "landmark"
            wb.add_geom(name=b.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=b.half, pos=b.centre,
                        rgba=_COLOURS[role])
        # scenery (contype 2: never in contact with the arm or the boxes, and
        # not dropped as purely visual by the URDF compiler's discardvisual)
        floor = float(min(b.centre[2] - b.half[2] for b in world.boxes)) - 0.7
        for name, pos, size in (("floor", [0.3, 0.0, floor - 0.01], [2.5, 2.5, 0.01]),
                                ("wall", [2.0, 0.0, floor + 1.5], [0.01, 2.5, 1.5])):
            wb.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos,
                        rgba=(0.86, 0.88, 0.91, 1.0) if name == "floor" else
                        (0.80, 0.84, 0.90, 1.0), contype=2, conaffinity=2)
        wb.add_geom(name="pedestal", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.12, 0.35],
                    pos=[0.0, 0.0, -0.35], rgba=(0.45, 0.47, 0.50, 1.0), contype=2,
                    conaffinity=2)
        table = world.box("table")
        for sx in (-1, 1):
            for sy in (-1, 1):
                leg = table.centre + np.array([sx * (table.half[0] - 0.03),
                                               sy * (table.half[1] - 0.03), 0.0])
                top = float(table.centre[2] - table.half[2])
                wb.add_geom(name=f"table leg {sx} {sy}", type=mujoco.mjtGeom.mjGEOM_BOX,
                            size=[0.02, 0.02, 0.5 * (top - floor)],
                            pos=[leg[0], leg[1], 0.5 * (top + floor)], rgba=_COLOURS["table"],
                            contype=2, conaffinity=2)
        spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
        spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
        wb.add_light(pos=[0.2, -0.9, 1.8], dir=[0.2, 0.45, -1.0], diffuse=[0.55, 0.55, 0.55])
        wb.add_light(pos=[-0.5, 0.5, 1.6], dir=[0.5, -0.2, -1.0], diffuse=[0.3, 0.3, 0.3])
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.width, self.height = int(width), int(height)
        self._renderer = None
        self._flange = self.model.body("link7").id
        centre = np.mean([b.centre for b in world.objects], axis=0) if world.objects else \
            np.array([0.6, 0.0, 0.23])
        self.camera = mujoco.MjvCamera()
        # over the robot's right shoulder, in front of the image plane: the
        # plane's objects face it, and the arm reaches in from its side
        self.camera.lookat[:] = [0.6, float(centre[1]) * 0.5, 0.22]
        self.camera.distance = 0.95
        self.camera.azimuth = 40.0
        self.camera.elevation = -30.0

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    def set(self, q: Any) -> None:
        """Put the arm in posture ``q`` (forward kinematics only)."""
        q = check.vector(q, "robot.SimWorld.set", "q", self.nq)
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)

    def flange_pose(self, q: Any) -> np.ndarray:
        """4x4 pose of the flange (``tool0`` of the URDF) by MuJoCo's kinematics."""
        self.set(q)
        m = np.eye(4)
        m[:3, :3] = self.data.xmat[self._flange].reshape(3, 3)
        m[:3, 3] = self.data.xpos[self._flange]
        return m

    def contacts(self, q: Any) -> list[tuple[str, str, float]]:
        """MuJoCo's contacts in posture ``q``: (geom, geom, distance [m]) for
        every pair of the moving parts and the world boxes that touch."""
        self.set(q)
        mujoco.mj_collision(self.model, self.data)
        out = []
        for c in self.data.contact[: self.data.ncon]:
            a, b = self.model.geom(c.geom1).name, self.model.geom(c.geom2).name
            out.append((a, b, float(c.dist)))
        return out

    def render(self, q: Any) -> np.ndarray:
        """An RGB image (height, width, 3) of posture ``q``."""
        self.set(q)
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def _posture_at(traj: Any, t: float) -> np.ndarray:
    """The joint posture at time ``t`` of the executed trajectory (linear
    between its samples, as the joint path it is)."""
    times = np.asarray(traj.times, dtype=float)
    q = np.asarray(traj.q, dtype=float)
    return np.array([np.interp(t, times, q[:, j]) for j in range(q.shape[1])])


def keyframe_strip(sim: SimWorld, traj: Any, path: str | Path, *, frames: int = 6,
                   title: str = "") -> int:
    """A strip of ``frames`` keyframes of the executed motion, evenly spaced
    in time (like the paper's Fig. 10), written as PNG; returns the number of
    frames rendered."""
    from .. import plotting

    n = int(check.positive(frames, "robot.keyframe_strip", "frames", integer=True))
    t_end = float(traj.times[-1])
    times = np.linspace(0.0, t_end, n)
    images = [sim.render(_posture_at(traj, t)) for t in times]
    fig = plotting._figure(figsize=(2.3 * n, 2.3 * sim.height / sim.width + 0.5),
                           layout="constrained")
    axes = fig.subplots(1, n)
    for ax, img, t in zip(np.atleast_1d(axes), images, times):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(f"t = {t:.2f} s", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    plotting.save(fig, path)
    return n


def video_format() -> str:
    """``"mp4"`` when imageio and its ffmpeg are installed, else ``"gif"``
    (Pillow, which matplotlib needs anyway)."""
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
        import imageio.v2  # noqa: F401
    except Exception:
        return "gif"
    return "mp4"


def write_video(clips: Sequence[tuple[SimWorld, Any, str]], path: str | Path, *,
                fps: float = 30.0, hold: float = 0.5) -> tuple[Path, int]:
    """Render every clip ``(sim, traj, label)`` at its executed timing, one
    after the other with ``hold`` seconds on each last frame, into a video:
    MP4 (H.264) when :func:`video_format` says so, else a GIF (the suffix of
    ``path`` is set to match). Returns the path written and its frame count."""
    fps = check.positive(fps, "robot.write_video", "fps")
    fmt = video_format()
    path = Path(path).with_suffix("." + fmt)
    images = []
    for sim, traj, _label in clips:
        t_end = float(traj.times[-1])
        times = np.arange(0.0, t_end + 1e-9, 1.0 / fps)
        images += [sim.render(_posture_at(traj, t)) for t in times]
        images += [images[-1]] * round(hold * fps)
    from .._io import atomic_write

    if fmt == "mp4":
        import imageio.v2 as imageio

        tmp = path.with_name(path.name + ".part.mp4")
        with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7,
                                macro_block_size=8, ffmpeg_log_level="error") as w:
            for img in images:
                w.append_data(img)
        os.replace(tmp, path)
    else:
        from PIL import Image

        frames = [Image.fromarray(img) for img in images[::2]]
        with atomic_write(path) as fh:
            frames[0].save(fh, format="GIF", save_all=True, append_images=frames[1:],
                           duration=round(2000 / fps), loop=0)
    return path, len(images)
