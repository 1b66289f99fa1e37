"""ORCA (optimal reciprocal collision avoidance) for discs, following RVO2.

An independent implementation of van den Berg, Guy, Lin and Manocha,
"Reciprocal n-Body Collision Avoidance" (ISRR 2009 / STAR 70, 2011), written to
reproduce the decisions of the RVO2 C++ library (``Agent::computeNewVelocity``
and ``linearProgram1/2/3``) step for step, without obstacles.

Arithmetic: by default (``precision="float32"``) RVO2's expressions run in
single precision and give RVO2's results to the last bit on random scenes;
``precision="float64"`` is the more accurate variant. Intentional differences:

* neighbours are found by a brute-force scan in agent-index order instead of a
  k-d tree; the kept set and order (k nearest, ascending, ties after the
  existing entries) are the same except among exactly equidistant agents;
* a colliding pair with zero ``w`` (RVO2 divides by zero and yields NaN) uses
  the unit vector (1, 0) so the step stays finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

RVO_EPSILON = 1e-5
"""Parallel-line threshold of RVO2's linear programs."""

PRECISIONS = ("float64", "float32")


@dataclass(frozen=True, slots=True)
class OrcaParams:
    """RVO2 simulator settings shared by every agent of one ORCA step.

    neighbor_dist: centre distance below which another agent is a neighbour (m).
    max_neighbors: at most this many nearest neighbours give constraints.
    time_horizon: tau of the truncated velocity obstacles (s).
    time_step: simulation step; the horizon of colliding pairs (s).
    precision: "float32" (default) or "float64". float32 rounds the inputs
        and runs RVO2's expressions in single precision, reproducing RVO2's
        results to the last bit (checked against the RVO2 C++ library);
        float64 is more accurate, notably in near-degenerate linearProgram3
        cases where single precision loses all accuracy (RVO2, and float32
        here, can then even exceed the max speed).
    """

    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    time_step: float = 0.25
    precision: str = "float32"

    def __post_init__(self) -> None:
        if not self.neighbor_dist >= 0.0:
            raise ValueError(f"neighbor_dist must be >= 0, got {self.neighbor_dist!r}")
        if isinstance(self.max_neighbors, bool) or not isinstance(self.max_neighbors, int | np.integer):
            raise ValueError(f"max_neighbors must be an int, got {self.max_neighbors!r}")
        if self.max_neighbors < 0:
            raise ValueError(f"max_neighbors must be >= 0, got {self.max_neighbors!r}")
        if not self.time_horizon > 0.0:
            raise ValueError(f"time_horizon must be > 0, got {self.time_horizon!r}")
        if not self.time_step > 0.0:
            raise ValueError(f"time_step must be > 0, got {self.time_step!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {self.precision!r}")


# Lines are rows (point_x, point_y, direction_x, direction_y); the permitted
# half-plane lies to the left of the direction, as in RVO2. Every kernel works
# in the dtype of its arrays; ``c`` = (0, 0.5, 1, RVO_EPSILON) in that dtype so
# that float32 runs never promote to float64 (RVO2 is all single precision).
# Expression forms (e.g. v / s computed as v * (1 / s)) mirror RVO2's Vector2.


def constants(dtype: type[np.floating]) -> np.ndarray:
    """The ``c`` vector of the ORCA kernels for ``dtype``."""
    return np.array([0.0, 0.5, 1.0, RVO_EPSILON], dtype=dtype)


@njit(cache=True, inline="always")
def _det(ax, ay, bx, by):
    return ax * by - ay * bx


@njit(cache=True)
def _lp1(lines, line_no, radius, opt_x, opt_y, direction_opt, c):
    """Optimise on line ``line_no`` subject to lines [0, line_no) and the disc."""
    zero = c[0]
    px = lines[line_no, 0]
    py = lines[line_no, 1]
    dx = lines[line_no, 2]
    dy = lines[line_no, 3]
    dot = px * dx + py * dy
    disc = dot * dot + radius * radius - (px * px + py * py)
    if disc < zero:
        return False, zero, zero  # the max-speed disc excludes the whole line
    sq = np.sqrt(disc)
    t_left = -dot - sq
    t_right = -dot + sq
    for i in range(line_no):
        denom = _det(dx, dy, lines[i, 2], lines[i, 3])
        numer = _det(lines[i, 2], lines[i, 3], px - lines[i, 0], py - lines[i, 1])
        if abs(denom) <= c[3]:
            if numer < zero:
                return False, zero, zero  # parallel and on the forbidden side
            continue
        t = numer / denom
        if denom >= zero:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False, zero, zero
    if direction_opt:
        if opt_x * dx + opt_y * dy > zero:
            t = t_right
        else:
            t = t_left
    else:
        t = dx * (opt_x - px) + dy * (opt_y - py)
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    return True, px + t * dx, py + t * dy


@njit(cache=True)
def _lp2(lines, n_lines, radius, opt_x, opt_y, direction_opt, c):
    """Incremental 2-D LP; returns (index of the failing line or n_lines, x, y)."""
    if direction_opt:
        rx = opt_x * radius  # opt is a unit direction here
        ry = opt_y * radius
    elif opt_x * opt_x + opt_y * opt_y > radius * radius:
        inv = c[2] / np.sqrt(opt_x * opt_x + opt_y * opt_y)
        rx = opt_x * inv * radius
        ry = opt_y * inv * radius
    else:
        rx = opt_x
        ry = opt_y
    for i in range(n_lines):
        if _det(lines[i, 2], lines[i, 3], lines[i, 0] - rx, lines[i, 1] - ry) > c[0]:
            ok, nx, ny = _lp1(lines, i, radius, opt_x, opt_y, direction_opt, c)
            if not ok:
                return i, rx, ry  # keep the last feasible result, as RVO2 does
            rx = nx
            ry = ny
    return n_lines, rx, ry


@njit(cache=True)
def _lp3(lines, n_lines, num_obst_lines, begin_line, radius, rx, ry, proj, c):
    """Minimise the largest violation of lines [begin_line, n_lines) (RVO2 order)."""
    distance = c[0]
    for i in range(begin_line, n_lines):
        ix = lines[i, 0]
        iy = lines[i, 1]
        idx = lines[i, 2]
        idy = lines[i, 3]
        if _det(idx, idy, ix - rx, iy - ry) > distance:
            # Obstacle lines stay hard constraints; agent lines are projected.
            n_proj = 0
            for j in range(num_obst_lines):
                proj[n_proj, :] = lines[j, :]
                n_proj += 1
            for j in range(num_obst_lines, i):
                jdx = lines[j, 2]
                jdy = lines[j, 3]
                determinant = _det(idx, idy, jdx, jdy)
                if abs(determinant) <= c[3]:
                    if idx * jdx + idy * jdy > c[0]:
                        continue  # same direction: line j adds nothing
                    qx = c[1] * (ix + lines[j, 0])
                    qy = c[1] * (iy + lines[j, 1])
                else:
                    s = _det(jdx, jdy, ix - lines[j, 0], iy - lines[j, 1]) / determinant
                    qx = ix + s * idx
                    qy = iy + s * idy
                ux = jdx - idx
                uy = jdy - idy
                inv = c[2] / np.sqrt(ux * ux + uy * uy)
                proj[n_proj, 0] = qx
                proj[n_proj, 1] = qy
                proj[n_proj, 2] = ux * inv
                proj[n_proj, 3] = uy * inv
                n_proj += 1
            fail, nx, ny = _lp2(proj, n_proj, radius, -idy, idx, True, c)
            if fail >= n_proj:
                rx = nx
                ry = ny
            # else: floating-point trouble; RVO2 keeps the previous result.
            distance = _det(idx, idy, ix - rx, iy - ry)
    return rx, ry


@njit(cache=True)
def _agent_lines(i, pos, vel, radii, n, neighbor_dist, max_neighbors, time_horizon,
                 time_step, nb_idx, nb_dist, lines, c):
    """RVO2's computeNeighbors + the ORCA lines of agent ``i``; returns their count."""
    zero = c[0]
    # k nearest within range, sorted ascending; insertion mirrors
    # Agent::insertAgentNeighbor including the shrinking range once full.
    n_nb = 0
    range_sq = neighbor_dist * neighbor_dist
    if max_neighbors > 0:
        for j in range(n):
            if j == i:
                continue
            ddx = pos[i, 0] - pos[j, 0]
            ddy = pos[i, 1] - pos[j, 1]
            dist_sq = ddx * ddx + ddy * ddy
            if dist_sq < range_sq:
                if n_nb < max_neighbors:
                    n_nb += 1
                k = n_nb - 1
                while k != 0 and dist_sq < nb_dist[k - 1]:
                    nb_dist[k] = nb_dist[k - 1]
                    nb_idx[k] = nb_idx[k - 1]
                    k -= 1
                nb_dist[k] = dist_sq
                nb_idx[k] = j
                if n_nb == max_neighbors:
                    range_sq = nb_dist[n_nb - 1]

    inv_tau = c[2] / time_horizon
    vx = vel[i, 0]
    vy = vel[i, 1]
    for k in range(n_nb):
        j = nb_idx[k]
        rpx = pos[j, 0] - pos[i, 0]
        rpy = pos[j, 1] - pos[i, 1]
        rvx = vx - vel[j, 0]
        rvy = vy - vel[j, 1]
        dist_sq = rpx * rpx + rpy * rpy
        comb_r = radii[i] + radii[j]
        comb_r_sq = comb_r * comb_r
        if dist_sq > comb_r_sq:
            wx = rvx - inv_tau * rpx  # from cut-off centre to relative velocity
            wy = rvy - inv_tau * rpy
            w_len_sq = wx * wx + wy * wy
            dot1 = wx * rpx + wy * rpy
            if dot1 < zero and dot1 * dot1 > comb_r_sq * w_len_sq:
                # Closest boundary point is on the cut-off circle.
                w_len = np.sqrt(w_len_sq)
                inv = c[2] / w_len
                uwx = wx * inv
                uwy = wy * inv
                ldx = uwy
                ldy = -uwx
                scale = comb_r * inv_tau - w_len
                ux = scale * uwx
                uy = scale * uwy
            else:
                # Closest boundary point is on a leg of the cone.
                leg = np.sqrt(dist_sq - comb_r_sq)
                inv = c[2] / dist_sq
                if _det(rpx, rpy, wx, wy) > zero:
                    ldx = (rpx * leg - rpy * comb_r) * inv
                    ldy = (rpx * comb_r + rpy * leg) * inv
                else:
                    ldx = -(rpx * leg + rpy * comb_r) * inv
                    ldy = -(-rpx * comb_r + rpy * leg) * inv
                dot2 = rvx * ldx + rvy * ldy
                ux = dot2 * ldx - rvx
                uy = dot2 * ldy - rvy
        else:
            # Already overlapping: resolve within one time step.
            inv_dt = c[2] / time_step
            wx = rvx - inv_dt * rpx
            wy = rvy - inv_dt * rpy
            w_len = np.sqrt(wx * wx + wy * wy)
            if w_len > zero:
                inv = c[2] / w_len
                uwx = wx * inv
                uwy = wy * inv
            else:
                uwx = c[2]
                uwy = zero
            ldx = uwy
            ldy = -uwx
            scale = comb_r * inv_dt - w_len
            ux = scale * uwx
            uy = scale * uwy
        # Reciprocity: each agent takes half of the required change u.
        lines[k, 0] = vx + c[1] * ux
        lines[k, 1] = vy + c[1] * uy
        lines[k, 2] = ldx
        lines[k, 3] = ldy
    return n_nb


@njit(cache=True)
def agent_new_velocity(i, pos, vel, radii, n, pref_x, pref_y, max_speed,
                       neighbor_dist, max_neighbors, time_horizon, time_step,
                       nb_idx, nb_dist, lines, proj, c):
    """RVO2's computeNeighbors + computeNewVelocity for agent ``i`` of ``n``.

    ``pos``/``vel``/``radii`` hold all agents (rows >= n are ignored); all
    float arguments share one dtype, the dtype of the arithmetic.
    ``nb_idx``/``nb_dist`` (>= max_neighbors) and ``lines``/``proj``
    (>= max_neighbors rows, 4 columns) are scratch buffers.
    """
    n_nb = _agent_lines(i, pos, vel, radii, n, neighbor_dist, max_neighbors, time_horizon,
                        time_step, nb_idx, nb_dist, lines, c)
    num_obst_lines = 0
    fail, rx, ry = _lp2(lines, n_nb, max_speed, pref_x, pref_y, False, c)
    if fail < n_nb:
        rx, ry = _lp3(lines, n_nb, num_obst_lines, fail, max_speed, rx, ry, proj, c)
    return rx, ry


@njit(cache=True)
def _orca_all(pos, vel, pref, radii, max_speeds, prm, max_neighbors, c, out):
    # prm = (neighbor_dist, time_horizon, time_step) in the arrays' dtype.
    n = pos.shape[0]
    cap = max(max_neighbors, 1)
    nb_idx = np.empty(cap, dtype=np.int64)
    nb_dist = np.empty(cap, dtype=pos.dtype)
    lines = np.empty((cap, 4), dtype=pos.dtype)
    proj = np.empty((cap, 4), dtype=pos.dtype)
    for i in range(n):
        rx, ry = agent_new_velocity(i, pos, vel, radii, n, pref[i, 0], pref[i, 1],
                                    max_speeds[i], prm[0], max_neighbors, prm[1], prm[2],
                                    nb_idx, nb_dist, lines, proj, c)
        out[i, 0] = rx
        out[i, 1] = ry


def _as_array(name: str, a: np.ndarray, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=dtype)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _prepare(params: OrcaParams, positions: np.ndarray, velocities: np.ndarray,
             radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, type]:
    dtype = np.float32 if params.precision == "float32" else np.float64
    pos = np.ascontiguousarray(positions, dtype=dtype)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must have shape (N, 2), got {pos.shape}")
    n = pos.shape[0]
    vel = _as_array("velocities", velocities, (n, 2), dtype)
    rad = _as_array("radii", radii, (n,), dtype)
    prm = np.array([params.neighbor_dist, params.time_horizon, params.time_step], dtype=dtype)
    return pos, vel, rad, prm, dtype


@njit(cache=True)
def _lines_of(i, pos, vel, radii, prm, max_neighbors, c, nb_idx, nb_dist, lines):
    return _agent_lines(i, pos, vel, radii, pos.shape[0], prm[0], max_neighbors, prm[1],
                        prm[2], nb_idx, nb_dist, lines, c)


def orca_lines(
    index: int,
    positions: np.ndarray,
    velocities: np.ndarray,
    radii: np.ndarray,
    params: OrcaParams,
) -> tuple[np.ndarray, np.ndarray]:
    """Neighbours and ORCA half-planes of agent ``index`` (inspection, tests).

    Returns:
        (neighbour indices (k,), nearest first; lines (k, 4) float64 rows
        (point_x, point_y, direction_x, direction_y)). A velocity v satisfies
        line j when det(direction_j, point_j - v) <= 0 (v on its left).
    """
    pos, vel, rad, prm, dtype = _prepare(params, positions, velocities, radii)
    if not 0 <= index < pos.shape[0]:
        raise ValueError(f"index must be in [0, {pos.shape[0]}), got {index}")
    cap = max(int(params.max_neighbors), 1)
    nb_idx = np.empty(cap, dtype=np.int64)
    nb_dist = np.empty(cap, dtype=dtype)
    lines = np.empty((cap, 4), dtype=dtype)
    k = _lines_of(index, pos, vel, rad, prm, int(params.max_neighbors), constants(dtype),
                  nb_idx, nb_dist, lines)
    return nb_idx[:k].copy(), lines[:k].astype(np.float64)


def orca_step(
    positions: np.ndarray,
    velocities: np.ndarray,
    pref_velocities: np.ndarray,
    radii: np.ndarray,
    max_speeds: np.ndarray,
    params: OrcaParams,
) -> np.ndarray:
    """One synchronous ORCA step for N disc agents (RVO2 ``doStep`` velocities).

    Every new velocity is computed from the same current state, as RVO2 does
    before it moves any agent; positions are not advanced here.

    Args:
        positions: (N, 2) agent centres (m).
        velocities: (N, 2) current velocities (m/s).
        pref_velocities: (N, 2) preferred velocities (m/s).
        radii: (N,) radii used by ORCA (m), already including any margin.
        max_speeds: (N,) speed limits (m/s).
        params: neighbourhood, horizon, time step and arithmetic precision.

    Returns:
        (N, 2) float64 new velocities. With ``precision="float32"`` inputs are
        rounded to float32 and the arithmetic is single precision, like RVO2.
    """
    pos, vel, rad, prm, dtype = _prepare(params, positions, velocities, radii)
    n = pos.shape[0]
    pref = _as_array("pref_velocities", pref_velocities, (n, 2), dtype)
    vmax = _as_array("max_speeds", max_speeds, (n,), dtype)
    out = np.empty((n, 2), dtype=dtype)
    _orca_all(pos, vel, pref, rad, vmax, prm, int(params.max_neighbors), constants(dtype), out)
    return out.astype(np.float64)
