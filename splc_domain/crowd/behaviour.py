"""The dataset's behaviour policy: an ORCA robot plus Gaussian action noise."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import kernels
from .batch import CrowdBatch
from .config import HOLONOMIC_MAX, CrowdConfig
from .kernels import (P_DT, P_F32, P_MARGIN, P_MAX_NB, P_OMEGA_MAX, P_PED_R, P_ROBOT_R, P_ROBOT_VPREF,
                      P_UNICYCLE, _clip, _orca_consts, governor_stops, unicycle_command, wrap_pi)
from .orca import agent_new_velocity
from .scenario import episode_rng

NOISE_BLOCK = 100
"""Noise pairs drawn per refill of a world's noise buffer (>= 97 steps)."""


@njit(cache=True)
def _robot_orca(prm, safety_space, robot_pos, robot_vel, robot_goal, ped_pos, ped_vel,
                apos, avel, arad, c, sc, out):
    # The robot's ORCA velocity per world; scratch arrays' dtype is the arithmetic's.
    n_worlds = ped_pos.shape[0]
    n = ped_pos.shape[1]
    max_nb = int(prm[P_MAX_NB])
    cap = max(max_nb, 1)
    nb_idx = np.empty(cap, dtype=np.int64)
    nb_dist = np.empty(cap, dtype=apos.dtype)
    lines = np.empty((cap, 4), dtype=apos.dtype)
    proj = np.empty((cap, 4), dtype=apos.dtype)
    pref = np.empty(2, dtype=apos.dtype)
    arad[0] = prm[P_ROBOT_R] + prm[P_MARGIN] + safety_space
    for k in range(n):
        arad[k + 1] = prm[P_PED_R] + prm[P_MARGIN] + safety_space
    for b in range(n_worlds):
        apos[0, 0] = robot_pos[b, 0]
        apos[0, 1] = robot_pos[b, 1]
        avel[0, 0] = robot_vel[b, 0]
        avel[0, 1] = robot_vel[b, 1]
        for k in range(n):
            apos[k + 1, 0] = ped_pos[b, k, 0]
            apos[k + 1, 1] = ped_pos[b, k, 1]
            avel[k + 1, 0] = ped_vel[b, k, 0]
            avel[k + 1, 1] = ped_vel[b, k, 1]
        gx = robot_goal[b, 0] - robot_pos[b, 0]
        gy = robot_goal[b, 1] - robot_pos[b, 1]
        sp = math.sqrt(gx * gx + gy * gy)
        if sp > 1.0:
            gx /= sp
            gy /= sp
        pref[0] = gx
        pref[1] = gy
        vx, vy = agent_new_velocity(0, apos, avel, arad, n + 1, pref[0], pref[1], sc[3],
                                    sc[0], max_nb, sc[1], sc[2], nb_idx, nb_dist, lines, proj, c)
        out[b, 0] = vx
        out[b, 1] = vy


@njit(cache=True)
def robot_orca_velocities(prm, safety_space, robot_pos, robot_vel, robot_goal, ped_pos, ped_vel, out):
    """(B, 2) ORCA velocity of the robot: CrowdNav's ORCA policy with safety_space.

    Robot = agent 0, pedestrians follow in index order; every ORCA radius is
    r + margin + safety_space; max speed robot_v_pref.
    """
    n = ped_pos.shape[1]
    if prm[P_F32] != 0.0:
        c = np.empty(4, dtype=np.float32)
        sc = np.empty(4, dtype=np.float32)
        _orca_consts(prm, prm[P_ROBOT_VPREF], c, sc)
        _robot_orca(prm, safety_space, robot_pos, robot_vel, robot_goal, ped_pos, ped_vel,
                    np.empty((n + 1, 2), dtype=np.float32), np.empty((n + 1, 2), dtype=np.float32),
                    np.empty(n + 1, dtype=np.float32), c, sc, out)
    else:
        c = np.empty(4)
        sc = np.empty(4)
        _orca_consts(prm, prm[P_ROBOT_VPREF], c, sc)
        _robot_orca(prm, safety_space, robot_pos, robot_vel, robot_goal, ped_pos, ped_vel,
                    np.empty((n + 1, 2)), np.empty((n + 1, 2)), np.empty(n + 1), c, sc, out)


@njit(cache=True)
def behaviour_actions(prm, safety_space, robot_pos, robot_vel, robot_theta, robot_goal,
                      ped_pos, ped_vel, noise, out):
    """Behaviour-policy actions: robot ORCA velocity plus noise, clamped.

    Holonomic: out = clip(v_orca + noise, +-1) per axis (mechanism.py).
    Unicycle: the ORCA velocity becomes (v, omega) by a heading rule:
    err = wrap(angle(v_orca) - theta), omega = clip(err / dt, +-robot_omega_max) and
    v = |v_orca| * max(cos(err - omega*dt), 0) (the speed along the heading
    after this step's turn); then noise is added and both are clamped as the
    world clamps them (:func:`kernels.unicycle_command`).
    """
    n_worlds = ped_pos.shape[0]
    dt = prm[P_DT]
    vel = np.empty((n_worlds, 2))
    robot_orca_velocities(prm, safety_space, robot_pos, robot_vel, robot_goal, ped_pos, ped_vel, vel)
    unicycle = prm[P_UNICYCLE] != 0.0
    w_max = prm[P_OMEGA_MAX]
    for b in range(n_worlds):
        vx = vel[b, 0]
        vy = vel[b, 1]
        if unicycle:
            speed = math.sqrt(vx * vx + vy * vy)
            if speed > 1e-9:
                err = wrap_pi(math.atan2(vy, vx) - robot_theta[b])
                w = _clip(err / dt, -w_max, w_max)
                v = speed * max(math.cos(err - w * dt), 0.0)
            else:
                w = 0.0
                v = 0.0
            # The world's own bounds (speed, turn rate, acceleration from the current speed), so that the
            # dataset's action is the one the robot executed.
            speed = math.sqrt(robot_vel[b, 0] * robot_vel[b, 0] + robot_vel[b, 1] * robot_vel[b, 1])
            out[b, 0], out[b, 1] = unicycle_command(prm, v + noise[b, 0], w + noise[b, 1], speed,
                                                    governor_stops(prm, robot_pos, ped_pos, b))
        else:
            out[b, 0] = _clip(vx + noise[b, 0], -HOLONOMIC_MAX, HOLONOMIC_MAX)
            out[b, 1] = _clip(vy + noise[b, 1], -HOLONOMIC_MAX, HOLONOMIC_MAX)


# The dataset's behaviour policy per world profile, tuned so the dataset is of the paper's medium quality
# (Table I: 76.2% success, 23.6% collision, 0.2% timeout, 11.7 s). The reference profile uses the reference
# code's own values; the unicycle robot of the paper profile needs a wider safety space to get there
# (measured sweep in the collect notes). The TurtleBot 4's pedestrians see it and make room, so the same noise
# leaves it far better than the paper's dataset; 0.17 gives Table I's quality (1,024 episodes: 77.1% success).
# The collection and the evaluator's "behaviour" row both use these.
BEHAVIOUR_PRESETS: dict[str, dict[str, float]] = {
    "reference": {"noise_std": 0.1, "safety_space": 0.05},
    "paper": {"noise_std": 0.1, "safety_space": 0.2},
    "turtlebot4": {"noise_std": 0.17, "safety_space": 0.05},
}


class BehaviourPolicy:
    """ORCA robot as in the reference dataset (``mechanism.py``), batched.

    The robot runs CrowdNav's ORCA policy with ``safety_space`` (every ORCA
    radius is r + 0.01 + safety_space), preferred velocity toward its goal
    (unit-capped), max speed robot_v_pref; then N(0, noise_std) is added to
    each action component and the result is clamped to the action bounds (see
    :func:`kernels.behaviour_actions` for the unicycle conversion).

    Noise stream: the world's episode stream ``RandomState(seed)`` continued
    after the scenario's draws, two normals per step (first component, then
    second). With static goals this is exactly the reference's
    ``np.random.normal`` sequence after ``np.random.seed(seed)``. Each world's
    stream restarts whenever that world is reset.
    """

    def __init__(self, config: CrowdConfig, noise_std: float = 0.1, safety_space: float = 0.05) -> None:
        if not noise_std >= 0.0:
            raise ValueError(f"noise_std must be >= 0, got {noise_std!r}")
        if not safety_space >= 0.0:
            raise ValueError(f"safety_space must be >= 0, got {safety_space!r}")
        self._cfg = config
        self._prm = kernels.pack_params(config)
        self.noise_std = float(noise_std)
        self.safety_space = float(safety_space)
        self._seen = np.zeros(0, dtype=np.int64)  # reset_count at last refill
        self._noise = np.zeros((0, NOISE_BLOCK, 2))
        self._start = np.zeros(0, dtype=np.int64)  # step index of _noise[:, 0]
        self._rngs: list[np.random.RandomState] = []

    def _refill(self, batch: CrowdBatch) -> None:
        b = batch.num_worlds
        if self._seen.shape[0] != b:
            self._seen = np.full(b, -1, dtype=np.int64)
            self._noise = np.zeros((b, NOISE_BLOCK, 2))
            self._start = np.zeros(b, dtype=np.int64)
            self._rngs = [np.random.RandomState(0) for _ in range(b)]
        steps = batch.step_index
        counts = batch.reset_count
        stale = (counts != self._seen) | (steps >= self._start + NOISE_BLOCK) | (steps < self._start)
        for w in np.flatnonzero(stale).tolist():
            if counts[w] != self._seen[w] or steps[w] < self._start[w]:
                rng = episode_rng(int(batch.seeds[w]), self._rngs[w])
                rng.random_sample(int(batch.reset_draws[w]))  # skip the scenario draws
                self._seen[w] = counts[w]
                self._start[w] = 0
                self._fill(w)
            while steps[w] >= self._start[w] + NOISE_BLOCK:
                self._start[w] += NOISE_BLOCK
                self._fill(w)

    def _fill(self, w: int) -> None:
        if self.noise_std > 0.0:
            self._noise[w] = self._rngs[w].normal(0.0, self.noise_std, size=(NOISE_BLOCK, 2))
        else:
            self._noise[w] = 0.0

    def act(self, batch: CrowdBatch) -> np.ndarray:
        """(B, 2) actions for the current state of every world of ``batch``."""
        if batch.config is not self._cfg and batch.config != self._cfg:
            raise ValueError("batch.config differs from the policy's config")
        self._refill(batch)
        b = batch.num_worlds
        idx = batch.step_index - self._start
        noise = self._noise[np.arange(b), idx]
        out = np.empty((b, 2))
        behaviour_actions(
            self._prm, self.safety_space, batch.robot_position, batch.robot_velocity,
            batch.robot_theta, batch.robot_goal, batch.ped_positions, batch.ped_velocities,
            noise, out)
        return out


class EpisodeNoise:
    """The behaviour noise of episodes identified by id, for a policy in another process.

    Same stream as :class:`BehaviourPolicy` (``RandomState(seed)`` after the
    scenario's ``reset_draws``, two normals per step), keyed by episode id so a
    service that only sees state messages reproduces it exactly.
    """

    def __init__(self, noise_std: float) -> None:
        self.noise_std = float(noise_std)
        self._streams: dict[int, tuple[np.random.RandomState, int, np.ndarray]] = {}

    def _block(self, episode: int, seed: int, draws: int, step: int) -> np.ndarray:
        entry = self._streams.get(episode)
        if entry is None or step < entry[1]:
            rng = episode_rng(seed)
            rng.random_sample(draws)
            entry = (rng, -NOISE_BLOCK, np.zeros((NOISE_BLOCK, 2)))
        rng, start, block = entry
        while step >= start + NOISE_BLOCK:
            start += NOISE_BLOCK
            block = rng.normal(0.0, self.noise_std, size=(NOISE_BLOCK, 2)) if self.noise_std > 0 else np.zeros((NOISE_BLOCK, 2))
        self._streams[episode] = (rng, start, block)
        return block[step - start]

    def draw(self, episode: np.ndarray, seed: np.ndarray, reset_draws: np.ndarray, step: np.ndarray) -> np.ndarray:
        """(B, 2) noise for each row; episodes absent from this call are forgotten."""
        out = np.empty((episode.shape[0], 2))
        for i, (e, s, d, k) in enumerate(zip(episode.tolist(), seed.tolist(), reset_draws.tolist(), step.tolist())):
            out[i] = self._block(e, s, d, k)
        alive = set(episode.tolist())
        for e in [e for e in self._streams if e not in alive]:
            del self._streams[e]
        return out


def behaviour_from_state(policy: BehaviourPolicy, noise: EpisodeNoise, robot_pos: np.ndarray, robot_vel: np.ndarray,
                         robot_theta: np.ndarray, robot_goal: np.ndarray, ped_pos: np.ndarray, ped_vel: np.ndarray,
                         episode: np.ndarray, seed: np.ndarray, reset_draws: np.ndarray, step: np.ndarray) -> np.ndarray:
    """(B, 2) behaviour actions from plain state arrays (what a lockstep message carries)."""
    n = noise.draw(episode, seed, reset_draws, step)
    out = np.empty((robot_pos.shape[0], 2))
    behaviour_actions(policy._prm, policy.safety_space, np.ascontiguousarray(robot_pos), np.ascontiguousarray(robot_vel),
                      np.ascontiguousarray(robot_theta), np.ascontiguousarray(robot_goal), np.ascontiguousarray(ped_pos),
                      np.ascontiguousarray(ped_vel), n, out)
    return out
