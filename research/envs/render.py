"""Offscreen pictures of the exo-biped (CPU rendering through OSMesa)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from research.envs.mjcf import load_model

CAMERA_LOOKAT_M = (0.0, 0.0, 0.95)
CAMERA_DISTANCE_M = 3.6
CAMERA_AZIMUTH_DEG = 125.0
CAMERA_ELEVATION_DEG = -8.0

PUSH_ARROW_M_PER_N = 1.0 / 500.0
"""Length of the push arrow per newton of force (m/N): 1 m per 500 N (a 300 N push is 0.6 m)."""
PUSH_ARROW_RGBA = (1.0, 0.05, 0.05, 1.0)
"""The push arrow's colour: saturated red, which nothing else in the scene is."""
WALKED_WINDOW_S = 1.0
"""The walked speed on a frame is the mean of the torso's forward velocity over this window (s)."""


@dataclass
class FrameOverlay:
    """What a video frame shows besides the body (``TrackingRenderer.frame``).

    ``push_force_world``: the (3,) world-frame force (N) acting on the torso now, drawn as an
    arrow pointing at the torso from the side the push comes from, ``PUSH_ARROW_M_PER_N`` long
    per newton, and written as "push 300 N"; None or zero: no arrow. ``last_push``: (magnitude
    N, start s) of a push that ended lately, written once it is over; ``walked_mps`` None:
    not yet known.
    """

    time_s: float
    command_mps: float
    walked_mps: float | None = None
    push_force_world: np.ndarray | None = None
    last_push: tuple[float, float] | None = None
    walked_label: str = "torso, 1 s mean"

    def lines(self) -> list[tuple[str, bool]]:
        """The text of the frame, a line each: (text, True for a push acting now)."""
        walked = "--" if self.walked_mps is None else f"{self.walked_mps:.2f}"
        out = [(f"t {self.time_s:5.2f} s", False), (f"command {self.command_mps:.2f} m/s", False),
               (f"walked {walked} m/s ({self.walked_label})", False)]
        force = _push_magnitude(self.push_force_world)
        if force > 0:
            out.append((f"push {force:.0f} N", True))
        elif self.last_push is not None:
            out.append((f"last push {self.last_push[0]:.0f} N at {self.last_push[1]:.2f} s", False))
        return out


def _push_magnitude(force) -> float:
    return 0.0 if force is None else float(np.linalg.norm(np.asarray(force, dtype=np.float64)[:2]))


class WalkOverlay:
    """The ``FrameOverlay`` of env ``i`` of an ``ExoBipedEnv`` now, one call per video frame:
    time since the env's reset, its commanded speed (``env.target_speed``), the mean of the
    torso's horizontal velocity along its heading over the last ``WALKED_WINDOW_S`` of the
    calls, the push acting now (``env.perturbations``), and the last push for ``recent_s``
    after it ended."""

    def __init__(self, env, i: int = 0, recent_s: float = 2.0):
        self.env, self.i, self.recent_s = env, i, recent_s
        self.samples: list[tuple[float, float]] = []  # (time s, forward velocity m/s)

    def __call__(self) -> FrameOverlay:
        from research.envs.exo_env import yaw

        env, i = self.env, self.i
        ph, pert = env.physics, env.perturbations
        t = float(ph.time[i])
        heading = yaw(ph.qpos[:, 3:7])
        if self.samples and t < self.samples[-1][0]:
            self.samples = []  # the env was reset
        vx, vy = ph.qvel[i, :2]
        self.samples.append((t, float(np.cos(heading[i]) * vx + np.sin(heading[i]) * vy)))
        self.samples = [s for s in self.samples if s[0] > t - WALKED_WINDOW_S - 1e-9]
        walked = float(np.mean([v for _, v in self.samples]))
        force = pert.force(ph.time, heading)[i]
        ended = (pert.magnitude[i] > 0) & (pert.start[i] + pert.duration[i] <= t + 1e-9) \
            & (pert.start[i] + pert.duration[i] > t - self.recent_s)
        last = None
        if ended.any():
            k = np.nonzero(ended)[0][np.argmax(pert.start[i][ended])]
            last = (float(pert.magnitude[i, k]), float(pert.start[i, k]))
        return FrameOverlay(time_s=t, command_mps=float(env.target_speed[i]), walked_mps=walked,
                            push_force_world=force if np.any(force) else None, last_push=last)


class TrackingRenderer:
    """Offscreen frames of one env of a batched ``physics`` (``physics.Physics``), the camera
    tracking the torso: the one renderer of videos and of ``gym_env``'s ``render()``."""

    def __init__(self, physics, width: int = 640, height: int = 400, distance_m: float = 3.5,
                 elevation_deg: float = -12.0, azimuth_deg: float = 110.0):
        self.physics = physics
        self.model = physics.models[0]
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid, self.camera.distance = 1, distance_m
        self.camera.elevation, self.camera.azimuth = elevation_deg, azimuth_deg

    def frame(self, i: int = 0, overlay: FrameOverlay | None = None) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of env ``i`` now; with ``overlay``, the push arrow
        at the torso and the text in the top-left corner."""
        mujoco.mj_setState(self.model, self.data, self.physics.state[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        if overlay is not None and _push_magnitude(overlay.push_force_world) > 0:
            self._add_push_arrow(np.asarray(overlay.push_force_world, dtype=np.float64))
        image = self.renderer.render().copy()
        return image if overlay is None else draw_text(image, overlay.lines())

    def _add_push_arrow(self, force: np.ndarray) -> None:
        """A 3D arrow along the force's horizontal part, its tip just outside the torso on the
        side the push comes from (drawn in the scene, so the camera sees it in perspective)."""
        scene = self.renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return
        f = np.array([force[0], force[1], 0.0])
        magnitude = float(np.linalg.norm(f))
        unit = f / magnitude
        body = self.physics.torso_id
        centre = self.data.xipos[body]
        half = self.model.geom_size[self.model.body_geomadr[body]]
        tip = centre - unit * (float(np.hypot(half[0], half[1])) + 0.03)  # clear of the torso box
        tail = tip - unit * magnitude * PUSH_ARROW_M_PER_N
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.array(PUSH_ARROW_RGBA, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.05, tail, tip)
        geom.size[2] *= 2.0  # the GL renderer draws an arrow over half its size[2] (measured, MuJoCo 3.11)
        geom.emission = 0.5
        scene.ngeom += 1

    def close(self) -> None:
        self.renderer.close()


def draw_text(image: np.ndarray, lines: list[tuple[str, bool]]) -> np.ndarray:
    """``image`` with ``lines`` (text, highlighted) in its top-left corner: white on a darkened
    box, a highlighted line (a push acting now) red; the font scales with the image height."""
    from PIL import Image, ImageDraw, ImageFont

    h = image.shape[0]
    size = max(10, int(round(h / 22)))
    font = ImageFont.load_default(size=size)
    pad, gap = size // 2, size // 4
    widths = [font.getbbox(text)[2] for text, _ in lines]
    box_w = min(image.shape[1], max(widths) + 2 * pad)
    box_h = min(h, len(lines) * (size + gap) + 2 * pad - gap)
    out = image.copy()
    out[:box_h, :box_w] = (out[:box_h, :box_w] * 0.35).astype(np.uint8)
    pic = Image.fromarray(out)
    draw = ImageDraw.Draw(pic)
    for k, (text, hot) in enumerate(lines):
        draw.text((pad, pad + k * (size + gap)), text, font=font, fill=(255, 70, 70) if hot else (255, 255, 255))
    return np.asarray(pic)


def render_standing(height_m: float, width: int = 480, height: int = 720) -> np.ndarray:
    """RGB image (height, width, 3) uint8 of the model standing with every joint at zero.

    The camera is the same for every stature, so pictures of different statures compare.
    """
    model = load_model(height_m)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = CAMERA_LOOKAT_M
    camera.distance = CAMERA_DISTANCE_M
    camera.azimuth = CAMERA_AZIMUTH_DEG
    camera.elevation = CAMERA_ELEVATION_DEG
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=camera)
        return renderer.render().copy()


def save_statures_figure(path: str | Path, heights_m=(1.4, 1.8, 2.2)) -> Path:
    """The paper's Figure 1, for several statures side by side, with masses in the captions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from research.envs.body import body_spec

    path = Path(path)
    fig, axes = plt.subplots(1, len(heights_m), figsize=(3.2 * len(heights_m), 4.9))
    for ax, h in zip(np.atleast_1d(axes), heights_m):
        spec = body_spec(h)
        ax.imshow(render_standing(h))
        ax.set_title(
            f"{h:.1f} m: {spec.total_mass_kg:.1f} kg\n"
            f"human {spec.human_mass_kg:.1f} kg + device {spec.device_mass_kg:.0f} kg",
            fontsize=10,
        )
        ax.axis("off")
    fig.suptitle("Exo-biped at three statures (12 joint DOF; exoskeleton links grey, backpack blue)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
