"""The D405's view in the MuJoCo world: one OpenGL pass gives colour and depth (MuJoCo's
renderer, headless through EGL), a second, flat pass the geom under each pixel (for the
depth sensor's dropout on metal and dark surfaces), and the D405's errors on top (depth noise
growing with z², the episode's scale bias, dropout, quantisation to the scene's depth units).
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from .mujoco_scene import SceneModel, use_egl

__all__ = ["DepthSensor", "WristRenderer", "use_egl"]


class WristRenderer:
    """Renders the scene model's `d405` camera for a `MjData`."""

    def __init__(self, scene: SceneModel, *, show_robot: bool = True) -> None:
        """`show_robot=False` renders the scene alone (the detector's training views: a
        detector trained on internet images never saw this gripper either)."""
        use_egl()
        import mujoco  # noqa: PLC0415

        self._mujoco = mujoco
        model = scene.model
        cam = scene.description["camera"]
        self.width, self.height = int(cam["width"]), int(cam["height"])
        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._option = mujoco.MjvOption()
        # Visual geoms (group 1, the robot's meshes) and the scene (group 0); never the
        # collision boxes (group 3).
        self._option.geomgroup[:] = 0
        self._option.geomgroup[0] = 1
        self._option.geomgroup[1] = int(show_robot)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = scene.camera
        self._perturb = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._model = model
        extent = model.stat.extent
        self._near = model.vis.map.znear * extent
        self._far = model.vis.map.zfar * extent
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._zbuffer = np.empty((self.height, self.width), dtype=np.float32)
        self._half_rect = mujoco.MjrRect(0, 0, self.width // 2, self.height // 2)
        self._ids = np.empty((self.height // 2, self.width // 2, 3), dtype=np.uint8)

    def _update(self, data: Any, segment: bool) -> None:
        mujoco = self._mujoco
        self._gl.make_current()
        mujoco.mjv_updateScene(self._model, data, self._option, self._perturb, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segment
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False

    def render(self, data: Any) -> tuple[np.ndarray, np.ndarray]:
        """Colour (H×W×3 uint8, row 0 at the top) and z-depth in metres (0 where nothing is)."""
        mujoco = self._mujoco
        self._update(data, segment=False)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        mujoco.mjr_readPixels(self._rgb, self._zbuffer, self._rect, self._context)
        z = self._zbuffer.astype(np.float64)
        depth = self._near / (1.0 - z * (1.0 - self._near / self._far))
        depth[z >= 1.0] = 0.0
        return np.flipud(self._rgb), np.flipud(depth.astype(np.float32))

    def geoms(self, data: Any) -> np.ndarray:
        """The geom id under each pixel at half the camera's resolution (H/2×W/2 int32, -1
        where nothing is): a flat pass a quarter the size of the colour one, enough for where
        the depth drops out."""
        mujoco = self._mujoco
        self._update(data, segment=True)
        mujoco.mjr_render(self._half_rect, self._scene, self._context)
        mujoco.mjr_readPixels(self._ids, None, self._half_rect, self._context)
        ids = self._ids.astype(np.int32)
        segid = ids[..., 0] + ids[..., 1] * 256 + ids[..., 2] * 65536 - 1
        # The scene's segid indexes its geoms; -1 is the background.
        geom = np.full(segid.shape, -1, dtype=np.int32)
        valid = (segid >= 0) & (segid < self._scene.ngeom)
        objtype = np.array([g.objtype for g in self._scene.geoms[:self._scene.ngeom]])
        objid = np.array([g.objid for g in self._scene.geoms[:self._scene.ngeom]])
        is_geom = objtype == int(mujoco.mjtObj.mjOBJ_GEOM)
        lookup = np.where(is_geom, objid, -1)
        geom[valid] = lookup[segid[valid]]
        return np.flipud(geom)

    def close(self) -> None:
        self._context.free()
        self._gl.free()


class NoiseBank:
    """A few frames of random numbers drawn once, each frame's taken at a random shift: the
    sensor's noise stays random from frame to frame at a fraction of the cost of drawing a
    million numbers per frame."""

    FRAMES = 4

    def __init__(self, rng: np.random.Generator, shape: tuple[int, ...], normal: bool) -> None:
        self._rng = rng
        size = (self.FRAMES, *shape)
        self._bank = (rng.standard_normal(size, dtype=np.float32) if normal
                      else rng.random(size, dtype=np.float32))

    def next(self) -> np.ndarray:
        k = int(self._rng.integers(self.FRAMES))
        shift = int(self._rng.integers(self._bank[k].size))
        return np.roll(self._bank[k].reshape(-1), shift).reshape(self._bank.shape[1:])


class DepthSensor:
    """The D405's errors, as the Rust world's renderer applies them (docs/simulation.md):
    per-pixel noise of sigma = base + quadratic · z², the episode's scale, the camera's random
    and edge dropout, more dropout on metal and on dark surfaces, the valid range, and
    quantisation to the scene file's depth units; RGB sensor noise."""

    def __init__(self, description: dict[str, Any], seed: int) -> None:
        cam = description["camera"]
        depth = description["imperfections"]["depth"]
        self.scale_m = float(cam["depth_scale_m"])
        self.min_m, self.max_m = float(cam["depth_min_m"]), float(cam["depth_max_m"])
        self.dropout = float(cam["depth_dropout"])
        self.edge_dropout = float(cam["edge_dropout"])
        self.rgb_noise = float(cam["rgb_noise"])
        self.noise_base = float(depth["noise_base_m"])
        self.noise_quadratic = float(depth["noise_quadratic"])
        self.scale = float(depth["scale"])
        self.metal_dropout = max(float(depth["metal_dropout"]), self.dropout)
        self.dark_dropout = max(float(depth["dark_dropout"]), self.dropout)
        rng = np.random.default_rng(seed)
        h, w = int(cam["height"]), int(cam["width"])
        self._depth_noise = NoiseBank(rng, (h, w), normal=True)
        self._uniform = NoiseBank(rng, (h, w), normal=False)
        self._rgb_noise = NoiseBank(rng, (h, w, 3), normal=True)

    def apply(self, rgb: np.ndarray, depth: np.ndarray,
              metal: Optional[np.ndarray], dark: Optional[np.ndarray]
              ) -> tuple[np.ndarray, np.ndarray]:
        """The frame as the camera reports it: RGB with sensor noise, depth in units."""
        f32 = np.float32
        z = depth
        sigma = f32(self.noise_base) + f32(self.noise_quadratic) * z * z
        noisy = z * f32(self.scale) + self._depth_noise.next() * sigma
        p = np.full(z.shape, self.dropout, dtype=f32)
        if metal is not None:
            p[metal] = self.metal_dropout
        if dark is not None:
            p[dark] = np.maximum(p[dark], f32(self.dark_dropout))
        u = self._uniform.next()
        lost = u < p
        # A depth discontinuity (over 2 cm to a neighbour) loses the pixel now and then, as
        # stereo matching does at object edges (the uniform draw reused, shifted by a row).
        edge = np.zeros(z.shape, dtype=bool)
        edge[:, 1:] = np.abs(z[:, 1:] - z[:, :-1]) > 0.02
        edge[1:, :] |= np.abs(z[1:, :] - z[:-1, :]) > 0.02
        lost |= edge & (np.roll(u, 1, axis=0) < f32(self.edge_dropout))
        lost |= (z < self.min_m) | (z > self.max_m)
        units = noisy * f32(1.0 / self.scale_m) + f32(0.5)
        depth_units = np.clip(units, 0, 65535).astype(np.uint16)
        depth_units[lost] = 0
        if self.rgb_noise > 0:
            noise = self._rgb_noise.next() * f32(self.rgb_noise) + f32(0.5)
            rgb = np.clip(rgb + noise, 0, 255).astype(np.uint8)
        return rgb, depth_units
