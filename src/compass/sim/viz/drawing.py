"""Drawing: the top-down map of one env, its background and legend, and the diagnostic view.

Everything draws on matplotlib's Agg canvas (no screen, no pyplot state). The top-down map
shows one env's scene instance as its embodiment sees it: obstacles in its height span,
the band where its centre may not go (closer than the inscribed radius), the footprint at
its pose, a heading arrow, the camera's field of view, the route and the goal.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon

from compass.sim.embodiments import Footprint
from compass.sim.env import NavVecEnv
from compass.sim.instances import SceneInstance
from compass.sim.occupancy import traversable
from compass.sim.semantics import PALETTE, SemanticClass
from compass.sim.simcfg import FAR, NEAR
from compass.sim.viz.scripted import Obs

_FREE, _MARGIN, _OCCUPIED = (247, 247, 245), (208, 214, 226), (62, 62, 70)
_UNMAPPED, _PHANTOM = (232, 120, 20), (196, 170, 230)
"""Obstacles the building's map misses, and map obstacles that are not there."""
_ROBOT, _GOAL, _FOV = "tab:blue", "tab:red", (1.0, 0.75, 0.1)


def footprint_outline(footprint: Footprint, points: int = 48) -> np.ndarray:
    """(P, 2) closed outline of the footprint in the body frame (x forward, y left)."""
    if footprint.shape == "circle":
        a = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
        return footprint.radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    hx, hy = 0.5 * footprint.length, 0.5 * footprint.width
    return np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])


def _arrow_outline(start: float, length: float, width: float) -> np.ndarray:
    """(7, 2) arrow along the body x axis from ``start`` to ``start + length``."""
    head, w = 0.4 * length, 0.5 * width
    x0, x1, x2 = start, start + length - head, start + length
    return np.array([[x0, -w], [x1, -w], [x1, -2.5 * w], [x2, 0], [x1, 2.5 * w], [x1, w], [x0, w]])


def _fov_outline(apex: float, hfov_deg: float, reach: float) -> np.ndarray:
    """Field-of-view wedge in the body frame: camera position, then an arc ``reach`` away."""
    a = np.linspace(-0.5, 0.5, 17) * math.radians(hfov_deg)
    arc = np.stack([apex + reach * np.cos(a), reach * np.sin(a)], axis=1)
    return np.concatenate([[[apex, 0.0]], arc])


def _to_scene(pose: np.ndarray, body_points: np.ndarray) -> np.ndarray:
    """Body-frame points (P, 2) placed at ``pose`` (x, y, yaw) in the scene frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    return body_points @ rot.T + pose[:2]


def map_background(instance: SceneInstance, env: NavVecEnv) -> np.ndarray:
    """(H, W, 3) uint8 occupancy picture, row 0 = lowest y (draw with ``origin='lower'``).

    Where the building's map differs from the world: obstacles it misses in orange, map
    obstacles that are not there (misplaced objects) in lilac.
    """
    omap = instance.omap
    image = np.empty((*omap.shape, 3), dtype=np.uint8)
    image[:] = _FREE
    image[~traversable(omap, env.embodiment)] = _MARGIN
    image[omap.occupied] = _OCCUPIED
    if instance.map is not omap:
        image[instance.map.occupied & ~omap.occupied] = _PHANTOM
        image[omap.occupied & ~instance.map.occupied] = _UNMAPPED
    return image


class TopDownMap:
    """The map artists of one env on ``ax``; ``update`` moves them to new observations."""

    def __init__(self, ax: Axes, env: NavVecEnv, fov_reach: float = 3.0, animated: bool = False):
        self.ax, self.env = ax, env
        self._backgrounds: dict[int, tuple[SceneInstance, np.ndarray]] = {}
        self._shown: SceneInstance | None = None
        emb = env.embodiment
        reach = max(0.6, 0.5 * emb.footprint.circumscribed_radius)
        self._outline = footprint_outline(emb.footprint)
        self._arrow = _arrow_outline(0.0, emb.footprint.circumscribed_radius + reach, 0.08)
        self._fov = _fov_outline(emb.camera.forward, env.cfg.camera.hfov_deg, fov_reach)
        self.image = ax.imshow(np.zeros((2, 2, 3), np.uint8), origin="lower", zorder=0)
        self.fov = Polygon(self._fov, closed=True, fc=(*_FOV, 0.3), ec=(*_FOV, 0.9), lw=0.8)
        self.robot = Polygon(self._outline, closed=True, fc=_ROBOT, ec="navy", lw=0.8, alpha=0.85)
        self.arrow = Polygon(self._arrow, closed=True, fc="white", ec="navy", lw=0.6)
        self.goal_zone = Circle((0, 0), env.cfg.success_radius, fill=False, ec=_GOAL, ls="--")
        for patch in (self.fov, self.robot, self.arrow, self.goal_zone):
            ax.add_patch(patch)
        (self.route,) = ax.plot([], [], color=_GOAL, lw=1.2, ls=":", marker=".", ms=3)
        (self.goal,) = ax.plot([], [], color=_GOAL, marker="*", ms=11, mec="darkred", ls="")
        for artist in self.artists:
            artist.set_animated(animated)
        ax.set_aspect("equal")

    @property
    def artists(self) -> list[Artist]:
        """Artists that move every step (drawn on top of the background)."""
        return [self.fov, self.route, self.robot, self.arrow, self.goal_zone, self.goal]

    def set_instance(self, instance_id: int) -> bool:
        """Show the background of scene instance ``instance_id``; True if it changed."""
        inst = self.env.instances[instance_id]
        if inst is self._shown:
            return False
        cached = self._backgrounds.get(instance_id)
        if cached is None or cached[0] is not inst:
            cached = (inst, map_background(inst, self.env))
            self._backgrounds[instance_id] = cached
        (h, w), (x0, y0), res = inst.omap.shape, inst.omap.origin, inst.omap.resolution
        self.image.set_data(cached[1])
        self.image.set_extent((x0, x0 + w * res, y0, y0 + h * res))
        self._shown = inst
        return True

    def full_extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the current background."""
        x0, x1, y0, y1 = self.image.get_extent()
        return float(x0), float(x1), float(y0), float(y1)

    def update(self, obs: Obs, env_id: int) -> None:
        """Move robot, heading, field of view, route and goal to ``obs`` of ``env_id``."""
        pose = obs["pose"][env_id].double().numpy()
        goal = obs["goal"][env_id].double().numpy()
        self.robot.set_xy(_to_scene(pose, self._outline))
        self.arrow.set_xy(_to_scene(pose, self._arrow))
        self.fov.set_xy(_to_scene(pose, self._fov))
        segments = obs["route"][env_id][obs["route_mask"][env_id]].double().numpy()
        if segments.size:
            points = np.concatenate([segments[:1, :2], segments[:, 2:]])
            route = _to_scene(pose, points)
        else:
            route = np.stack([pose[:2], goal[:2]])
        self.route.set_data(route[:, 0], route[:, 1])
        self.goal.set_data([goal[0]], [goal[1]])
        self.goal_zone.set_center((float(goal[0]), float(goal[1])))


def map_legend_handles(env: NavVecEnv) -> list[Artist]:
    """Legend entries of ``map_background``'s colours."""
    emb = env.embodiment
    return [
        Patch(fc=np.array(_OCCUPIED) / 255, label=f"blocks {emb.name} (below {emb.height:g} m)"),
        Patch(fc=np.array(_MARGIN) / 255, label="too close for the centre"),
        Patch(fc=np.array(_UNMAPPED) / 255, label="not on the building's map"),
        Patch(fc=np.array(_PHANTOM) / 255, label="on the map, not there"),
    ]


def _legend_handles(env: NavVecEnv) -> list[Artist]:
    seg = env.cfg.segment_length
    return [
        *map_legend_handles(env),
        Patch(fc=_ROBOT, ec="navy", label="footprint + heading"),
        Patch(fc=(*_FOV, 0.3), ec=_FOV, label="camera field of view"),
        Line2D([], [], color=_GOAL, ls=":", marker=".", label=f"route ({seg:g} m segments)"),
        Line2D([], [], color=_GOAL, marker="*", ls="", ms=10, label="goal + success radius"),
    ]


def canvas_rgb(canvas: FigureCanvasAgg) -> np.ndarray:
    """(H, W, 3) uint8 copy of what ``canvas`` last drew."""
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def render_view(env: NavVecEnv, env_id: int = 0, obs: Obs | None = None) -> np.ndarray:
    """(H, W, 3) uint8 figure: camera RGB, depth, semantics and the top-down map of one env.

    ``obs`` is a batch of all envs (e.g. from ``step``); by default the env is observed anew.
    """
    if not 0 <= env_id < env.num_envs:
        raise ValueError(f"env_id {env_id} out of range for {env.num_envs} envs")
    inst_id = int(env.instance[env_id])
    inst = env.instances[inst_id]
    obs, k = (env.observe(torch.tensor([env_id])), 0) if obs is None else (obs, env_id)
    fig = Figure(figsize=(10.8, 7.6), dpi=100, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    grid = fig.add_gridspec(3, 2, width_ratios=[1.0, 1.2])
    ax_rgb, ax_depth, ax_sem = (fig.add_subplot(grid[r, 0]) for r in range(3))
    map_grid = grid[:, 1].subgridspec(2, 1, height_ratios=[1.0, 0.1])
    ax_map, ax_key = fig.add_subplot(map_grid[0]), fig.add_subplot(map_grid[1])
    blank = np.full((env.cfg.camera.height, env.cfg.camera.width, 3), 128, np.uint8)
    for ax in (ax_rgb, ax_depth, ax_sem):
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_anchor("W")

    ax_rgb.imshow(obs["rgb"][k].numpy() if "rgb" in obs else blank)
    ax_rgb.set_title("camera RGB", fontsize=10)
    if "depth" in obs:
        depth = ax_depth.imshow(obs["depth"][k].numpy(), cmap="viridis", norm=LogNorm(vmin=NEAR, vmax=FAR))
        bar = fig.colorbar(depth, cax=ax_depth.inset_axes((1.03, 0.0, 0.04, 1.0)))
        ticks = [0.2, 0.5, 1, 2, 5, 10, 20]
        bar.set_ticks(ticks, labels=[f"{t:g}" for t in ticks])
        bar.set_label("depth [m]", fontsize=9)
    else:
        ax_depth.imshow(blank)
    ax_depth.set_title("depth (privileged)", fontsize=10)
    ax_sem.imshow(PALETTE[obs["semantics"][k].numpy()] if "semantics" in obs else blank)
    ax_sem.set_title("semantics (privileged)", fontsize=10)
    classes = [Patch(fc=PALETTE[c] / 255, ec="0.3", label=c.name.lower()) for c in SemanticClass]
    ax_sem.legend(handles=classes, loc="center left", bbox_to_anchor=(1.03, 0.5), fontsize=8)

    top_down = TopDownMap(ax_map, env)
    top_down.set_instance(inst_id)
    top_down.update(obs, k)
    x0, x1, y0, y1 = top_down.full_extent()
    ax_map.set_xlim(x0, x1)
    ax_map.set_ylim(y0, y1)
    ax_map.set_xlabel("x [m]")
    ax_map.set_ylabel("y [m]")
    ax_map.set_title(f"top-down map ({inst.omap.resolution:g} m cells)", fontsize=10)
    ax_key.axis("off")
    ax_key.legend(handles=_legend_handles(env), loc="center", ncol=2, fontsize=8, frameon=False)
    dist = float(torch.linalg.norm(obs["goal"][k, :2] - obs["pose"][k, :2]))
    fig.suptitle(
        f"scene: {inst.scene.name}   embodiment: {env.embodiment.name}   distance to goal: {dist:.2f} m",
        fontsize=12,
    )
    canvas.draw()
    return canvas_rgb(canvas)
