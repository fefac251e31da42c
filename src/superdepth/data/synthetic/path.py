"""The route the rig drives: a random walk over the city's junctions, smoothed into a drivable path.

The vehicle keeps to the right lane, turns at junctions on circular arcs, wanders gently within its
lane, and pitches and rolls slightly. Poses are vehicle-to-world 4x4 matrices; the vehicle frame is
x forward, y left, z up, with its origin on the ground below the lidar.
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


def _route_nodes(rng: np.random.Generator, start: tuple[int, int], n_segments: int) -> np.ndarray:
    """Junction indices (n_segments + 1, 2) of a self-avoiding walk that starts heading east."""
    directions = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    heading = 0
    node = start
    nodes = [node]
    visited = {node}
    for _ in range(n_segments):
        options = [(heading, 0.5), ((heading + 1) % 4, 0.25), ((heading - 1) % 4, 0.25)]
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


def _lane_polyline(nodes: np.ndarray) -> np.ndarray:
    """Dense (M, 2) points of the right-lane path through the junction nodes, corners filleted."""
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
        angles = a0 + np.sign(cross) * np.linspace(0.0, np.pi / 2, 24)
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
