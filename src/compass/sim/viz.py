"""Pictures of the simulator: a diagnostic view, two simple policies and rollout videos.

Everything draws on matplotlib's Agg canvas (no screen, no pyplot state). The top-down map
shows one env's scene instance as its embodiment sees it: obstacles in its height span,
the band where its centre may not go (closer than the inscribed radius), the footprint at
its pose, a heading arrow, the camera's field of view, the route and the goal.
"""

from __future__ import annotations

import math
import os
import uuid
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import torch
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon
from PIL import Image

from compass.sim.camera import FAR, NEAR
from compass.sim.embodiments import Footprint
from compass.sim.env import NavVecEnv
from compass.sim.instances import SceneInstance
from compass.sim.occupancy import traversable
from compass.sim.semantics import PALETTE, SemanticClass

Obs = dict[str, torch.Tensor]
Policy = Callable[[Obs, NavVecEnv], torch.Tensor]
"""``policy(obs, env) -> (N, 3)`` commands (vx, vy, wz)."""

VIDEO_SUFFIXES = (".mp4", ".gif")
_FREE, _MARGIN, _OCCUPIED = (247, 247, 245), (208, 214, 226), (62, 62, 70)
_UNMAPPED, _PHANTOM = (232, 120, 20), (196, 170, 230)
"""Obstacles the building's map misses, and map obstacles that are not there."""
_ROBOT, _GOAL, _FOV = "tab:blue", "tab:red", (1.0, 0.75, 0.1)


# ---------------------------------------------------------------------------- policies
def _route_targets(obs: Obs) -> tuple[torch.Tensor, torch.Tensor]:
    """Robot-frame aim point (end of the first segment) and goal (end of the last one)."""
    route, mask = obs["route"], obs["route_mask"]
    rows = torch.arange(route.shape[0])
    last = (mask.sum(dim=1) - 1).clamp_min(0)
    goal = route[rows, last, 2:4] * mask.any(dim=1, keepdim=True)
    return route[:, 0, 2:4], goal


def scripted_policy(obs: Obs, env: NavVecEnv) -> torch.Tensor:
    """Goal seeker on the robot-frame route: turn toward it, drive, slow down, stop.

    Forward speed falls off with heading error (zero beyond 60 degrees) and near the goal,
    where the profile leaves room for the embodiment's lag and delay. For robots that can
    fall, braking and turning at speed stay within half their fall thresholds.
    """
    lim, loco, dt = env.embodiment.limits, env.embodiment.locomotion, env.cfg.dt
    aim, goal = _route_targets(obs)
    dist = torch.linalg.norm(goal, dim=1)
    heading_error = torch.atan2(aim[:, 1], aim[:, 0])
    measured_vx = obs["speed"][:, 0]
    response = loco.lag_tau + (loco.command_delay_steps + 1) * dt

    room = (dist - 0.3 * env.cfg.success_radius).clamp_min(0.0)
    decel = 0.5 * min(loco.accel_limit, loco.max_brake_decel)
    speed = torch.minimum(torch.sqrt(2 * decel * room), room / (response + 0.5))
    alignment = ((torch.cos(heading_error) - 0.5) / 0.5).clamp(0.0, 1.0)
    arrived = dist < 0.6 * env.cfg.success_radius
    vx = torch.where(arrived, 0.0, speed * alignment).clamp(max=lim.vx_max)
    wz = torch.where(arrived, 0.0, heading_error / (response + 0.2))
    wz = wz.clamp(-lim.wz_max, lim.wz_max)
    if loco.can_fall:
        turn_cap = 0.5 * loco.max_centripetal / torch.maximum(measured_vx.abs(), vx).clamp_min(1e-3)
        wz = torch.maximum(torch.minimum(wz, turn_cap), -turn_cap)
        vx = torch.maximum(vx, measured_vx - 0.5 * loco.max_brake_decel * max(loco.lag_tau, dt))
    vx = vx.clamp(lim.vx_min, lim.vx_max)
    return torch.stack([vx, torch.zeros_like(vx), wz], dim=1)


def random_policy(obs: Obs, env: NavVecEnv, generator: torch.Generator) -> torch.Tensor:
    """Smoothed random commands: each step moves 20% of the way to a uniform draw."""
    lim = env.embodiment.limits
    low = torch.tensor([lim.vx_min, -lim.vy_max, -lim.wz_max])
    high = torch.tensor([lim.vx_max, lim.vy_max, lim.wz_max])
    draw = low + (high - low) * torch.rand(obs["prev_action"].shape, generator=generator)
    command = 0.8 * obs["prev_action"] + 0.2 * draw
    return torch.maximum(torch.minimum(command, high), low)


# ---------------------------------------------------------------------------- map drawing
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


def _legend_handles(env: NavVecEnv) -> list[Artist]:
    emb, seg = env.embodiment, env.cfg.segment_length
    return [
        Patch(fc=np.array(_OCCUPIED) / 255, label=f"blocks {emb.name} (below {emb.height:g} m)"),
        Patch(fc=np.array(_MARGIN) / 255, label="too close for the centre"),
        Patch(fc=np.array(_UNMAPPED) / 255, label="not on the building's map"),
        Patch(fc=np.array(_PHANTOM) / 255, label="on the map, not there"),
        Patch(fc=_ROBOT, ec="navy", label="footprint + heading"),
        Patch(fc=(*_FOV, 0.3), ec=_FOV, label="camera field of view"),
        Line2D([], [], color=_GOAL, ls=":", marker=".", label=f"route ({seg:g} m segments)"),
        Line2D([], [], color=_GOAL, marker="*", ls="", ms=10, label="goal + success radius"),
    ]


def _canvas_rgb(canvas: FigureCanvasAgg) -> np.ndarray:
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


# ---------------------------------------------------------------------------- view figure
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
    return _canvas_rgb(canvas)


# ---------------------------------------------------------------------------- video
def _follow_window(
    centre: np.ndarray, extent: tuple[float, float, float, float], size: float
) -> tuple[float, float, float, float]:
    """A ``size`` m square around ``centre``, shifted inside ``extent`` where it fits."""
    window = []
    for axis, (lo, hi) in enumerate(((extent[0], extent[1]), (extent[2], extent[3]))):
        start = (lo + hi - size) / 2 if hi - lo <= size else centre[axis] - size / 2
        start = float(np.clip(start, min(lo, hi - size), max(lo, hi - size)))
        window += [start, start + size]
    return window[0], window[1], window[2], window[3]


class VideoFrames:
    """Composes small frames (camera RGB + a robot-following map), redrawing only what moves."""

    def __init__(self, env: NavVecEnv, env_id: int = 0, size_px: tuple[int, int] = (640, 320)):
        self.env, self.env_id = env, env_id
        self.fig = Figure(figsize=(size_px[0] / 100, size_px[1] / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        ax_cam = self.fig.add_axes((0.01, 0.02, 0.56, 0.86))
        ax_map = self.fig.add_axes((0.59, 0.02, 0.40, 0.86))
        for ax in (ax_cam, ax_map):
            ax.set_xticks([])
            ax.set_yticks([])
        self.camera = ax_cam.imshow(
            np.zeros((env.cfg.camera.height, env.cfg.camera.width, 3), np.uint8), animated=True
        )
        self.map = TopDownMap(ax_map, env, fov_reach=2.5, animated=True)
        self.window_size = max(8.0, env.cfg.goal_max_distance + 5.0)
        self.status = self.fig.text(0.01, 0.94, "", fontsize=8, va="center", animated=True)
        self.event = self.fig.text(0.99, 0.94, "", fontsize=8, va="center", ha="right",
                                   weight="bold", animated=True)  # fmt: skip
        self._background: object | None = None

    def _recentre(self, obs: Obs) -> None:
        """Full redraw with the map window around robot and goal; keeps it for blitting."""
        i = self.env_id
        centre = 0.5 * (obs["pose"][i, :2] + obs["goal"][i, :2]).double().numpy()
        x0, x1, y0, y1 = _follow_window(centre, self.map.full_extent(), self.window_size)
        self.map.ax.set_xlim(x0, x1)
        self.map.ax.set_ylim(y0, y1)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _needs_recentre(self, obs: Obs, new_episode: bool) -> bool:
        if self._background is None or new_episode:
            return True
        (x0, x1), (y0, y1) = self.map.ax.get_xlim(), self.map.ax.get_ylim()
        margin = 1.0 + self.env.embodiment.footprint.circumscribed_radius
        for key in ("pose", "goal"):
            x, y = obs[key][self.env_id, :2].tolist()
            if not (x0 + margin <= x <= x1 - margin and y0 + margin <= y <= y1 - margin):
                return True
        return False

    def frame(self, obs: Obs, status: str, event: str = "", new_episode: bool = False) -> np.ndarray:
        """(H, W, 3) uint8 frame of ``obs``."""
        changed = self.map.set_instance(int(self.env.instance[self.env_id]))
        if changed or self._needs_recentre(obs, new_episode):
            self._recentre(obs)
        self.canvas.restore_region(self._background)
        if "rgb" in obs:
            self.camera.set_data(obs["rgb"][self.env_id].numpy())
        self.map.update(obs, self.env_id)
        self.status.set_text(status)
        self.event.set_text(event)
        self.event.set_color("green" if event.startswith("success") else "firebrick")
        for artist in [self.camera, *self.map.artists, self.status, self.event]:
            self.fig.draw_artist(artist)
        return _canvas_rgb(self.canvas)


@contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix), renamed to ``path`` on success.

    Parent folders are created; on any error the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.partial{path.suffix}")
    try:
        yield tmp
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_png(image: np.ndarray, path: str | Path) -> None:
    """Write an RGB uint8 image as PNG, atomically."""
    with atomic_output(path) as tmp:
        iio.imwrite(tmp, image, extension=".png")


def rollout_frames(env: NavVecEnv, policy: Policy, steps: int) -> Iterator[np.ndarray]:
    """Reset ``env`` and yield one frame of env 0 per step, before each command is applied."""
    frames = VideoFrames(env)
    obs, _ = env.reset()
    episode, event, event_frames, new_episode = 1, "", 0, True
    for t in range(steps):
        dist = float(torch.linalg.norm(obs["goal"][0, :2] - obs["pose"][0, :2]))
        speed = round(float(obs["speed"][0, 0]), 2) + 0.0  # no "-0.00"
        scene = env.instances[int(env.instance[0])].scene.name
        status = (
            f"{scene} | {env.embodiment.name} | episode {episode} | step {t} | "
            f"goal {dist:.1f} m | v {speed:.2f} m/s"
        )
        yield frames.frame(obs, status, event if event_frames else "", new_episode)
        event_frames = max(0, event_frames - 1)
        obs, _, _, _, infos = env.step(policy(obs, env))
        new_episode = "episode" in infos and bool((infos["episode"]["env_ids"] == 0).any())
        if new_episode:
            name = next(k for k in ("success", "collision", "fall", "time_outs") if infos[k][0])
            event, event_frames = f"{name.replace('_', ' ')} (episode {episode})", 8
            episode += 1


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: int = 10) -> None:
    """Encode equal-sized RGB uint8 frames as .mp4 (H.264) or .gif by suffix, atomically."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"video output must end in .mp4 or .gif, got '{path.name}'")
    with atomic_output(path) as tmp:
        if path.suffix.lower() == ".gif":
            images = [Image.fromarray(f).quantize(colors=256) for f in frames]
            if not images:
                raise ValueError("no frames to write")
            first, *rest = images
            first.save(tmp, save_all=True, append_images=rest, duration=round(1000 / fps), loop=0)
            return
        writer = None
        try:
            for frame in frames:
                if writer is None:
                    size = (frame.shape[1], frame.shape[0])
                    writer = imageio_ffmpeg.write_frames(
                        str(tmp), size, fps=fps, codec="libx264", quality=7, macro_block_size=16
                    )
                    writer.send(None)
                writer.send(np.ascontiguousarray(frame))
            if writer is None:
                raise ValueError("no frames to write")
        finally:
            if writer is not None:
                writer.close()


def record_video(env: NavVecEnv, policy: Policy, steps: int, out_path: str | Path, fps: int = 10) -> Path:
    """Roll ``policy`` out for ``steps`` steps from a reset; write one frame per step.

    The suffix of ``out_path`` picks the format: ``.mp4`` (H.264 via imageio-ffmpeg) or
    ``.gif``. Nothing is left at ``out_path`` if anything fails.
    """
    out_path = Path(out_path)
    if out_path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"video output must end in .mp4 or .gif, got '{out_path.name}'")
    if steps < 1 or fps < 1:
        raise ValueError("steps and fps must be >= 1")
    write_video(rollout_frames(env, policy, steps), out_path, fps)
    return out_path
