"""ORCA: LP optimality, minimax fallback, speed bound, neighbours, RVO2 agreement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from splc_domain.crowd.orca import OrcaParams, orca_lines, orca_step

pytestmark = pytest.mark.unit

DATA = Path(__file__).parent / "data"
F64 = OrcaParams(precision="float64")


def violations(lines: np.ndarray, v: np.ndarray) -> np.ndarray:
    """det(direction, point - v) per line; <= 0 means satisfied (RVO2's test)."""
    return lines[:, 2] * (lines[:, 1] - v[1]) - lines[:, 3] * (lines[:, 0] - v[0])


def closest_feasible(lines: np.ndarray, pref: np.ndarray, vmax: float) -> np.ndarray | None:
    """Exact closest point to ``pref`` in {half-planes} ∩ disc, by enumerating the
    finitely many candidates an optimum can be (interior, one line, the circle,
    line∩circle, line∩line); None when the region is empty."""
    cands = [pref, pref * vmax / max(np.linalg.norm(pref), 1e-300)]
    for p0x, p0y, dx, dy in lines:
        p0, d = np.array([p0x, p0y]), np.array([dx, dy])
        cands.append(p0 + d * (d @ (pref - p0)))
        b = p0 @ d
        disc = b * b - (p0 @ p0 - vmax * vmax)
        if disc >= 0:
            cands += [p0 + d * (-b - np.sqrt(disc)), p0 + d * (-b + np.sqrt(disc))]
    for i in range(len(lines)):
        for j in range(i):
            a = np.array([[lines[i, 2], -lines[j, 2]], [lines[i, 3], -lines[j, 3]]])
            if abs(np.linalg.det(a)) > 1e-12:
                t = np.linalg.solve(a, lines[j, :2] - lines[i, :2])
                cands.append(lines[i, :2] + t[0] * lines[i, 2:])
    best, best_d = None, np.inf
    for c in cands:
        ok = np.linalg.norm(c) <= vmax + 1e-9 and (len(lines) == 0 or violations(lines, c).max() <= 1e-9)
        if ok and np.linalg.norm(c - pref) < best_d:
            best, best_d = c, np.linalg.norm(c - pref)
    return best


def minimax_bounds(lines: np.ndarray, vmax: float, sides: int = 360) -> tuple[float, float]:
    """min over |v| <= vmax of the largest violation, bracketed by LPs over the
    circumscribed (lower bound) and inscribed (upper bound) regular polygons."""
    ang = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    normals = np.stack([np.cos(ang), np.sin(ang)], 1)
    # violation_i(v) = d_y v_x - d_x v_y + (d_x p_y - d_y p_x) <= t
    a_lines = np.stack([lines[:, 3], -lines[:, 2], -np.ones(len(lines))], 1)
    b_lines = lines[:, 3] * lines[:, 0] - lines[:, 2] * lines[:, 1]
    out = []
    for radius in (vmax / np.cos(np.pi / sides), vmax):
        a_poly = np.hstack([normals, np.zeros((sides, 1))])
        res = linprog([0, 0, 1], A_ub=np.vstack([a_lines, a_poly]),
                      b_ub=np.concatenate([b_lines, np.full(sides, radius * np.cos(np.pi / sides))]),
                      bounds=[(None, None)] * 3, method="highs")
        assert res.status == 0
        out.append(res.fun)
    return out[0], out[1]


def random_scene(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    n = int(rng.integers(2, 13))
    box = rng.uniform(0.5, 4.0)
    return (rng.uniform(-box, box, (n, 2)), rng.normal(0, 0.8, (n, 2)), rng.normal(0, 1.0, (n, 2)),
            rng.uniform(0.1, 0.5, n), rng.uniform(0.3, 2.0, n))


def test_feasible_optimal_and_infeasible_minimax() -> None:
    rng = np.random.default_rng(7)
    n_feasible = n_infeasible = 0
    for _ in range(250):
        pos, vel, pref, rad, vmax = random_scene(rng)
        params = OrcaParams(max_neighbors=int(rng.integers(1, 11)), precision="float64")
        new = orca_step(pos, vel, pref, rad, vmax, params)
        for i in range(len(pos)):
            _, lines = orca_lines(i, pos, vel, rad, params)
            assert np.linalg.norm(new[i]) <= vmax[i] + 1e-9
            best = closest_feasible(lines, pref[i], vmax[i])
            if best is not None:
                n_feasible += 1
                if len(lines):
                    assert violations(lines, new[i]).max() <= 1e-6
                np.testing.assert_allclose(new[i], best, atol=1e-6)
            else:
                n_infeasible += 1
                lo, hi = minimax_bounds(lines, vmax[i])
                worst = violations(lines, new[i]).max()
                assert lo - 1e-7 <= worst <= hi + 1e-7
    assert n_feasible > 500 and n_infeasible > 50  # both regimes were exercised


def test_float32_tracks_float64_on_typical_scenes() -> None:
    rng = np.random.default_rng(3)
    errs = []
    for _ in range(200):
        pos, vel, pref, rad, vmax = random_scene(rng)
        a = orca_step(pos, vel, pref, rad, vmax, OrcaParams(precision="float32"))
        b = orca_step(pos, vel, pref, rad, vmax, F64)
        errs.append(np.abs(a - b).max())
    assert np.median(errs) < 1e-6


def test_matches_rvo2_bit_for_bit() -> None:
    # Velocities from the RVO2 C++ library (pyrvo 0.4.3) on random scenes,
    # including RVO2's single-precision breakdowns in linearProgram3.
    g = np.load(DATA / "rvo2_golden.npz")
    start = 0
    for n, (nd, mn, tau, dt) in zip(g["counts"], g["params"], strict=True):
        sl = slice(start, start + n)
        start += n
        params = OrcaParams(neighbor_dist=nd, max_neighbors=int(mn), time_horizon=tau, time_step=dt)
        got = orca_step(g["pos"][sl], g["vel"][sl], g["pref"][sl], g["rad"][sl], g["vmax"][sl], params)
        np.testing.assert_array_equal(got, g["out"][sl])


def vo_boundary(p: np.ndarray, big_r: float, tau: float, m: int = 20000) -> np.ndarray:
    """Dense samples of the boundary of {v : exists t in (0, tau]: |v t - p| < R}:
    the far arc of the cut-off circle (centre p/tau, radius R/tau) and both legs."""
    dist = np.linalg.norm(p)
    half = np.arcsin(big_r / dist)
    base = np.arctan2(p[1], p[0])
    pts = []
    for side in (-1.0, 1.0):
        leg_dir = np.array([np.cos(base + side * half), np.sin(base + side * half)])
        leg_len = np.sqrt(dist**2 - big_r**2)
        s = np.linspace(leg_len / tau, leg_len / tau + 20.0, m)
        pts.append(s[:, None] * leg_dir)
    ang = np.linspace(base + np.pi / 2 - half, base + 3 * np.pi / 2 + half, m)
    pts.append(p / tau + big_r / tau * np.stack([np.cos(ang), np.sin(ang)], 1))
    return np.concatenate(pts)


def test_half_plane_is_the_smallest_escape_shared_half_and_half() -> None:
    rng = np.random.default_rng(11)
    tau, dt = 5.0, 0.25
    for _ in range(60):
        rad = rng.uniform(0.1, 0.5, 2)
        big_r = rad.sum()
        colliding = rng.random() < 0.3
        dist = rng.uniform(0.2, 0.95) * big_r if colliding else rng.uniform(1.05, 6.0) * big_r
        a = rng.uniform(0, 2 * np.pi)
        pos = np.array([[0.0, 0.0], [dist * np.cos(a), dist * np.sin(a)]])
        vel = rng.normal(0, 1.0, (2, 2))
        _, lines = orca_lines(0, pos, vel, rad, OrcaParams(time_horizon=tau, time_step=dt,
                                                           precision="float64"))
        u = 2 * (lines[0, :2] - vel[0])  # RVO2: point = v_A + u / 2
        v_rel = vel[0] - vel[1]
        rel = pos[1] - pos[0]
        assert abs(lines[0, 2:] @ u) <= 1e-9 * max(1.0, np.linalg.norm(u))  # line ⟂ u
        if colliding:
            # Time step as horizon: v_rel + u lands on the circle (rel/dt, R/dt).
            assert np.linalg.norm(v_rel + u - rel / dt) == pytest.approx(big_r / dt, abs=1e-9)
            continue
        boundary = vo_boundary(rel, big_r, tau)
        assert np.linalg.norm(u) == pytest.approx(np.linalg.norm(boundary - v_rel, axis=1).min(),
                                                   abs=2e-3)
        # Permitted side of v_A + u/2 = the VO's outward normal at v_rel + u.
        if np.linalg.norm(u) > 1e-6:
            n_out = u / np.linalg.norm(u)
            inside = np.min(np.linalg.norm(np.linspace(1e-9, tau, 4001)[:, None] * v_rel - rel,
                                           axis=1)) < big_r
            n_out = n_out if inside else -n_out
            assert violations(lines, vel[0] + u / 2 + 1e-3 * n_out)[0] <= 0
            assert violations(lines, vel[0] + u / 2 - 1e-3 * n_out)[0] > 0


def test_neighbours_capped_sorted_and_ties_after_existing() -> None:
    # Agent 0 at the origin; 1-4 at distance 1 (a tie), 5 at 0.5, 6 at 2, 7 out of range.
    pos = np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1], [0.5, 0], [2, 0], [11, 0]], float)
    vel = np.zeros_like(pos)
    rad = np.full(len(pos), 0.1)
    nb, lines = orca_lines(0, pos, vel, rad, OrcaParams(max_neighbors=10))
    assert nb.tolist() == [5, 1, 2, 3, 4, 6]  # 7 is beyond neighbor_dist
    assert lines.shape == (6, 4)
    nb, _ = orca_lines(0, pos, vel, rad, OrcaParams(max_neighbors=3))
    assert nb.tolist() == [5, 1, 2]  # once full, an equal distance is not "closer"
    nb, _ = orca_lines(0, pos, vel, rad, OrcaParams(neighbor_dist=1.0))
    assert nb.tolist() == [5]  # strict distSq < rangeSq
    nb, lines = orca_lines(0, pos, vel, rad, OrcaParams(max_neighbors=0))
    assert nb.size == 0 and lines.shape == (0, 4)
    # With no neighbours the result is the preferred velocity clipped to the disc.
    out = orca_step(pos[:1], vel[:1], np.array([[3.0, 4.0]]), rad[:1], np.array([1.0]), F64)
    np.testing.assert_allclose(out[0], [0.6, 0.8])


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_antipodal_circle_of_20_reaches_goals_without_contact(precision: str, seed: int) -> None:
    # A perfectly symmetric ring deadlocks; a 1 mm jitter breaks the symmetry.
    # ORCA lets discs penetrate a little in the infeasible centre crush at
    # dt = 0.25 (RVO2 too: ~0.55 m for 2r = 0.6), so the agents plan with a
    # 0.05 m safety margin, like CrowdNav's safety_space; the check uses r = 0.3.
    n, r, big_r, dt = 20, 0.3, 5.0, 0.25
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(n) / n
    start = big_r * np.stack([np.cos(ang), np.sin(ang)], 1)
    pos, goal = start + rng.uniform(-1e-3, 1e-3, (n, 2)), -start
    vel = np.zeros((n, 2))
    params = OrcaParams(neighbor_dist=10.0, max_neighbors=10, time_horizon=5.0, time_step=dt,
                        precision=precision)
    closest = np.inf
    for _ in range(200):
        d = goal - pos
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        pref = np.where(norm > 1, d / norm, d)
        vel = orca_step(pos, vel, pref, np.full(n, r + 0.05), np.ones(n), params)
        pos = pos + vel * dt
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(n) * 1e9
        closest = min(closest, gaps.min())
        if np.linalg.norm(goal - pos, axis=1).max() < r:
            break
    assert np.linalg.norm(goal - pos, axis=1).max() < r
    assert closest >= 2 * r


def test_orca_params_validation() -> None:
    with pytest.raises(ValueError, match="max_neighbors"):
        OrcaParams(max_neighbors=-1)
    with pytest.raises(ValueError, match="time_horizon"):
        OrcaParams(time_horizon=0.0)
    with pytest.raises(ValueError, match="precision"):
        OrcaParams(precision="float16")
    with pytest.raises(ValueError, match="velocities"):
        orca_step(np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((3, 2)), np.ones(3), np.ones(3), F64)
