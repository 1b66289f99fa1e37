"""Evaluation metrics of navigation episodes (Table III plus social metrics).

Definitions (documented because papers differ):
- success / collision / timeout: shares of the evaluated episodes (they sum to 1).
- nav_time_s: mean time of successful episodes (CrowdNav, SPLC Table III).
- path_length_m: mean robot path length of successful episodes (CrowdNav/SARL).
- discomfort: danger steps x dt / total time of all episodes (CrowdNav's discomfort frequency).
- min_separation_m: mean over episodes of the smallest clearance (boundary distance) reached.
- danger_separation_m: mean clearance over danger steps only (CrowdNav's "average minimum separation").
- jerk: mean norm of the third derivative of the robot position, m/s^3, by finite differences of
  the per-step velocity (p[t+1] - p[t]) / dt over every episode with at least 4 steps.
- return: mean discounted environment return (gamma 0.99), as the reference logs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from splc_domain.dataset import OUTCOME_COLLISION, OUTCOME_SUCCESS, OUTCOME_TIMEOUT


@dataclass
class EpisodeTrace:
    """What one evaluated episode left behind."""

    seed: int
    outcome: int = 0
    positions: list[tuple[float, float]] = field(default_factory=list)
    dmin: list[float] = field(default_factory=list)
    danger: list[bool] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)

    def add_step(self, pos_before: np.ndarray, pos_after: np.ndarray, dmin: float, danger: bool, reward: float, outcome: int) -> None:
        if not self.positions:
            self.positions.append((float(pos_before[0]), float(pos_before[1])))
        self.positions.append((float(pos_after[0]), float(pos_after[1])))
        self.dmin.append(float(dmin))
        self.danger.append(bool(danger))
        self.rewards.append(float(reward))
        self.outcome = int(outcome)

    @property
    def steps(self) -> int:
        return len(self.dmin)


def jerk(positions: np.ndarray, dt: float) -> np.ndarray:
    """Norms of the jerk along a path of T+1 positions (empty if T < 4)."""
    if len(positions) < 5:
        return np.zeros(0)
    v = np.diff(positions, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    return np.linalg.norm(j, axis=1)


def summarize(traces: list[EpisodeTrace], dt: float, gamma: float = 0.99) -> dict[str, float]:
    if not traces:
        raise ValueError("no episodes to summarize")
    outcomes = np.array([t.outcome for t in traces])
    n = len(traces)
    succ = [t for t in traces if t.outcome == OUTCOME_SUCCESS]
    total_steps = sum(t.steps for t in traces)
    danger_steps = sum(sum(t.danger) for t in traces)
    danger_d = [d for t in traces for d, z in zip(t.dmin, t.danger) if z]
    jerks = np.concatenate([jerk(np.asarray(t.positions), dt) for t in traces] or [np.zeros(0)])
    paths = [float(np.linalg.norm(np.diff(np.asarray(t.positions), axis=0), axis=1).sum()) for t in succ]
    returns = [float(np.sum(np.asarray(t.rewards) * gamma ** np.arange(t.steps))) for t in traces]
    return {
        "episodes": float(n),
        "success": float((outcomes == OUTCOME_SUCCESS).mean()),
        "collision": float((outcomes == OUTCOME_COLLISION).mean()),
        "timeout": float((outcomes == OUTCOME_TIMEOUT).mean()),
        "unfinished": float((outcomes == 0).mean()),
        "nav_time_s": float(np.mean([t.steps * dt for t in succ])) if succ else float("nan"),
        "path_length_m": float(np.mean(paths)) if paths else float("nan"),
        "discomfort": danger_steps / total_steps if total_steps else 0.0,
        "min_separation_m": float(np.mean([max(min(t.dmin), 0.0) for t in traces if t.dmin])),
        "danger_separation_m": float(np.mean(danger_d)) if danger_d else float("nan"),
        "jerk": float(jerks.mean()) if jerks.size else 0.0,
        "return": float(np.mean(returns)),
    }
