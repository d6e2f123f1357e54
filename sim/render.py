"""Offscreen RGB-D rendering of a named MuJoCo camera (the simulated iPhone)."""

from __future__ import annotations

import os
from collections.abc import Callable

import cv2
import mujoco
import numpy as np

from hardware import pinhole_intrinsics
from stick_data import pose
from stick_data.image import to_portrait_intrinsics, to_portrait_plane

# A MuJoCo camera renders an upright image in its own frame (x right, y up, looking along -z): for the phone
# in landscape that is the landscape-file frame N, which sits at S @ Rz(90) on the camera link S.
RENDER_IN_CAMERA_LINK = pose.file_frame_in_camera_link("landscape")


class RenderingUnavailable(RuntimeError):
    """No offscreen OpenGL context could be created."""


class RGBDCamera:
    """RGB at ``rgb_size`` and depth (metres, along the optical axis) at ``depth_size``, both from
    the same camera and field of view. Depth is rendered at the RGB aspect ratio and resampled
    to ``depth_size`` (nearest), as the phone's LiDAR map covers the whole colour frame."""

    def __init__(self, model: mujoco.MjModel, camera: str, rgb_size: tuple[int, int] = (640, 480),
                 depth_size: tuple[int, int] = (256, 192), shadows: bool = True):  # fmt: skip
        self.camera = camera
        self.rgb_size, self.depth_size = rgb_size, depth_size
        w, h = rgb_size
        dh = depth_size[1]
        self._depth_render = (max(1, round(dh * w / h)), dh)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, w, self._depth_render[0])
        model.vis.global_.offheight = max(model.vis.global_.offheight, h, dh)
        try:
            self._rgb = mujoco.Renderer(model, height=h, width=w)
            self._depth = mujoco.Renderer(model, height=dh, width=self._depth_render[0])
        except Exception as e:
            backend = os.environ.get("MUJOCO_GL", "?")
            raise RenderingUnavailable(
                f"cannot create an offscreen OpenGL context with MUJOCO_GL={backend} ({e}). MuJoCo reads "
                "MUJOCO_GL when it is first imported: import `sim` before `mujoco`, or set MUJOCO_GL=egl. "
                "Install EGL (apt-get install libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6 and set "
                "MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa); `make setup` installs them."
            ) from None
        self._depth.enable_depth_rendering()
        self.shadows = shadows  # shadows cost ~3x render time on the software renderer
        # What stands between the renderer and the phone's output, in order: ``(rgb, depth) -> (rgb, depth)``
        # (exposure, compression and depth faults of ``sim.conditions``); none in the nominal scene.
        self.filters: list[Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]] = []

    def render(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """``(rgb uint8 (h, w, 3), depth float32 (dh, dw))``."""
        self._rgb.update_scene(data, camera=self.camera)
        self._rgb.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        rgb = self._rgb.render().copy()
        self._depth.update_scene(data, camera=self.camera)
        depth = self._depth.render().astype(np.float32)
        if self._depth_render != self.depth_size:
            depth = cv2.resize(depth, self.depth_size, interpolation=cv2.INTER_NEAREST)
        for f in self.filters:
            rgb, depth = f(rgb, depth)
        return rgb, depth

    def close(self) -> None:
        self._rgb.close()
        self._depth.close()

    def __enter__(self) -> RGBDCamera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def intrinsics(model: mujoco.MjModel, camera: str, width: int, height: int) -> np.ndarray:
    """Pinhole K (pixels) of a MuJoCo camera rendered at ``width`` x ``height`` (square pixels,
    vertical field of view ``fovy``), the K written into recordings."""
    return pinhole_intrinsics(width, height, float(model.cam_fovy[model.camera(camera).id]))


def camera_to_world(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> np.ndarray:
    """4x4 pose of a MuJoCo camera's own frame (looking along -z, y up in its image)."""
    cid = model.camera(camera).id
    t = np.eye(4)
    t[:3, :3] = data.cam_xmat[cid].reshape(3, 3)
    t[:3, 3] = data.cam_xpos[cid]
    return t


def camera_link_to_world(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> np.ndarray:
    """4x4 pose of the camera link S of a phone camera placed at ``RENDER_IN_CAMERA_LINK`` on it."""
    return camera_to_world(model, data, camera) @ pose.invert_transform(RENDER_IN_CAMERA_LINK)


def portrait_stream_frame(rgb: np.ndarray, depth: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, ...]:
    """An upright landscape render as Record3D's USB stream sends it: portrait (its frame is the camera link
    S: the image turned 90 degrees counter-clockwise), with K turned alike. The robot's camera code turns it
    back clockwise."""
    return to_portrait_plane(rgb), to_portrait_plane(depth), to_portrait_intrinsics(k, rgb.shape[1])
