"""Offscreen pictures of the exo-biped (CPU rendering through OSMesa)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from research.envs.mjcf import load_model

CAMERA_LOOKAT_M = (0.0, 0.0, 0.95)
CAMERA_DISTANCE_M = 3.6
CAMERA_AZIMUTH_DEG = 125.0
CAMERA_ELEVATION_DEG = -8.0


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

    def frame(self, i: int = 0) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of env ``i`` now."""
        mujoco.mj_setState(self.model, self.data, self.physics.state[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()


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
