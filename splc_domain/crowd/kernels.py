"""Numba kernels stepping and observing B crowd worlds at once.

State arrays (B worlds, N pedestrians): robot_pos/robot_vel/robot_goal (B, 2),
robot_theta (B,), ped_pos/ped_vel/ped_goal (B, N, 2), global_time (B,),
step_index (B,). Scalar settings travel in one float64 vector ``prm`` (see
:func:`pack_params`) to keep the dispatch cost of a call low.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import HOLONOMIC_MAX, CrowdConfig
from .orca import RVO_EPSILON, agent_new_velocity

# Outcome codes (mirrored by batch.Outcome).
RUNNING = 0
SUCCESS = 1
COLLISION = 2
TIMEOUT = 3

(P_PED_R, P_ROBOT_R, P_PED_VPREF, P_ROBOT_VPREF, P_DT, P_TIME_LIMIT, P_DISCOMFORT,
 P_SUCCESS, P_COLLISION, P_DFACTOR, P_NB_DIST, P_MAX_NB, P_TAU, P_MARGIN,
 P_UNICYCLE, P_VISIBLE, P_DYNAMIC, P_F32, P_OMEGA_MAX, P_ACCEL_MAX, P_WHEEL_SEP, P_STOP_CLEARANCE,
 P_ROBOT_BERTH) = range(23)
N_PARAMS = 23

TWO_PI = 2.0 * math.pi


def pack_params(cfg: CrowdConfig) -> np.ndarray:
    """The ``prm`` vector of a config."""
    p = np.zeros(N_PARAMS, dtype=np.float64)
    p[P_PED_R] = cfg.ped_radius
    p[P_ROBOT_R] = cfg.robot_radius
    p[P_PED_VPREF] = cfg.ped_v_pref
    p[P_ROBOT_VPREF] = cfg.robot_v_pref
    p[P_DT] = cfg.dt
    p[P_TIME_LIMIT] = cfg.time_limit
    p[P_DISCOMFORT] = cfg.discomfort_dist
    p[P_SUCCESS] = cfg.success_reward
    p[P_COLLISION] = cfg.collision_penalty
    p[P_DFACTOR] = cfg.discomfort_factor
    p[P_NB_DIST] = cfg.orca_neighbor_dist
    p[P_MAX_NB] = cfg.orca_max_neighbors
    p[P_TAU] = cfg.orca_time_horizon
    p[P_MARGIN] = cfg.orca_radius_margin
    p[P_UNICYCLE] = 1.0 if cfg.kinematics == "unicycle" else 0.0
    p[P_VISIBLE] = 1.0 if cfg.robot_visible else 0.0
    p[P_DYNAMIC] = 1.0 if cfg.goal_mode == "dynamic" else 0.0
    p[P_F32] = 1.0 if cfg.orca_precision == "float32" else 0.0
    p[P_OMEGA_MAX] = cfg.robot_omega_max
    p[P_ACCEL_MAX] = 0.0 if cfg.robot_accel_max is None else cfg.robot_accel_max  # 0: no limit
    p[P_WHEEL_SEP] = 0.0 if cfg.robot_wheel_separation is None else cfg.robot_wheel_separation  # 0: a point unicycle
    p[P_STOP_CLEARANCE] = -1.0 if cfg.robot_stop_clearance is None else cfg.robot_stop_clearance  # < 0: no governor
    p[P_ROBOT_BERTH] = cfg.ped_robot_berth
    return p


def follow_params(cfg: CrowdConfig) -> np.ndarray:
    """The ``prm`` of a world whose robot is driven from outside (an emulated or a real base): its measured
    velocity is stepped as it is, with no action bound and no acceleration, wheel or governor rule of the
    world's robot model, because the base and the robot path around it already obeyed their own."""
    p = pack_params(cfg)
    p[P_ROBOT_VPREF] = p[P_OMEGA_MAX] = np.inf
    p[P_ACCEL_MAX] = p[P_WHEEL_SEP] = 0.0
    p[P_STOP_CLEARANCE] = -1.0
    return p


@njit(cache=True, inline="always")
def governor_stops(prm, robot_pos, ped_pos, b):
    """Whether world ``b``'s safety governor stops the robot now: a pedestrian's clearance (the gap between
    the two discs) is below ``robot_stop_clearance`` (``splc_domain.control.governor``'s stop radius)."""
    stop = prm[P_STOP_CLEARANCE]
    if stop < 0.0:
        return False
    reach = stop + prm[P_ROBOT_R] + prm[P_PED_R]
    for i in range(ped_pos.shape[1]):
        dx = ped_pos[b, i, 0] - robot_pos[b, 0]
        dy = ped_pos[b, i, 1] - robot_pos[b, 1]
        if dx * dx + dy * dy < reach * reach:
            return True
    return False


@njit(cache=True, inline="always")
def unicycle_command(prm, a0, a1, speed, stopped):
    """(v, omega) a unicycle robot moving at ``speed`` executes for the action (a0, a1).

    v within [0, robot_v_pref] and omega within +-robot_omega_max; on a
    differential drive (``robot_wheel_separation``) both scaled down together
    so that neither wheel exceeds the top speed (the curvature kept, as the
    Create 3 and the emulator do); ``stopped`` (the governor's stop) commands
    (0, 0); then, with an acceleration limit, v within ``speed +- accel * dt``.
    The behaviour policy's and the world's bounds are this one function.
    """
    v_max = prm[P_ROBOT_VPREF]
    v = min(max(a0, 0.0), v_max)
    w = min(max(a1, -prm[P_OMEGA_MAX]), prm[P_OMEGA_MAX])
    half = w * prm[P_WHEEL_SEP] / 2.0
    peak = max(abs(v - half), abs(v + half))
    if peak > v_max:
        v = v * v_max / peak
        w = w * v_max / peak
    if stopped:
        v = 0.0
        w = 0.0
    accel = prm[P_ACCEL_MAX]
    if accel > 0.0:
        room = accel * prm[P_DT]
        v = min(max(v, speed - room), speed + room)
    return v, w


@njit(cache=True, inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True, inline="always")
def _py_mod_2pi(a):
    # Python's float ``a % (2*pi)`` (CrowdNav's heading wrap), bit for bit.
    # (numba's float ``%`` follows CPython's fmod-and-adjust semantics).
    return a % TWO_PI


@njit(cache=True, inline="always")
def wrap_pi(a):
    """Angle in [-pi, pi)."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@njit(cache=True, inline="always")
def _point_to_segment_dist(x1, y1, x2, y2, x3, y3):
    # Distance from (x3, y3) to the segment (x1, y1)-(x2, y2), as CrowdNav's utils.
    px = x2 - x1
    py = y2 - y1
    if px == 0.0 and py == 0.0:
        return math.sqrt((x3 - x1) ** 2 + (y3 - y1) ** 2)
    u = ((x3 - x1) * px + (y3 - y1) * py) / (px * px + py * py)
    if u > 1.0:
        u = 1.0
    elif u < 0.0:
        u = 0.0
    x = x1 + u * px
    y = y1 + u * py
    return math.sqrt((x - x3) ** 2 + (y - y3) ** 2)


@njit(cache=True)
def _orca_consts(prm, max_speed, c, sc):
    # c = (0, 0.5, 1, eps) and sc = (neighbor_dist, tau, dt, max_speed) in the ORCA dtype.
    c[0] = 0.0
    c[1] = 0.5
    c[2] = 1.0
    c[3] = RVO_EPSILON
    sc[0] = prm[P_NB_DIST]
    sc[1] = prm[P_TAU]
    sc[2] = prm[P_DT]
    sc[3] = max_speed


@njit(cache=True)
def _ped_orca(prm, ped_pos, ped_vel, ped_goal, robot_pos, robot_vel, apos, avel, arad, c, sc, new_vel):
    # Pedestrian ORCA of every world; the scratch arrays' dtype is the arithmetic's.
    n_worlds = ped_pos.shape[0]
    n = ped_pos.shape[1]
    na = n + 1 if prm[P_VISIBLE] != 0.0 else n
    max_nb = int(prm[P_MAX_NB])
    cap = max(max_nb, 1)
    nb_idx = np.empty(cap, dtype=np.int64)
    nb_dist = np.empty(cap, dtype=apos.dtype)
    lines = np.empty((cap, 4), dtype=apos.dtype)
    proj = np.empty((cap, 4), dtype=apos.dtype)
    pref = np.empty(2, dtype=apos.dtype)
    for k in range(n):
        arad[k] = prm[P_PED_R] + prm[P_MARGIN]
    arad[n] = prm[P_ROBOT_R] + prm[P_MARGIN] + prm[P_ROBOT_BERTH]  # the robot, used only when visible
    for b in range(n_worlds):
        for k in range(n):
            apos[k, 0] = ped_pos[b, k, 0]
            apos[k, 1] = ped_pos[b, k, 1]
            avel[k, 0] = ped_vel[b, k, 0]
            avel[k, 1] = ped_vel[b, k, 1]
        apos[n, 0] = robot_pos[b, 0]
        apos[n, 1] = robot_pos[b, 1]
        avel[n, 0] = robot_vel[b, 0]
        avel[n, 1] = robot_vel[b, 1]
        for i in range(n):
            # Preferred velocity = displacement to the goal, unit-capped (CrowdNav).
            gx = ped_goal[b, i, 0] - ped_pos[b, i, 0]
            gy = ped_goal[b, i, 1] - ped_pos[b, i, 1]
            sp = math.sqrt(gx * gx + gy * gy)
            if sp > 1.0:
                gx /= sp
                gy /= sp
            pref[0] = gx
            pref[1] = gy
            vx, vy = agent_new_velocity(i, apos, avel, arad, na, pref[0], pref[1], sc[3],
                                        sc[0], max_nb, sc[1], sc[2], nb_idx, nb_dist,
                                        lines, proj, c)
            new_vel[b, i, 0] = vx
            new_vel[b, i, 1] = vy


@njit(cache=True)
def ped_velocities(prm, ped_pos, ped_vel, ped_goal, robot_pos, robot_vel, new_vel):
    """New ORCA velocities (B, N, 2) of all pedestrians from the current state."""
    n = ped_pos.shape[1]
    if prm[P_F32] != 0.0:
        c = np.empty(4, dtype=np.float32)
        sc = np.empty(4, dtype=np.float32)
        _orca_consts(prm, prm[P_PED_VPREF], c, sc)
        _ped_orca(prm, ped_pos, ped_vel, ped_goal, robot_pos, robot_vel,
                  np.empty((n + 1, 2), dtype=np.float32), np.empty((n + 1, 2), dtype=np.float32),
                  np.empty(n + 1, dtype=np.float32), c, sc, new_vel)
    else:
        c = np.empty(4)
        sc = np.empty(4)
        _orca_consts(prm, prm[P_PED_VPREF], c, sc)
        _ped_orca(prm, ped_pos, ped_vel, ped_goal, robot_pos, robot_vel,
                  np.empty((n + 1, 2)), np.empty((n + 1, 2)), np.empty(n + 1), c, sc, new_vel)


@njit(cache=True)
def step_worlds(prm, actions, robot_pos, robot_vel, robot_theta, robot_goal,
                ped_pos, ped_vel, ped_goal, global_time, step_index,
                reward, outcome, danger, dmin, at_goal):
    """Advance every world one step in place; returns how many peds reached goals.

    Order as CrowdNav's ``CrowdSim.step``: pedestrian ORCA velocities from the
    current state; robot-pedestrian sweep test with the robot's action and the
    pedestrians' *current* velocities; outcome (timeout > collision > goal >
    danger > nothing); then everyone moves and time advances.
    """
    n_worlds = ped_pos.shape[0]
    n = ped_pos.shape[1]
    ped_r = prm[P_PED_R]
    robot_r = prm[P_ROBOT_R]
    dt = prm[P_DT]
    unicycle = prm[P_UNICYCLE] != 0.0
    dynamic = prm[P_DYNAMIC] != 0.0
    new_vel = np.empty((n_worlds, n, 2))
    # 1. Pedestrian ORCA for all worlds.
    ped_velocities(prm, ped_pos, ped_vel, ped_goal, robot_pos, robot_vel, new_vel)
    n_at_goal = 0
    for b in range(n_worlds):
        # 2. Robot velocity over this step.
        v = 0.0
        if unicycle:
            speed = math.sqrt(robot_vel[b, 0] * robot_vel[b, 0] + robot_vel[b, 1] * robot_vel[b, 1])
            v, w = unicycle_command(prm, actions[b, 0], actions[b, 1], speed, governor_stops(prm, robot_pos, ped_pos, b))
            heading = robot_theta[b] + w * dt
            rvx = math.cos(heading) * v
            rvy = math.sin(heading) * v
        else:
            rvx = _clip(actions[b, 0], -HOLONOMIC_MAX, HOLONOMIC_MAX)
            rvy = _clip(actions[b, 1], -HOLONOMIC_MAX, HOLONOMIC_MAX)
            heading = robot_theta[b]
        # 3. Sweep test: relative motion from the pre-step positions.
        collision = False
        dm = np.inf
        for i in range(n):
            px = ped_pos[b, i, 0] - robot_pos[b, 0]
            py = ped_pos[b, i, 1] - robot_pos[b, 1]
            ex = px + (ped_vel[b, i, 0] - rvx) * dt
            ey = py + (ped_vel[b, i, 1] - rvy) * dt
            d = _point_to_segment_dist(px, py, ex, ey, 0.0, 0.0) - ped_r - robot_r
            if d < 0.0:
                collision = True
            if d < dm:
                dm = d
        ex = robot_pos[b, 0] + rvx * dt
        ey = robot_pos[b, 1] + rvy * dt
        dgx = ex - robot_goal[b, 0]
        dgy = ey - robot_goal[b, 1]
        reached = math.sqrt(dgx * dgx + dgy * dgy) < robot_r
        # 4. Outcome in the reference's priority order.
        danger[b] = False
        if global_time[b] >= prm[P_TIME_LIMIT] - 1.0:
            reward[b] = 0.0
            outcome[b] = TIMEOUT
        elif collision:
            reward[b] = prm[P_COLLISION]
            outcome[b] = COLLISION
        elif reached:
            reward[b] = prm[P_SUCCESS]
            outcome[b] = SUCCESS
        elif dm < prm[P_DISCOMFORT]:
            reward[b] = (dm - prm[P_DISCOMFORT]) * prm[P_DFACTOR] * dt
            outcome[b] = RUNNING
            danger[b] = True
        else:
            reward[b] = 0.0
            outcome[b] = RUNNING
        dmin[b] = dm
        # 5. Move everyone.
        robot_pos[b, 0] = ex
        robot_pos[b, 1] = ey
        if unicycle:
            th = _py_mod_2pi(heading)
            robot_theta[b] = th
            robot_vel[b, 0] = v * math.cos(th)
            robot_vel[b, 1] = v * math.sin(th)
        else:
            robot_vel[b, 0] = rvx
            robot_vel[b, 1] = rvy
        for i in range(n):
            ped_pos[b, i, 0] = ped_pos[b, i, 0] + new_vel[b, i, 0] * dt
            ped_pos[b, i, 1] = ped_pos[b, i, 1] + new_vel[b, i, 1] * dt
            ped_vel[b, i, 0] = new_vel[b, i, 0]
            ped_vel[b, i, 1] = new_vel[b, i, 1]
            flag = False
            if dynamic:
                gx = ped_pos[b, i, 0] - ped_goal[b, i, 0]
                gy = ped_pos[b, i, 1] - ped_goal[b, i, 1]
                flag = math.sqrt(gx * gx + gy * gy) < ped_r
            at_goal[b, i] = flag
            if flag:
                n_at_goal += 1
        global_time[b] += dt
        step_index[b] += 1
    return n_at_goal


@njit(cache=True)
def observe_worlds(prm, robot_pos, robot_vel, robot_theta, robot_goal, ped_pos, ped_vel, out):
    """Robot-centric joint state, 13 features per pedestrian (CrowdNav rotate).

    Row i: [dg, v_pref, theta, r, vx, vy, px1, py1, vx1, vy1, r1, da, r + r1],
    +x pointing from the robot to its goal (rot = atan2(gy - py, gx - px));
    theta = 0 for holonomic robots, else heading - rot, unwrapped like CrowdNav.
    """
    n_worlds = ped_pos.shape[0]
    n = ped_pos.shape[1]
    robot_r = prm[P_ROBOT_R]
    ped_r = prm[P_PED_R]
    unicycle = prm[P_UNICYCLE] != 0.0
    for b in range(n_worlds):
        rx = robot_pos[b, 0]
        ry = robot_pos[b, 1]
        dx = robot_goal[b, 0] - rx
        dy = robot_goal[b, 1] - ry
        rot = math.atan2(dy, dx)
        c = math.cos(rot)
        s = math.sin(rot)
        dg = math.sqrt(dx * dx + dy * dy)
        vx = robot_vel[b, 0] * c + robot_vel[b, 1] * s
        vy = robot_vel[b, 1] * c - robot_vel[b, 0] * s
        theta = robot_theta[b] - rot if unicycle else 0.0
        for i in range(n):
            hx = ped_pos[b, i, 0] - rx
            hy = ped_pos[b, i, 1] - ry
            hvx = ped_vel[b, i, 0]
            hvy = ped_vel[b, i, 1]
            o = 13 * i
            out[b, o + 0] = dg
            out[b, o + 1] = prm[P_ROBOT_VPREF]
            out[b, o + 2] = theta
            out[b, o + 3] = robot_r
            out[b, o + 4] = vx
            out[b, o + 5] = vy
            out[b, o + 6] = hx * c + hy * s
            out[b, o + 7] = hy * c - hx * s
            out[b, o + 8] = hvx * c + hvy * s
            out[b, o + 9] = hvy * c - hvx * s
            out[b, o + 10] = ped_r
            out[b, o + 11] = math.sqrt(hx * hx + hy * hy)
            out[b, o + 12] = robot_r + ped_r
