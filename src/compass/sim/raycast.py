"""The ray engine: one call from batched rays to hits, behind a small backend interface.

All scene instances of a simulator live in one ``World`` (offset from each other), so every
env's camera rays go through the engine in a single ``cast`` call. The Embree backend
(``embreex``) splits the rays into chunks and runs them on a thread pool; Embree releases
the GIL, so the chunks run in parallel on all cores. A GPU backend (e.g. NVIDIA Warp) only
has to implement ``RayEngine.cast`` and register itself in ``RAY_BACKENDS``.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from compass.config import ConfigError
from compass.sim.scenes import Scene
from compass.threads import pool_threads

TRIANGLES_PER_BOX = 12

_CORNERS = np.array(
    [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32
)
# Outward-facing triangles (counter-clockwise seen from outside) of a unit box.
_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2],  # -x
        [4, 6, 7], [4, 7, 5],  # +x
        [0, 4, 5], [0, 5, 1],  # -y
        [2, 3, 7], [2, 7, 6],  # +y
        [0, 2, 6], [0, 6, 4],  # -z
        [1, 5, 7], [1, 7, 3],  # +z
    ]
)  # fmt: skip


@dataclass(frozen=True)
class World:
    """Scene instances placed side by side, as one triangle soup with per-box tables."""

    triangles: np.ndarray
    """(T, 3, 3) float32 world-space triangles, 12 per box."""
    normals: np.ndarray
    """(T, 3) float32 unit outward normal per triangle."""
    box_class: np.ndarray
    """(B,) uint8 semantic class per box (all instances)."""
    box_color: np.ndarray
    """(B, 3) float32 colour per box."""
    box_instance: np.ndarray
    """(B,) int32 scene instance of each box."""
    offsets: np.ndarray
    """(P, 2) float32 world xy offset of each scene instance."""

    @property
    def num_instances(self) -> int:
        """Number of scene instances."""
        return int(self.offsets.shape[0])


def box_triangles(scene: Scene, offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(B * 12, 3, 3) triangles of the scene's boxes, shifted by ``offset``."""
    corners = _CORNERS[None] * scene.sizes[:, None, :]
    c, s = np.cos(scene.yaws)[:, None], np.sin(scene.yaws)[:, None]
    x, y = corners[..., 0], corners[..., 1]
    corners = np.stack([c * x - s * y, s * x + c * y, corners[..., 2]], axis=-1)
    corners = corners + scene.centers[:, None, :]
    corners[..., 0] += offset[0]
    corners[..., 1] += offset[1]
    return corners[:, _FACES].reshape(-1, 3, 3).astype(np.float32)


def build_world(scenes: list[Scene], spacing: float = 60.0) -> World:
    """Place scenes on a square grid ``spacing`` metres apart and merge their boxes."""
    cols = int(np.ceil(np.sqrt(len(scenes))))
    offsets = np.array(
        [((i % cols) * spacing, (i // cols) * spacing) for i in range(len(scenes))], np.float32
    )
    tris = np.concatenate([box_triangles(s, tuple(o)) for s, o in zip(scenes, offsets, strict=True)])
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    normals = np.cross(e1, e2)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
    return World(
        triangles=tris,
        normals=normals.astype(np.float32),
        box_class=np.concatenate([s.classes for s in scenes]),
        box_color=np.concatenate([s.colors for s in scenes]).astype(np.float32),
        box_instance=np.concatenate([np.full(s.num_boxes, i, np.int32) for i, s in enumerate(scenes)]),
        offsets=offsets,
    )


@dataclass
class RayHits:
    """Result of a cast. ``distance`` is the ray parameter t (``max_distance`` on a miss)."""

    distance: np.ndarray
    """(R,) float32."""
    triangle: np.ndarray
    """(R,) int32 triangle index, -1 on a miss."""

    @property
    def box(self) -> np.ndarray:
        """(R,) int32 box index, -1 on a miss."""
        return np.where(self.triangle >= 0, self.triangle // TRIANGLES_PER_BOX, -1)


class RayEngine(Protocol):
    """What a ray backend provides: all rays of all envs in one call."""

    def cast(self, origins: np.ndarray, directions: np.ndarray, max_distance: float) -> RayHits:
        """Closest hits of rays (R, 3) float32; t is in units of ``|direction|``."""
        ...

    def close(self) -> None:
        """Release threads or device memory."""
        ...


class EmbreeRayEngine:
    """Embree BVH over the world's triangles; rays are split across a thread pool."""

    def __init__(self, world: World, num_threads: int | None = None):
        from embreex import mesh_construction, rtcore_scene

        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = mesh_construction.TriangleMesh(self._scene, np.ascontiguousarray(world.triangles))
        self.num_threads = num_threads or min(pool_threads(), 8)
        self._pool = ThreadPoolExecutor(self.num_threads) if self.num_threads > 1 else None

    def _cast_chunk(self, origins: np.ndarray, directions: np.ndarray, max_distance: float) -> dict:
        dists = np.full(origins.shape[0], max_distance, dtype=np.float32)
        return self._scene.run(origins, directions, dists=dists, output=1)

    def cast(self, origins: np.ndarray, directions: np.ndarray, max_distance: float) -> RayHits:
        """Closest hits of rays (R, 3) float32; misses get ``max_distance`` and triangle -1."""
        origins = np.ascontiguousarray(origins, dtype=np.float32)
        directions = np.ascontiguousarray(directions, dtype=np.float32)
        n = origins.shape[0]
        if self._pool is None or n < 4096:
            out = self._cast_chunk(origins, directions, max_distance)
            return RayHits(out["tfar"], out["primID"])
        bounds = np.linspace(0, n, self.num_threads + 1).astype(int)
        parts = list(
            self._pool.map(
                lambda ab: self._cast_chunk(origins[ab[0] : ab[1]], directions[ab[0] : ab[1]], max_distance),
                zip(bounds[:-1], bounds[1:], strict=True),
            )
        )
        return RayHits(
            np.concatenate([p["tfar"] for p in parts]), np.concatenate([p["primID"] for p in parts])
        )

    def close(self) -> None:
        """Stop the thread pool."""
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None


RAY_BACKENDS: dict[str, Callable[..., RayEngine]] = {"embree": EmbreeRayEngine}
"""Ray engine constructors by name: ``(world, num_threads) -> RayEngine``."""


def make_ray_engine(world: World, backend: str = "embree", num_threads: int | None = None) -> RayEngine:
    """Build the named ray backend over ``world``."""
    if backend not in RAY_BACKENDS:
        raise ConfigError(f"unknown ray backend '{backend}' (available: {', '.join(RAY_BACKENDS)})")
    return RAY_BACKENDS[backend](world, num_threads=num_threads)
