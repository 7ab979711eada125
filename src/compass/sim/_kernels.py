"""Compiled (numba) per-pixel kernels for the camera: ray generation and shading.

These are the fast paths of ``compass.sim.camera``; the numpy functions there are the
reference implementations they are tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_FLOOR = 1
_FAR = 20.0
_NEAR = 0.1


@njit(parallel=True, fastmath=True, cache=True)
def world_rays_kernel(
    cam_rays: np.ndarray,
    position: np.ndarray,
    rot: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Fill origins/dirs (N*P, 3) from camera rays (P, 3), positions (N, 3), rotations (N, 3, 3)."""
    n = position.shape[0]
    p = cam_rays.shape[0]
    for k in prange(n * p):
        e = k // p
        j = k - e * p
        for a in range(3):
            origins[k, a] = position[e, a]
            dirs[k, a] = (
                rot[e, a, 0] * cam_rays[j, 0] + rot[e, a, 1] * cam_rays[j, 1] + rot[e, a, 2] * cam_rays[j, 2]
            )


@njit(parallel=True, fastmath=True, cache=True)
def shade_kernel(
    tri: np.ndarray,
    dist: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    pixels_per_env: int,
    tri_normal: np.ndarray,
    tri_class: np.ndarray,
    tri_color: np.ndarray,
    tri_uv_axes: np.ndarray,
    light_dir: np.ndarray,
    light: np.ndarray,
    ambient: np.ndarray,
    tint: np.ndarray,
    tex_freq: np.ndarray,
    tex_contrast: np.ndarray,
    tex_phase: np.ndarray,
    rgb: np.ndarray,
    depth: np.ndarray,
    label: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Per-ray shading; see ``camera.Shader.shade_reference`` for the same maths in numpy."""
    miss = tri_normal.shape[0] - 1
    two_pi = 2.0 * math.pi
    for k in prange(tri.shape[0]):
        e = k // pixels_per_env
        t = tri[k]
        sky = t < 0
        if sky:
            t = miss
        d = dist[k]
        dep = min(max(d, _NEAR), _FAR)
        depth[k] = dep
        c = tri_class[t]
        label[k] = c
        pa = origins[k, tri_uv_axes[t, 0]] + dirs[k, tri_uv_axes[t, 0]] * d
        pb = origins[k, tri_uv_axes[t, 1]] + dirs[k, tri_uv_axes[t, 1]] * d
        f = tex_freq[e, c] * two_pi
        pattern = math.sin(pa * f + tex_phase[e, c, 0]) * math.sin(pb * f + tex_phase[e, c, 1])
        if c == _FLOOR:
            pattern = 1.0 if pattern > 0 else (-1.0 if pattern < 0 else 0.0)
        texture = 1.0 + tex_contrast[e, c] * pattern
        lam = (
            tri_normal[t, 0] * light_dir[e, 0]
            + tri_normal[t, 1] * light_dir[e, 1]
            + tri_normal[t, 2] * light_dir[e, 2]
        )
        shade = 1.0 if sky else ambient[e] + light[e] * max(lam, 0.0)
        haze = (dep / _FAR) ** 2 * 0.35
        scale = texture * shade * (1.0 - haze)
        for a in range(3):
            v = tri_color[t, a] * tint[e, c, a] * scale + haze * 0.75
            v = min(max(v, 0.0), 1.0)
            rgb[k, a] = np.uint8(v * 255.0)
