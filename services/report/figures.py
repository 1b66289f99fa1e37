"""Draw episodes of an offline dataset: a still in the style of the paper's Fig. 4, a GIF, side-by-side panels.

A dataset stores the robot's world position but not the pedestrians': they are
recovered exactly from the robot-centric observation (:func:`pedestrians_world`).
An episode of T transitions gives T + 1 states: the observation of each row and
the next observation of its last row.

Figures are built on matplotlib's Agg canvas directly (no pyplot, no display,
no global backend switch), so rendering is safe in headless processes.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

if TYPE_CHECKING:
    from adapters.dataset_store import Dataset

from splc_domain.control.observation import pedestrians_world  # noqa: F401  (re-exported: the figures' geometry)
from splc_domain.crowd.seeds import TEST_SEED_OFFSET

FEATURES_PER_PED = 13
# indices inside one pedestrian's 13 features
_R_ROBOT, _R_PED = 3, 10

OUTCOME_NAMES = {0: "running", 1: "success", 2: "collision", 3: "timeout"}
ROBOT_COLOUR = "gold"
ROBOT_EDGE = "#b8860b"  # dark goldenrod, so the gold disc reads on white
PED_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:cyan", "tab:brown",
               "tab:pink", "tab:gray", "navy", "darkorange")


# --------------------------------------------------------------------------- geometry


# --------------------------------------------------------------------------- episodes


@dataclass(frozen=True)
class EpisodeTrack:
    """One episode in world coordinates: T + 1 states for T transitions."""

    episode: int
    robot: np.ndarray        # (T+1, 2)
    peds: np.ndarray         # (T+1, n, 2)
    goal: np.ndarray         # (2,)
    times: np.ndarray        # (T+1,) seconds since the episode began
    outcome: int             # of the last transition: 0 running (dataset cut it), 1 success, 2 collision, 3 timeout
    dt: float
    robot_radius: float
    ped_radius: float

    @property
    def steps(self) -> int:
        return int(self.robot.shape[0] - 1)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def outcome_text(self) -> str:
        if self.outcome == 0:
            return f"cut by the dataset at {self.duration:.2f} s (still running)"
        return f"{OUTCOME_NAMES.get(self.outcome, f'outcome {self.outcome}')} at {self.duration:.2f} s"


def _available(episodes: np.ndarray) -> str:
    ids = np.unique(episodes)
    if ids.size == 0:
        return "the dataset holds no episodes"
    lo, hi = int(ids[0]), int(ids[-1])
    gaps = "" if ids.size == hi - lo + 1 else ", not every id in between"
    plural = "" if ids.size == 1 else "s"
    return f"available: {lo}..{hi} ({ids.size} episode{plural}{gaps})"


def episode_track(arrays: Mapping[str, np.ndarray], episode: int, dt: float) -> EpisodeTrack:
    """The states of ``episode`` from a dataset's arrays (:attr:`adapters.dataset_store.Dataset.arrays`), ``dt`` s apart."""
    ep = np.asarray(arrays["episode"])
    rows = np.flatnonzero(ep == episode)
    if rows.size == 0:
        raise ValueError(f"episode {episode} is not in the dataset; {_available(ep)}")
    step = np.asarray(arrays["step"])[rows]
    rows = rows[np.argsort(step, kind="stable")]
    step = np.asarray(arrays["step"])[rows]
    last = rows[-1]
    obs = np.asarray(arrays["observations"])[rows]
    rpos = np.asarray(arrays["robot_pos"])[rows].astype(np.float64)
    goal = np.asarray(arrays["robot_goal"])[rows].astype(np.float64)
    next_pos = np.asarray(arrays["next_robot_pos"])[last].astype(np.float64)
    next_obs = np.asarray(arrays["next_observations"])[last]
    robot = np.vstack([rpos, next_pos[None]])
    peds = np.concatenate([pedestrians_world(obs, rpos, goal),
                           pedestrians_world(next_obs, next_pos, goal[-1])[None]])
    times = (float(step[0]) + np.arange(rows.size + 1)) * dt
    first = obs[0].reshape(-1, FEATURES_PER_PED)[0]
    return EpisodeTrack(episode=int(episode), robot=robot, peds=peds, goal=goal[-1], times=times,
                        outcome=int(np.asarray(arrays["outcome"])[last]), dt=float(dt),
                        robot_radius=round(float(first[_R_ROBOT]), 6), ped_radius=round(float(first[_R_PED]), 6))


def load_track(dataset_dir: str | Path, episode: int) -> EpisodeTrack:
    """:func:`episode_track` of a dataset directory (or a collection directory holding ``dataset/``)."""
    from adapters.dataset_store import dataset_root, load

    return dataset_track(load(dataset_root(dataset_dir)), episode)


def dataset_track(data: Dataset, episode: int) -> EpisodeTrack:
    """:func:`episode_track` of an open dataset, at its own time step."""
    try:
        return episode_track(data.arrays, episode, data.dt)
    except ValueError as exc:
        raise ValueError(f"{data.root}: {exc}") from None


# A panel source: a dataset (or collection) directory, a Dataset load() opened, or an EpisodeTrack already
# built (its episode wins). Not bare arrays: they do not say how far apart their steps are.
Source = Union[str, Path, "Dataset", EpisodeTrack]


def _track_of(source: Source, episode: int) -> EpisodeTrack:
    from adapters.dataset_store import Dataset

    if isinstance(source, EpisodeTrack):
        return source
    if isinstance(source, (str, Path)):
        return load_track(source, episode)
    if isinstance(source, Dataset):
        return dataset_track(source, episode)
    raise TypeError(f"cannot draw from a {type(source).__name__}: give a dataset directory, a Dataset or an EpisodeTrack")


# --------------------------------------------------------------------------- drawing


def _new_figure(size: tuple[float, float], dpi: int) -> Figure:
    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _bounds(tracks: Sequence[EpisodeTrack], margin: float = 0.4) -> tuple[float, float, float, float]:
    pts = np.concatenate([np.vstack([t.robot, t.peds.reshape(-1, 2), t.goal[None]]) for t in tracks])
    pad = margin + max(max(t.robot_radius, t.ped_radius) for t in tracks)
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _ped_colour(i: int) -> str:
    return PED_COLOURS[i % len(PED_COLOURS)]


def _steps_every(seconds: float, dt: float) -> int:
    return max(1, int(round(seconds / dt)))


def legend_handles(n_peds: int, *, each_ped: bool = True) -> list[Line2D]:
    """Legend entries: robot, pedestrians (one each, or one generic entry), start, goal."""
    h = [Line2D([], [], color=ROBOT_COLOUR, lw=2.5, marker="o", ms=9, mfc=ROBOT_COLOUR, mec=ROBOT_EDGE, label="robot")]
    if each_ped:
        h += [Line2D([], [], color=_ped_colour(i), lw=1.5, marker="o", ms=7, mfc="none", label=f"pedestrian {i + 1}")
              for i in range(n_peds)]
    else:
        h.append(Line2D([], [], color="tab:blue", lw=1.5, marker="o", ms=7, mfc="none", label="pedestrians"))
    h += [Line2D([], [], ls="none", marker="s", ms=8, mfc="white", mec="black", label="robot start"),
          Line2D([], [], ls="none", marker="*", ms=14, mfc="red", mec="darkred", label="robot goal")]
    return h


def draw_track(ax: Axes, track: EpisodeTrack, *, disc_every_s: float = 1.0, mark_every_s: float = 2.0,
               fontsize: float = 7.0) -> None:
    """Fig. 4 style on ``ax``: paths, discs every ``disc_every_s``, time marks every ``mark_every_s``.

    The final state is always drawn and marked; a collision gets a red cross on the robot.
    """
    disc_k = _steps_every(disc_every_s, track.dt)
    mark_k = _steps_every(mark_every_s, track.dt)
    last = track.steps
    at = sorted(set(range(0, last + 1, disc_k)) | set(range(0, last + 1, mark_k)) | {last})
    # the final state is always marked; a periodic mark just before it would print on top of it
    label_at = {k for k in range(0, last + 1, mark_k) if k == 0 or last - k >= max(1, mark_k // 2)} | {last}

    def time_mark(xy: np.ndarray, t: float, colour: str, dx: float) -> None:
        ax.annotate(f"{t:g}", xy=xy, xytext=(dx, dx), textcoords="offset points", fontsize=fontsize,
                    color=colour, ha="left", va="bottom", zorder=6,
                    bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.6))

    for i in range(track.peds.shape[1]):
        col = _ped_colour(i)
        path = track.peds[:, i]
        ax.plot(path[:, 0], path[:, 1], color=col, lw=1.2, alpha=0.8, zorder=2)
        for k in at:
            strong = k == last
            ax.add_patch(Circle(path[k], track.ped_radius, fc=col, ec=col, lw=1.0,
                                alpha=0.45 if strong else 0.12, zorder=2))
            ax.add_patch(Circle(path[k], track.ped_radius, fc="none", ec=col, lw=1.2 if strong else 0.8, zorder=3))
            if k in label_at:
                time_mark(path[k], round(float(track.times[k]), 2), col, 3)

    r = track.robot
    ax.plot(r[:, 0], r[:, 1], color=ROBOT_COLOUR, lw=2.5, zorder=4)
    for k in at:
        ax.add_patch(Circle(r[k], track.robot_radius, fc=ROBOT_COLOUR, ec=ROBOT_EDGE, lw=1.0,
                            alpha=0.9 if k == last else 0.55, zorder=4))
        if k in label_at:
            time_mark(r[k], round(float(track.times[k]), 2), "black", 5)
    ax.plot(*r[0], ls="none", marker="s", ms=8, mfc="white", mec="black", zorder=5)
    ax.plot(*track.goal, ls="none", marker="*", ms=14, mfc="red", mec="darkred", zorder=5)
    if track.outcome == 2:
        ax.plot(*r[-1], ls="none", marker="x", ms=12, mew=2.5, color="red", zorder=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.4, alpha=0.4)


def _title(track: EpisodeTrack, title: str | None) -> str:
    head = title if title is not None else f"episode {track.episode}"
    return f"{head}: {track.outcome_text()}"


def render_episode_png(dataset_dir: str | Path, episode: int, out_path: str | Path, *, title: str | None = None,
                       disc_every_s: float = 1.0, mark_every_s: float = 2.0, dpi: int = 150) -> Path:
    """Draw ``episode`` of a dataset into a PNG in the style of the paper's Fig. 4.

    Robot in gold, each pedestrian in its own colour, discs every ``disc_every_s``
    seconds, time marks (s) every ``mark_every_s``; the outcome and its time in the
    title. Raises ValueError naming the available episodes when ``episode`` is absent.
    """
    track = load_track(dataset_dir, episode)
    fig = _new_figure((7.6, 6.0), dpi)
    ax = fig.add_subplot()
    draw_track(ax, track, disc_every_s=disc_every_s, mark_every_s=mark_every_s)
    x0, x1, y0, y1 = _bounds([track])
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_title(_title(track, title), fontsize=10)
    ax.legend(handles=legend_handles(track.peds.shape[1]), loc="upper left", bbox_to_anchor=(1.02, 1.0),
              fontsize=8, frameon=False)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png", bbox_inches="tight")
    return out


def render_episode_gif(dataset_dir: str | Path, episode: int, out_path: str | Path, fps: float | None = None, *,
                       trail_s: float | None = None, title: str | None = None, dpi: int = 80) -> Path:
    """Animate ``episode`` step by step into a GIF (one frame per state, T + 1 frames).

    fps: frames per second, default 1/dt (real time). trail_s: length of the trails
    behind each agent in seconds, default the whole history.
    """
    track = load_track(dataset_dir, episode)
    fps = float(fps) if fps is not None else 1.0 / track.dt
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    trail = None if trail_s is None else _steps_every(trail_s, track.dt)
    n = track.peds.shape[1]

    fig = _new_figure((6.6, 5.2), dpi)
    ax = fig.add_subplot()
    x0, x1, y0, y1 = _bounds([track])
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.4, alpha=0.4)
    ax.plot(*track.robot[0], ls="none", marker="s", ms=8, mfc="white", mec="black", zorder=5)
    ax.plot(*track.goal, ls="none", marker="*", ms=14, mfc="red", mec="darkred", zorder=5)
    ped_lines = [ax.plot([], [], color=_ped_colour(i), lw=1.2, alpha=0.8, zorder=2)[0] for i in range(n)]
    ped_discs = [ax.add_patch(Circle(track.peds[0, i], track.ped_radius, fc=_ped_colour(i), ec=_ped_colour(i),
                                     alpha=0.6, zorder=3)) for i in range(n)]
    robot_line = ax.plot([], [], color=ROBOT_COLOUR, lw=2.5, zorder=4)[0]
    robot_disc = ax.add_patch(Circle(track.robot[0], track.robot_radius, fc=ROBOT_COLOUR, ec=ROBOT_EDGE,
                                     lw=1.2, zorder=4))
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, ha="left", va="top", fontsize=10,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.7", alpha=0.8), zorder=8)
    crash = ax.plot([], [], ls="none", marker="x", ms=12, mew=2.5, color="red", zorder=7)[0]
    head = title if title is not None else f"episode {track.episode}"
    ax.set_title(f"{head}: {track.outcome_text()}", fontsize=9)
    ax.legend(handles=legend_handles(n, each_ped=False), loc="upper left", bbox_to_anchor=(1.02, 1.0),
              fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.1, right=0.74, bottom=0.1, top=0.93)

    def frame(k: int) -> list[Any]:
        lo = 0 if trail is None else max(0, k - trail)
        for i in range(n):
            ped_lines[i].set_data(track.peds[lo:k + 1, i, 0], track.peds[lo:k + 1, i, 1])
            ped_discs[i].set_center(track.peds[k, i])
        robot_line.set_data(track.robot[lo:k + 1, 0], track.robot[lo:k + 1, 1])
        robot_disc.set_center(track.robot[k])
        final = k == track.steps
        clock.set_text(f"t = {track.times[k]:.2f} s" + (f"  {OUTCOME_NAMES.get(track.outcome, '')}" if final else ""))
        crash.set_data(([track.robot[k, 0]], [track.robot[k, 1]]) if final and track.outcome == 2 else ([], []))
        return [*ped_lines, *ped_discs, robot_line, robot_disc, clock, crash]

    anim = FuncAnimation(fig, frame, frames=track.steps + 1, interval=1000.0 / fps, blit=False, repeat=False)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    anim.save(str(out), writer=PillowWriter(fps=fps), dpi=dpi)
    return out


def render_comparison(panels: Sequence[tuple[str, Source, int]], out_path: str | Path, *, cols: int | None = None,
                      title: str | None = None, disc_every_s: float = 1.0, mark_every_s: float = 2.0,
                      dpi: int = 130) -> Path:
    """Several trajectories side by side with shared axes, e.g. methods on the same test case.

    panels: (label, source, episode) with source a dataset/collection directory, a
    :class:`~adapters.dataset_store.Dataset`, or an :class:`EpisodeTrack`.
    """
    if not panels:
        raise ValueError("render_comparison needs at least one panel")
    tracks = [_track_of(src, ep) for _label, src, ep in panels]
    cols = max(1, min(cols or min(len(panels), 4), len(panels)))
    rows = -(-len(panels) // cols)
    fig = _new_figure((4.2 * cols, 4.4 * rows + 0.6), dpi)
    x0, x1, y0, y1 = _bounds(tracks)
    axes = fig.subplots(rows, cols, squeeze=False)
    for idx, ax in enumerate(axes.flat):
        if idx >= len(tracks):
            ax.set_visible(False)
            continue
        draw_track(ax, tracks[idx], disc_every_s=disc_every_s, mark_every_s=mark_every_s, fontsize=6.0)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_title(f"{panels[idx][0]}\n{tracks[idx].outcome_text()}", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.legend(handles=legend_handles(0, each_ped=False), loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out


def describe(track: EpisodeTrack) -> dict[str, Any]:
    """A JSON-able summary of what was drawn (for the CLI's --json)."""
    return {"episode": track.episode, "steps": track.steps, "duration_s": track.duration,
            "outcome": OUTCOME_NAMES.get(track.outcome, str(track.outcome)), "pedestrians": int(track.peds.shape[1])}


def comparison_figures(out: Path, panels: list[tuple[str, Path]]) -> None:
    """Fig. 4 style: the methods side by side on the first three test cases, in ``out/figures``."""
    from adapters.dataset_store import is_dataset

    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    usable = [(label, p) for label, p in panels if is_dataset(p)]
    if not usable:
        return
    for case in range(3):
        try:
            render_comparison([(label, str(p), case) for label, p in usable], figs / f"test_case_{case}.png",
                              title=f"test case {case} (seed {TEST_SEED_OFFSET + case})")
        except ValueError:
            continue
