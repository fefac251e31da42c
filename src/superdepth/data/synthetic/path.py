"""The route the rig drives: a random walk over the city's junctions, smoothed into a drivable path.

The vehicle keeps to the right lane, turns at junctions on circular arcs, wanders gently within its
lane, and pitches and rolls slightly. Poses are vehicle-to-world 4x4 matrices; the vehicle frame is
x forward, y left, z up, with its origin on the ground below the lidar.

Two kinds of drive (vehicle_path picks by drive index):
- drive_path, the short depth drives: about 1 m per frame, slowing a little ahead of turns.
- long_drive_path, the long odometry drives (generator 1.3): a planned speed profile, as a car in town drives
  it: cruise speeds of 6-15 m/s per stretch between junctions, turns taken at <= 2.5 m/s^2 lateral
  acceleration (~3.5 m/s on the 5 m right-turn radius, ~4.7 m/s on the 9 m left-turn one), stops of 2-5 s at
  about one junction in four and the odd mid-block crossing, accelerating at <= 2 m/s^2 and braking at
  <= 3 m/s^2: 0 to 1.5 m per frame. Up to 1.2 the long drives used drive_path, whose near-constant 1 m per
  frame let a constant-velocity guess score well on odometry; now frame-to-frame motion must be estimated.
"""

from __future__ import annotations

import numpy as np

from .scene import BLOCK_PITCH, LANE_OFFSET

FRAME_RATE_HZ = 10.0
MEAN_STEP_M = 1.0  # about 36 km/h at 10 Hz, as in KITTI's residential drives
RIGHT_TURN_RADIUS = 5.0
LEFT_TURN_RADIUS = 9.0

# Each drive lives in its own district of the city, far enough from the others that drives never
# see the same buildings: train, validation and test scenes are disjoint.
DISTRICT_SPACING_BLOCKS = 200


def _route_nodes(
    rng: np.random.Generator, start: tuple[int, int], n_segments: int, straight_weight: float = 0.5
) -> np.ndarray:
    """Junction indices (n_segments + 1, 2) of a self-avoiding walk that starts heading east; at each
    junction straight on weighs `straight_weight`, each turn half the rest."""
    directions = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    turn_weight = (1.0 - straight_weight) / 2.0
    heading = 0
    node = start
    nodes = [node]
    visited = {node}
    for _ in range(n_segments):
        options = [(heading, straight_weight), ((heading + 1) % 4, turn_weight), ((heading - 1) % 4, turn_weight)]
        order = rng.permutation(3)
        weights = np.array([options[k][1] for k in order])
        # Pick by the weights, but never revisit a junction (no loops, so each block is seen once).
        picks = [options[k][0] for k in order[np.argsort(-weights * rng.random(3))]]
        for h in picks:
            nxt = (node[0] + directions[h][0], node[1] + directions[h][1])
            if nxt not in visited:
                break
        else:
            h = picks[0]
            nxt = (node[0] + directions[h][0], node[1] + directions[h][1])
        heading, node = h, nxt
        nodes.append(node)
        visited.add(node)
    return np.array(nodes)


def _lane_polyline(nodes: np.ndarray, arc_points: int = 24) -> np.ndarray:
    """Dense (M, 2) points of the right-lane path through the junction nodes, corners filleted by
    circular arcs drawn as polylines of `arc_points` points."""
    centre = nodes * BLOCK_PITCH
    dirs = np.diff(centre, axis=0)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    right = np.stack([dirs[:, 1], -dirs[:, 0]], axis=1)
    points = [centre[0] + LANE_OFFSET * right[0]]
    for k in range(1, len(centre) - 1):
        d1, d2 = dirs[k - 1], dirs[k]
        cross = d1[0] * d2[1] - d1[1] * d2[0]
        if abs(cross) < 0.5:  # straight on
            continue
        corner = centre[k] + LANE_OFFSET * (right[k - 1] + right[k])
        radius = LEFT_TURN_RADIUS if cross > 0 else RIGHT_TURN_RADIUS
        start = corner - d1 * radius
        arc_centre = start + d2 * radius
        a0 = np.arctan2(*(start - arc_centre)[::-1])
        angles = a0 + np.sign(cross) * np.linspace(0.0, np.pi / 2, arc_points)
        points.append(start)
        points.extend(arc_centre + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1))
    points.append(centre[-1] + LANE_OFFSET * right[-1])
    # Resample the polyline every 5 cm so that arc length is well defined.
    poly = np.array(points)
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    poly = poly[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    fine = np.arange(0.0, s[-1], 0.05)
    return np.stack([np.interp(fine, s, poly[:, 0]), np.interp(fine, s, poly[:, 1])], axis=1)


def _rotation_zyx(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations Rz(yaw) @ Ry(pitch) @ Rx(roll); positive pitch lowers the nose (y left)."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    r = np.empty(yaw.shape + (3, 3))
    r[..., 0, 0] = cy * cp
    r[..., 0, 1] = cy * sp * sr - sy * cr
    r[..., 0, 2] = cy * sp * cr + sy * sr
    r[..., 1, 0] = sy * cp
    r[..., 1, 1] = sy * sp * sr + cy * cr
    r[..., 1, 2] = sy * sp * cr - cy * sr
    r[..., 2, 0] = -sp
    r[..., 2, 1] = cp * sr
    r[..., 2, 2] = cp * cr
    return r


def drive_path(seed: int, drive: int, frames: int) -> np.ndarray:
    """Vehicle-to-world poses (frames, 4, 4) of drive `drive` (0-based) of the world of `seed`.

    Deterministic in (seed, drive); the route and the motion draw from separate generators, so the
    first frames of a longer drive are those of a shorter one (a longer route only adds segments).
    """
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    rng = np.random.default_rng([seed, 2 << 20, drive, 0])
    motion_rng = np.random.default_rng([seed, 2 << 20, drive, 1])
    phase = motion_rng.uniform(0, 2 * np.pi, 4)
    start_s = 20.0 + motion_rng.uniform(0.0, 20.0)  # start inside the first block, not on a junction
    length_needed = frames * MEAN_STEP_M * 1.15 + 40.0
    n_segments = int(np.ceil(length_needed / BLOCK_PITCH)) + 2
    start = (drive * DISTRICT_SPACING_BLOCKS, 0)
    lane = _lane_polyline(_route_nodes(rng, start, n_segments))

    # Gentle wander within the lane (two incommensurate sinusoids), applied along the normal.
    s_lane = np.arange(len(lane)) * 0.05
    tangent = np.gradient(lane, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    wander = 0.35 * np.sin(2 * np.pi * s_lane / 57.0 + phase[0]) + 0.15 * np.sin(2 * np.pi * s_lane / 23.0 + phase[1])
    path = lane + wander[:, None] * normal
    s_path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])

    # Speed: about 1 m per frame, slowing down ahead of turns (a look-ahead of the curvature along
    # the path) so that the heading changes smoothly, at most ~6 degrees per frame.
    heading_fine = np.unwrap(np.arctan2(np.gradient(path[:, 1]), np.gradient(path[:, 0])))
    curvature = np.abs(np.gradient(heading_fine) / np.maximum(np.gradient(s_path), 1e-9))
    window = 60  # samples of 5 cm: 3 m
    curvature = np.convolve(curvature, np.ones(window + 1) / (window + 1), mode="same")  # the arcs are polylines
    padded = np.concatenate([np.zeros(40), curvature, np.zeros(200)])
    ahead = np.lib.stride_tricks.sliding_window_view(padded, 241).max(axis=1)[: len(curvature)]  # [-2 m, +10 m]
    ahead = np.convolve(ahead, np.ones(window + 1) / (window + 1), mode="same")
    speed = MEAN_STEP_M / (1.0 + 6.0 * ahead)
    modulation = 1.0 + 0.12 * np.sin(2 * np.pi * np.arange(frames) / 73.0 + phase[2])
    s_frames = np.empty(frames)
    s_frames[0] = start_s
    for k in range(1, frames):
        s_frames[k] = s_frames[k - 1] + modulation[k - 1] * np.interp(s_frames[k - 1], s_path, speed)
    if s_frames[-1] > s_path[-1] - 5.0:
        raise RuntimeError("planned route too short for the requested frames; this is a bug in drive_path")

    x = np.interp(s_frames, s_path, path[:, 0])
    y = np.interp(s_frames, s_path, path[:, 1])
    ds = 0.5
    xa, xb = np.interp(s_frames + ds, s_path, path[:, 0]), np.interp(s_frames - ds, s_path, path[:, 0])
    ya, yb = np.interp(s_frames + ds, s_path, path[:, 1]), np.interp(s_frames - ds, s_path, path[:, 1])
    yaw = np.arctan2(ya - yb, xa - xb)
    t = s_frames
    pitch = np.deg2rad(0.6 * np.sin(2 * np.pi * t / 31.0 + phase[3]) + 0.25 * np.sin(2 * np.pi * t / 7.3))
    roll = np.deg2rad(0.4 * np.sin(2 * np.pi * t / 19.0 + phase[0]) + 0.15 * np.sin(2 * np.pi * t / 5.1))
    z = 0.015 * np.sin(2 * np.pi * t / 11.0 + phase[1])  # suspension
    poses = np.tile(np.eye(4), (frames, 1, 1))
    poses[:, :3, :3] = _rotation_zyx(yaw, pitch, roll)
    poses[:, 0, 3], poses[:, 1, 3], poses[:, 2, 3] = x, y, z
    return poses


# --- Long odometry drives (generator 1.3) -------------------------------------------------------------------------

MAX_SPEED_MPS = 15.0
CRUISE_SPEED_MPS = (6.0, 15.0)  # cruise speed of each stretch between junctions: lo + (hi - lo) sqrt(u), median 12.4
LATERAL_ACCELERATION = 2.5  # m/s^2 in curves: ~3.5 m/s on the 5 m right turn, ~4.7 m/s on the 9 m left turn
ACCELERATION = 2.0  # m/s^2, pulling away and speeding up
BRAKING = 3.0  # m/s^2
JUNCTION_STOP_PROBABILITY = 0.25  # a red light or a stop sign at about one junction in four
MID_BLOCK_STOP_PROBABILITY = 0.06  # a pedestrian crossing: about one per kilometre
STOP_DWELL_S = (2.0, 5.0)  # standing still at a stop: 20-50 frames of exactly equal poses
STOP_LINE_M = 8.0  # stops at junctions are this far before the junction centre, on the approach road
LONG_DRIVE_STRAIGHT_WEIGHT = 0.45  # the long drives turn at ~40 % of the junctions, the depth drives at ~33 % (0.5)


def _junction_samples(lane: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Index into `lane` (5 cm samples) of the sample nearest each interior junction centre nodes[1:-1],
    searched 40-100 m after the previous one (junctions are 64-72 m apart along the lane)."""
    centre = nodes * BLOCK_PITCH
    found, previous = [], 0
    for k in range(1, len(nodes) - 1):
        lo, hi = previous + 800, min(len(lane), previous + 2000)
        previous = lo + int(np.argmin(np.linalg.norm(lane[lo:hi] - centre[k], axis=1)))
        found.append(previous)
    return np.array(found, dtype=int)


def _stop_line_sample(lane: np.ndarray, nodes: np.ndarray, k: int, junction_sample: int) -> int:
    """Index into `lane` of the stop line STOP_LINE_M before junction nodes[k], in the right lane of the approach."""
    centre = nodes * BLOCK_PITCH
    d = (centre[k] - centre[k - 1]) / BLOCK_PITCH
    target = centre[k] - STOP_LINE_M * d + LANE_OFFSET * np.array([d[1], -d[0]])
    lo = max(0, junction_sample - 400)  # within 20 m before the junction
    return lo + int(np.argmin(np.linalg.norm(lane[lo:junction_sample] - target, axis=1)))


def long_drive_path(seed: int, drive: int, frames: int) -> np.ndarray:
    """Vehicle-to-world poses (frames, 4, 4) of long odometry drive `drive` (0-based; the drives after the depth
    drives) of the world of `seed`: a realistic speed profile, with stops, so that odometry is a real test.

    Speed is planned over arc length, then integrated in time at FRAME_RATE_HZ: each straight stretch between
    junctions has its cruise speed (CRUISE_SPEED_MPS), the junction turns and the lane wander limit it to
    LATERAL_ACCELERATION, and about one junction in four (JUNCTION_STOP_PROBABILITY) and the odd pedestrian
    crossing (MID_BLOCK_STOP_PROBABILITY) is a stop of STOP_DWELL_S seconds, where consecutive poses are exactly
    equal. A backward pass (BRAKING) and a forward pass (ACCELERATION) over the squared speed limit make the
    profile drivable; the dwell at a stop is inserted explicitly into the time integration. Per-frame motion
    is 0 to MAX_SPEED_MPS / FRAME_RATE_HZ m. The renderer's ground is flat, so the pitch (about +-1 degree,
    wavelengths of tens of metres, as over road undulations) and the few millimetres of suspension z are the
    vehicle's own; roll as in drive_path. Every pose is a function of the arc length alone, so a stopped
    vehicle's poses are bit-identical. The drive starts moving, 20-40 m into its first block (no stop within
    40 m of it).

    Deterministic in (seed, drive); the route and the motion draw from their own generators (not drive_path's),
    and the speed profile at a place depends only on the route up to ~40 m ahead of it, so the first frames
    of a longer drive are those of a shorter one.
    """
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    route_rng = np.random.default_rng([seed, 6 << 20, drive, 0])
    motion_rng = np.random.default_rng([seed, 6 << 20, drive, 1])
    phase = motion_rng.uniform(0, 2 * np.pi, 4)
    start_s = 20.0 + motion_rng.uniform(0.0, 20.0)  # start inside the first block, not on a junction
    margin = 60.0  # metres of route beyond the last frame: the profile there depends on what lies ahead
    length_needed = start_s + (frames - 1) / FRAME_RATE_HZ * MAX_SPEED_MPS + margin + 20.0
    n_segments = int(np.ceil(length_needed / 60.0)) + 1  # junctions are at least ~64 m apart along the lane
    # Per stretch / junction k: cruise speed, junction stop, its dwell, mid-block stop, its place, its dwell.
    # One block of draws whose rows do not depend on n_segments (a longer drive only adds rows).
    draws = motion_rng.random((n_segments + 1, 6))
    nodes = _route_nodes(route_rng, (drive * DISTRICT_SPACING_BLOCKS, 0), n_segments, LONG_DRIVE_STRAIGHT_WEIGHT)
    lane = _lane_polyline(nodes, arc_points=91)  # 1 degree per vertex: a steady yaw rate through the turns

    # Gentle wander within the lane, longer and smaller than drive_path's: at 15 m/s its lateral acceleration
    # stays near 1 m/s^2.
    s_lane = np.arange(len(lane)) * 0.05
    tangent = np.gradient(lane, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    wander = 0.3 * np.sin(2 * np.pi * s_lane / 83.0 + phase[0]) + 0.12 * np.sin(2 * np.pi * s_lane / 37.0 + phase[1])
    path = lane + wander[:, None] * normal
    s_path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])

    # Speed limit (m/s) along the path: the stretch's cruise speed, and the curvature limit.
    heading_fine = np.unwrap(np.arctan2(np.gradient(path[:, 1]), np.gradient(path[:, 0])))
    curvature = np.abs(np.gradient(heading_fine) / np.maximum(np.gradient(s_path), 1e-9))
    window = 61  # samples of 5 cm: 3 m (the arcs are polylines)
    curvature = np.convolve(curvature, np.ones(window) / window, mode="same")
    # The largest curvature within 2 m either side, so that a turn's full curvature applies from its entry on.
    reach = 40
    padded = np.concatenate([np.zeros(reach), curvature, np.zeros(reach)])
    curvature = np.lib.stride_tricks.sliding_window_view(padded, 2 * reach + 1).max(axis=1)
    limit = np.sqrt(LATERAL_ACCELERATION / np.maximum(curvature, 1e-6))
    junction = _junction_samples(lane, nodes)  # junction k + 1 at sample junction[k]
    stretch = np.searchsorted(junction, np.arange(len(path)), side="right")  # 0 before the first junction
    cruise = CRUISE_SPEED_MPS[0] + (CRUISE_SPEED_MPS[1] - CRUISE_SPEED_MPS[0]) * np.sqrt(draws[:, 0])
    limit = np.minimum(np.minimum(limit, cruise[stretch]), MAX_SPEED_MPS)

    i0 = int(np.searchsorted(s_path, start_s))
    dwell_range = STOP_DWELL_S[1] - STOP_DWELL_S[0]
    stops = {}  # sample index -> dwell in seconds
    for k, sample in enumerate(junction, start=1):
        if draws[k, 1] < JUNCTION_STOP_PROBABILITY:
            stops[_stop_line_sample(lane, nodes, k, sample)] = STOP_DWELL_S[0] + dwell_range * draws[k, 2]
    for k in range(len(junction) + 1):  # a pedestrian crossing 25-45 m after junction k (or the route's start)
        if draws[k, 3] < MID_BLOCK_STOP_PROBABILITY:
            place = (s_path[junction[k - 1]] if k > 0 else 0.0) + 25.0 + 20.0 * draws[k, 4]
            stops[int(np.searchsorted(s_path, place))] = STOP_DWELL_S[0] + dwell_range * draws[k, 5]
    # No stop within 40 m of the start (the drive starts at its stretch's speed), nor at the route's very end.
    first = int(np.searchsorted(s_path, start_s + 40.0))
    stops = {i: dwell for i, dwell in sorted(stops.items()) if first < i < len(path) - 1}

    # Braking, then acceleration, on the squared speed w = v^2 (w falls / rises by at most 2 a ds per step):
    # each pass in closed form as a running minimum, w(s) = min over s' of (w_limit(s') + 2 a |s - s'|).
    w_limit = limit**2
    w_limit[list(stops)] = 0.0
    w_braked = np.minimum.accumulate((w_limit + 2 * BRAKING * s_path)[::-1])[::-1] - 2 * BRAKING * s_path
    s = s_path[i0:]
    w = np.minimum.accumulate(w_braked[i0:] - 2 * ACCELERATION * s) + 2 * ACCELERATION * s
    speed = np.sqrt(np.maximum(w, 0.0))
    speed[[i - i0 for i in stops]] = 0.0
    # Time at each sample, with constant acceleration between samples (dt = 2 ds / (v0 + v1)), and each dwell
    # inserted as a second knot at its stop: a stretch of zero speed. Frames are placed exactly on this
    # piecewise constant-acceleration motion (not interpolated linearly, which would jolt near standstill),
    # so frames within a dwell get exactly the stop's arc length.
    t = np.concatenate([[0.0], np.cumsum(2.0 * np.diff(s) / (speed[:-1] + speed[1:]))])
    shift = np.zeros_like(t)
    for i, dwell in stops.items():
        shift[i - i0 + 1 :] += dwell
    t += shift
    at = [i - i0 + 1 for i in stops]
    t_knots = np.insert(t, at, [t[i - i0] + dwell for i, dwell in stops.items()])
    s_knots = np.insert(s, at, [s[i - i0] for i in stops])
    v_knots = np.insert(speed, at, 0.0)
    t_frames = np.arange(frames) / FRAME_RATE_HZ
    piece = np.clip(np.searchsorted(t_knots, t_frames, side="right") - 1, 0, len(t_knots) - 2)
    tau = t_frames - t_knots[piece]
    accel = (v_knots[piece + 1] - v_knots[piece]) / (t_knots[piece + 1] - t_knots[piece])
    s_frames = s_knots[piece] + v_knots[piece] * tau + 0.5 * accel * tau**2
    if s_frames[-1] > s_path[-1] - margin:
        raise RuntimeError("planned route too short for the requested frames; this is a bug in long_drive_path")

    x = np.interp(s_frames, s_path, path[:, 0])
    y = np.interp(s_frames, s_path, path[:, 1])
    ds = 0.5
    xa, xb = np.interp(s_frames + ds, s_path, path[:, 0]), np.interp(s_frames - ds, s_path, path[:, 0])
    ya, yb = np.interp(s_frames + ds, s_path, path[:, 1]), np.interp(s_frames - ds, s_path, path[:, 1])
    yaw = np.arctan2(ya - yb, xa - xb)
    u = s_frames
    pitch = np.deg2rad(0.6 * np.sin(2 * np.pi * u / 47.0 + phase[3]) + 0.35 * np.sin(2 * np.pi * u / 21.0 + phase[2]))
    roll = np.deg2rad(0.4 * np.sin(2 * np.pi * u / 19.0 + phase[0]) + 0.15 * np.sin(2 * np.pi * u / 5.1))
    z = 0.015 * np.sin(2 * np.pi * u / 11.0 + phase[1])  # suspension
    poses = np.tile(np.eye(4), (frames, 1, 1))
    poses[:, :3, :3] = _rotation_zyx(yaw, pitch, roll)
    poses[:, 0, 3], poses[:, 1, 3], poses[:, 2, 3] = x, y, z
    return poses


def vehicle_path(seed: int, drive: int, frames: int, depth_drives: int) -> np.ndarray:
    """Vehicle-to-world poses (frames, 4, 4) of drive `drive` of a world of `depth_drives` depth drives: drive_path
    for the depth drives (0 .. depth_drives - 1), long_drive_path for the long odometry drives after them."""
    if drive >= depth_drives:
        return long_drive_path(seed, drive, frames)
    return drive_path(seed, drive, frames)


def blocks_near_path(poses: np.ndarray, radius: float) -> list[tuple[int, int]]:
    """Blocks (i, j) whose slab comes within `radius` metres of any pose position, sorted."""
    xy = poses[:, :2, 3]
    lo = np.floor((xy.min(axis=0) - radius) / BLOCK_PITCH).astype(int)
    hi = np.floor((xy.max(axis=0) + radius) / BLOCK_PITCH).astype(int)
    sample = xy[:: max(1, len(xy) // 400)]
    blocks = []
    for i in range(lo[0], hi[0] + 1):
        for j in range(lo[1], hi[1] + 1):
            cx, cy = (i + 0.5) * BLOCK_PITCH, (j + 0.5) * BLOCK_PITCH
            dx = np.maximum(np.abs(sample[:, 0] - cx) - BLOCK_PITCH / 2, 0.0)
            dy = np.maximum(np.abs(sample[:, 1] - cy) - BLOCK_PITCH / 2, 0.0)
            if np.min(np.hypot(dx, dy)) <= radius:
                blocks.append((i, j))
    return blocks
