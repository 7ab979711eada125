"""Scene instances: a scene with one robot's maps, and the pool of them one simulator runs.

``prepare_instance`` turns a ``Scene`` into what the simulator needs for one embodiment: the
true occupancy grid, its connected free space, the cells a start or goal may use and the
building's map (what planners see). ``make_pool`` draws ``SimCfg.pool_size`` scenes from a
seed, prepares them, checks that each can hold a task, places them side by side in one
ray-cast world and stacks their grids for batched collision lookups.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import torch

from compass.config import ConfigError
from compass.sim.embodiments import Embodiment
from compass.sim.mapping import default_mismatch, planner_scene
from compass.sim.occupancy import (
    OccupancyMap,
    connected_components,
    occupancy_for,
    segment_blocked,
    traversable,
)
from compass.sim.raycast import World, build_world
from compass.sim.scenes import Scene, make_scene
from compass.sim.simcfg import SimCfg


@dataclass
class SceneInstance:
    """A scene with its embodiment-specific maps, precomputed for sampling and collision."""

    scene: Scene
    omap: OccupancyMap
    components: np.ndarray
    valid_cells: np.ndarray
    """(K,) flat indices of cells where a start or goal may be placed."""
    map: OccupancyMap
    """The building's map for this robot (what planners see): ``omap`` minus or with
    misplaced movable objects (``compass.sim.mapping``); ``omap`` itself when they agree."""
    unmapped: np.ndarray
    """(U,) ids of the movable objects that ``map`` misses or misplaces."""
    displaced: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int32))
    """The ids of ``unmapped`` that ``map`` draws elsewhere (the others it misses)."""

    @functools.cached_property
    def traversable(self) -> np.ndarray:
        """(H, W) bool: cells where the robot's centre may go (``components > 0``)."""
        return self.components > 0

    @functools.cached_property
    def valid_mask(self) -> np.ndarray:
        """(H * W,) bool over flat cell indices: ``valid_cells`` as a lookup table."""
        mask = np.zeros(self.omap.shape[0] * self.omap.shape[1], dtype=bool)
        mask[self.valid_cells] = True
        return mask

    def free_span(self) -> float:
        """Diagonal (m) of the box round the cells a start or goal may use (0: none)."""
        if self.valid_cells.size == 0:
            return 0.0
        rows, cols = np.divmod(self.valid_cells, self.omap.shape[1])
        return float(np.hypot(np.ptp(rows), np.ptp(cols)) * self.omap.resolution)

    def line_blocked(self, start: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the straight line start->goal leaves the robot's traversable cells."""
        return bool(segment_blocked(self.traversable, self.omap, start[None, :2], goal[None, :2])[0])

    def path_blocked(self, path: np.ndarray) -> bool:
        """Whether a polyline (K, 2) leaves the robot's traversable cells of the true world."""
        if len(path) < 2:
            return False
        return bool(segment_blocked(self.traversable, self.omap, path[:-1], path[1:]).any())


def prepare_instance(
    scene: Scene, embodiment: Embodiment, cfg: SimCfg, rng: np.random.Generator | None = None
) -> SceneInstance:
    """Occupancy, connectivity, valid start/goal cells and the planner map of ``scene``.

    ``rng`` draws the map's mismatch (which movable objects it misses); None: the true map.
    """
    omap = occupancy_for(scene, embodiment, cfg.occupancy_resolution)
    components = connected_components(traversable(omap, embodiment))
    need = max(cfg.clearance, embodiment.footprint.circumscribed_radius + 0.05)
    valid = (omap.sdf >= need) & (components > 0)
    mismatch = default_mismatch(scene) if cfg.map_mismatch is None else cfg.map_mismatch
    mapped, unmapped = planner_scene(
        scene, mismatch if rng is not None else 0.0, rng or np.random.default_rng()
    )
    pmap = occupancy_for(mapped, embodiment, cfg.occupancy_resolution) if unmapped.size else omap
    displaced = np.intersect1d(unmapped, mapped.object_ids).astype(np.int32)
    return SceneInstance(scene, omap, components, np.flatnonzero(valid), pmap, unmapped, displaced)


@dataclass
class ScenePool:
    """The scene instances drawn from one seed for one robot, their world and stacked grids.

    The grids are stacked (padded to the largest) for batched footprint lookups: collision
    and clearance of N robots, each in its own instance, in one indexing call.
    """

    seed: int
    instances: list[SceneInstance]
    world: World
    """All instances side by side (instance ``k`` at ``world.offsets[k]``)."""
    occupied: torch.Tensor
    """(K, H, W) bool: each instance's true occupancy for the robot, padded to the largest grid
    with True."""
    sdf: torch.Tensor | None
    """(K, H, W) float32: distance (m) to the nearest obstacle, padded with 0; None unless
    the ``proximity`` reward term is weighted."""
    origin: torch.Tensor
    """(K, 2) float32: scene-frame (x, y) of each grid's corner."""
    shape: torch.Tensor
    """(K, 2) long: (rows, cols) of each instance's own grid."""
    resolution: float
    """Cell size (m) of every grid."""
    footprint: torch.Tensor
    """(P, 2) float32: the robot's footprint sample points in its body frame."""

    def footprint_cells(
        self, pose: torch.Tensor, instance: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Stacked-grid (instance, row, col) of every footprint point (N, P) at ``pose`` (N, 3), and inside-grid.

        Rows and columns are clamped to the stacked grid, so a point off its own instance's
        grid still indexes a cell; ``inside`` says which points are on it.
        """
        pts = self.footprint
        c, s = torch.cos(pose[:, 2:3]), torch.sin(pose[:, 2:3])
        wx = pose[:, 0:1] + c * pts[:, 0] - s * pts[:, 1]
        wy = pose[:, 1:2] + s * pts[:, 0] + c * pts[:, 1]
        origin = self.origin[instance]
        col = torch.floor((wx - origin[:, 0:1]) / self.resolution).long()
        row = torch.floor((wy - origin[:, 1:2]) / self.resolution).long()
        shape = self.shape[instance]
        inside = (row >= 0) & (row < shape[:, 0:1]) & (col >= 0) & (col < shape[:, 1:2])
        inst = instance[:, None].expand_as(row)
        h, w = self.occupied.shape[1:]
        return inst, row.clamp(0, h - 1), col.clamp(0, w - 1), inside

    def blocked_points(
        self,
        pose: torch.Tensor,
        instance: torch.Tensor,
        grids: torch.Tensor | None = None,
        grid_rows: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N, P) which footprint sample points at ``pose`` (N, 3) lie on obstacles of their instance or off its grid.

        ``grids`` (M, H, W): occupancy grids instead of the true ones, one per row, or the
        grids ``grid_rows`` (N,) names for each row. ``collides`` asks whether any is; the
        collision check counts them.
        """
        inst, row, col, inside = self.footprint_cells(pose, instance)
        if grids is None:
            return self.occupied[inst, row, col] | ~inside
        rows = torch.arange(pose.shape[0]) if grid_rows is None else grid_rows
        return grids[rows[:, None].expand_as(row), row, col] | ~inside

    def collides(
        self,
        pose: torch.Tensor,
        instance: torch.Tensor,
        grids: torch.Tensor | None = None,
        grid_rows: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N,) whether the footprints overlap obstacles (the arguments of ``blocked_points``)."""
        return self.blocked_points(pose, instance, grids, grid_rows).any(dim=1)

    def clearance(self, pose: torch.Tensor, instance: torch.Tensor) -> torch.Tensor:
        """(N,) distance (m) from the footprint at ``pose`` to the nearest obstacle (0 off the grid)."""
        if self.sdf is None:
            raise RuntimeError("clearance needs SimCfg.reward_weights to include 'proximity'")
        inst, row, col, inside = self.footprint_cells(pose, instance)
        return torch.where(inside, self.sdf[inst, row, col], 0.0).amin(dim=1).clamp_min(0.0)


def make_pool(cfg: SimCfg, embodiment: Embodiment, seed: int) -> ScenePool:
    """Draw ``cfg.pool_size`` scenes of ``cfg.scene`` from ``seed`` and prepare them for ``embodiment``.

    Raises ``ConfigError`` when an instance has no room for a start or for a task
    ``cfg.goal_min_distance`` long.
    """
    rng = np.random.default_rng([seed, 7919])
    scenes = [make_scene(cfg.scene, rng) for _ in range(cfg.pool_size)]
    map_rng = np.random.default_rng([seed, 104729])
    instances = [prepare_instance(s, embodiment, cfg, map_rng) for s in scenes]
    for i, inst in enumerate(instances):
        if inst.valid_cells.size == 0:
            raise ConfigError(f"scene instance {i} of '{cfg.scene}' has no free space for {embodiment.name}")
        span = inst.free_span()
        if span < cfg.goal_min_distance:
            raise ConfigError(
                f"scene '{cfg.scene}' is too small for a {cfg.goal_min_distance:g}-"
                f"{cfg.goal_max_distance:g} m task for {embodiment.name}: its free space "
                f"({cfg.clearance:g} m from obstacles) spans {span:.1f} m"
            )
    h = max(i.omap.shape[0] for i in instances)
    w = max(i.omap.shape[1] for i in instances)
    occupied = torch.ones(len(instances), h, w, dtype=torch.bool)
    for k, inst in enumerate(instances):
        occupied[k, : inst.omap.shape[0], : inst.omap.shape[1]] = torch.from_numpy(inst.omap.occupied)
    sdf: torch.Tensor | None = None
    if "proximity" in cfg.reward_weights:
        sdf = torch.zeros(len(instances), h, w)
        for k, inst in enumerate(instances):
            sdf[k, : inst.omap.shape[0], : inst.omap.shape[1]] = torch.from_numpy(inst.omap.sdf)
    return ScenePool(
        seed=seed,
        instances=instances,
        world=build_world(scenes),
        occupied=occupied,
        sdf=sdf,
        origin=torch.tensor([i.omap.origin for i in instances], dtype=torch.float32),
        shape=torch.tensor([i.omap.shape for i in instances]),
        resolution=cfg.occupancy_resolution,
        footprint=torch.from_numpy(embodiment.footprint.sample_points(cfg.occupancy_resolution)),
    )
