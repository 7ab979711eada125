"""The camera: its rays in the world and RGB / depth / semantic images from ray hits.

The pinhole model itself (image size, field of view, camera-frame rays) is
``compass.sim.simcfg.CameraCfg``. Camera frame: x forward, y left, z up. Ray directions are built with a unit forward
component, so the ray parameter t returned by the engine *is* the depth along the optical
axis (z-depth), in metres. RGB is class colour x per-box colour x procedural texture x
Lambert shading under a per-episode randomised light, with a little distance haze.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from compass.sim import _kernels
from compass.sim.raycast import RayHits, World
from compass.sim.semantics import CLASS_COLORS, NUM_CLASSES, SemanticClass
from compass.sim.simcfg import FAR, NEAR, CameraCfg


@dataclass
class Appearance:
    """Per-env lighting and texture variation, drawn anew each episode."""

    light_dir: np.ndarray
    """(N, 3) unit vector towards the light."""
    light: np.ndarray
    """(N,) diffuse intensity."""
    ambient: np.ndarray
    """(N,) ambient intensity."""
    tint: np.ndarray
    """(N, C, 3) colour multiplier per class."""
    tex_freq: np.ndarray
    """(N, C) texture spatial frequency, cycles per metre."""
    tex_contrast: np.ndarray
    """(N, C) texture amplitude."""
    tex_phase: np.ndarray
    """(N, C, 2) texture phase."""

    @staticmethod
    def sample(rng: np.random.Generator, n: int) -> Appearance:
        """Random appearance for ``n`` envs."""
        el = rng.uniform(0.6, 1.3, n)
        az = rng.uniform(-np.pi, np.pi, n)
        light_dir = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
        return Appearance(
            light_dir=light_dir.astype(np.float32),
            light=rng.uniform(0.45, 0.8, n).astype(np.float32),
            ambient=rng.uniform(0.3, 0.5, n).astype(np.float32),
            tint=rng.uniform(0.9, 1.1, (n, NUM_CLASSES, 3)).astype(np.float32),
            tex_freq=rng.uniform(0.5, 2.5, (n, NUM_CLASSES)).astype(np.float32),
            tex_contrast=rng.uniform(0.03, 0.15, (n, NUM_CLASSES)).astype(np.float32),
            tex_phase=rng.uniform(0, 2 * np.pi, (n, NUM_CLASSES, 2)).astype(np.float32),
        )

    def subset(self, env_ids: np.ndarray) -> Appearance:
        """The rows ``env_ids`` as a new ``Appearance``."""
        return Appearance(**{k: getattr(self, k)[env_ids] for k in self.__dataclass_fields__})

    def assign(self, env_ids: np.ndarray, other: Appearance) -> None:
        """Overwrite the rows ``env_ids`` with ``other`` (same length as ``env_ids``)."""
        for name in self.__dataclass_fields__:
            getattr(self, name)[env_ids] = getattr(other, name)


def rotation_yaw_pitch(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """(N, 3, 3) camera-to-world rotations: pitch down by ``pitch`` about y, then yaw about z."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    r = np.zeros((yaw.shape[0], 3, 3), dtype=np.float32)
    # R = Rz(yaw) @ Ry(pitch) with positive pitch tilting the forward axis down
    r[:, 0, 0], r[:, 0, 1], r[:, 0, 2] = cy * cp, -sy, cy * sp
    r[:, 1, 0], r[:, 1, 1], r[:, 1, 2] = sy * cp, cy, sy * sp
    r[:, 2, 0], r[:, 2, 1], r[:, 2, 2] = -sp, 0.0, cp
    return r


def world_rays_reference(
    cam_rays: np.ndarray, position: np.ndarray, yaw: np.ndarray, pitch: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Origins and directions (N*H*W, 3) for cameras at ``position`` (N, 3) (numpy)."""
    rot = rotation_yaw_pitch(yaw, pitch)
    dirs = np.einsum("nij,pj->npi", rot, cam_rays, optimize=True).reshape(-1, 3)
    n, p = position.shape[0], cam_rays.shape[0]
    origins = np.broadcast_to(position[:, None, :].astype(np.float32), (n, p, 3)).reshape(-1, 3)
    return np.ascontiguousarray(origins), np.ascontiguousarray(dirs, dtype=np.float32)


def world_rays(
    cam_rays: np.ndarray, position: np.ndarray, yaw: np.ndarray, pitch: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Origins and directions (N*H*W, 3) for cameras at ``position`` (N, 3) (compiled)."""
    rot = rotation_yaw_pitch(yaw, pitch)
    r = position.shape[0] * cam_rays.shape[0]
    origins = np.empty((r, 3), dtype=np.float32)
    dirs = np.empty((r, 3), dtype=np.float32)
    _kernels.world_rays_kernel(
        np.ascontiguousarray(cam_rays, np.float32),
        np.ascontiguousarray(position, np.float32),
        rot,
        origins,
        dirs,
    )
    return origins, dirs


class Shader:
    """Turns ray hits into images, with lookup tables for one ``World``."""

    def __init__(self, world: World, cfg: CameraCfg):
        self.cfg = cfg
        sky = CLASS_COLORS[SemanticClass.OTHER]
        # one extra row at the end for "no hit"
        self.tri_normal = np.concatenate([world.normals, [[0.0, 0.0, -1.0]]]).astype(np.float32)
        tri_box = np.repeat(np.arange(world.box_class.shape[0]), 12)
        self.tri_class = np.concatenate([world.box_class[tri_box], [SemanticClass.OTHER]]).astype(np.uint8)
        self.tri_color = np.concatenate([world.box_color[tri_box], [sky]]).astype(np.float32)
        axis = np.argmax(np.abs(self.tri_normal), axis=1)
        self.tri_uv_axes = np.array([[1, 2], [0, 2], [0, 1]], dtype=np.int64)[axis]  # (T+1, 2)

    def shade(
        self,
        hits: RayHits,
        origins: np.ndarray,
        directions: np.ndarray,
        appearance: Appearance,
        pixels_per_env: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB uint8 (R, 3), depth float32 (R,), labels uint8 (R,); envs in ray order."""
        r = hits.triangle.shape[0]
        rgb = np.empty((r, 3), dtype=np.uint8)
        depth = np.empty(r, dtype=np.float32)
        label = np.empty(r, dtype=np.uint8)
        a = appearance
        _kernels.shade_kernel(
            hits.triangle, hits.distance, origins, directions, pixels_per_env,
            self.tri_normal, self.tri_class, self.tri_color, self.tri_uv_axes,
            a.light_dir, a.light, a.ambient, a.tint, a.tex_freq, a.tex_contrast, a.tex_phase,
            rgb, depth, label,
        )  # fmt: skip
        return rgb, depth, label

    def shade_reference(
        self,
        hits: RayHits,
        origins: np.ndarray,
        directions: np.ndarray,
        appearance: Appearance,
        env_index: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Numpy reference of ``shade``: ``env_index`` (R,) gives each ray's env."""
        tri = np.where(hits.triangle >= 0, hits.triangle, self.tri_normal.shape[0] - 1)
        depth = np.clip(hits.distance, NEAR, FAR)
        label = self.tri_class[tri]
        normal = self.tri_normal[tri]
        point = origins + directions * hits.distance[:, None]
        uv_axes = self.tri_uv_axes[tri]
        u = np.take_along_axis(point, uv_axes[:, :1], axis=1)[:, 0]
        v = np.take_along_axis(point, uv_axes[:, 1:], axis=1)[:, 0]
        key = env_index * NUM_CLASSES + label
        freq = appearance.tex_freq.reshape(-1)[key] * np.float32(2 * np.pi)
        phase = appearance.tex_phase.reshape(-1, 2)[key]
        pattern = np.sin(u * freq + phase[:, 0]) * np.sin(v * freq + phase[:, 1])
        floor = label == SemanticClass.FLOOR
        pattern[floor] = np.sign(pattern[floor])  # floor tiles
        texture = 1.0 + appearance.tex_contrast.reshape(-1)[key] * pattern
        lambert = np.maximum(np.einsum("ij,ij->i", normal, appearance.light_dir[env_index]), 0.0)
        shade = appearance.ambient[env_index] + appearance.light[env_index] * lambert
        shade[hits.triangle < 0] = 1.0  # sky: unlit
        haze = (depth * np.float32(1.0 / FAR)) ** 2 * np.float32(0.35)
        color = self.tri_color[tri] * appearance.tint.reshape(-1, 3)[key]
        color *= (texture * shade * (1.0 - haze))[:, None]
        color += (haze * np.float32(0.75))[:, None]
        rgb = (np.clip(color, 0.0, 1.0) * 255.0).astype(np.uint8)
        return rgb, depth.astype(np.float32), label
