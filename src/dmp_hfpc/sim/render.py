"""Offscreen pictures of the world (MuJoCo Renderer; MUJOCO_GL=egl, set by scripts/env.sh).

`render_png` writes one frame of a World in its current state; `render_frames`
collects frames while a caller steps the world, for an image sequence or GIF
(matplotlib's Pillow writer) in the reports.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from dmp_hfpc.sim.world import World

WIDTH, HEIGHT = 640, 480
CAMERAS = ("front", "side")


class FrameRenderer:
    """Holds one GL context; `frame()` renders the world's current state (H, W, 3) uint8."""

    def __init__(self, world: World, camera: str = "front", width: int = WIDTH, height: int = HEIGHT):
        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; known: {CAMERAS}")
        self.world, self.camera = world, camera
        try:
            self._renderer = mujoco.Renderer(world.model, height=height, width=width)
        except Exception as exc:    # no EGL/GL on this machine: say so instead of a GL traceback
            raise RuntimeError(f"offscreen rendering is unavailable ({exc}); install libegl1 libgl1 "
                               "and set MUJOCO_GL=egl (scripts/setup.sh does both)") from exc

    def frame(self) -> np.ndarray:
        self._renderer.update_scene(self.world.data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()


def save_png(image: np.ndarray, path: str | Path) -> Path:
    import matplotlib.image
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(path, image)
    return path


def render_png(world: World, path: str | Path, camera: str = "front", width: int = WIDTH,
               height: int = HEIGHT) -> Path:
    renderer = FrameRenderer(world, camera, width, height)
    try:
        return save_png(renderer.frame(), path)
    finally:
        renderer.close()


def save_gif(frames: list[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write frames (H, W, 3) uint8 as an animated GIF."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.axis("off")
    image = ax.imshow(frames[0])
    anim = FuncAnimation(fig, lambda k: [image.set_data(frames[k])], frames=len(frames))
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
