"""Vectorised ray casting of the primitive table on the CPU (numpy).

A ray grid (h, w) is cast z-buffer style: every primitive is intersected only with the rays of the
grid rectangle its projection can cover (found analytically and conservatively), nearest
primitives first, and skipped outright when everything in its rectangle is already closer. The
result is, per ray, the parameter t of the first hit and the index of the primitive hit.
"""

from __future__ import annotations

import numpy as np

from .scene import BOX, CYLINDER, SPHERE, Primitives

SKY = -1  # no hit
GROUND = -2  # the plane z = 0
_EPS = 1e-6

_CORNER_BITS = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], dtype=bool)  # (8, 3)
_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])  # (12, 2)


def rotate(vectors: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """vectors (..., 3) @ rotation.T, written out element-wise: BLAS kernels may round differently
    with the thread count, and the world's bytes must not depend on it."""
    x, y, z = vectors[..., 0:1], vectors[..., 1:2], vectors[..., 2:3]
    return x * rotation[:, 0] + y * rotation[:, 1] + z * rotation[:, 2]


def aabb_corners(prims: Primitives) -> np.ndarray:
    """(N, 8, 3) world corners of every primitive's bounding box."""
    return np.where(_CORNER_BITS[None], prims.hi[:, None, :], prims.lo[:, None, :])


def safe_inverse(d: np.ndarray) -> np.ndarray:
    """Component-wise 1 / d with zero components nudged, so slab tests never divide by zero."""
    d = np.where(np.abs(d) < 1e-12, 1e-12, d)
    return 1.0 / d


def intersect(prims: Primitives, index: int, origin: np.ndarray, d: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
    """Ray parameter t (...,) of the first hit of primitive `index`; inf where the ray misses.

    origin: (3,) world; d: (..., 3) directions; inv_d: safe_inverse(d).
    """
    lo, hi = prims.lo[index], prims.hi[index]
    kind = prims.kind[index]
    if kind == BOX:
        t1 = (lo - origin) * inv_d
        t2 = (hi - origin) * inv_d
        t_near = np.minimum(t1, t2).max(axis=-1)
        t_far = np.maximum(t1, t2).min(axis=-1)
        return np.where((t_far >= t_near) & (t_near > _EPS), t_near, np.inf)
    if kind == SPHERE:
        centre = 0.5 * (lo + hi)
        radius = 0.5 * (hi[0] - lo[0])
        oc = origin - centre
        a = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
        b = d[..., 0] * oc[0] + d[..., 1] * oc[1] + d[..., 2] * oc[2]
        c = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - radius * radius
        disc = b * b - a * c
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / a
        return np.where((disc >= 0) & (t > _EPS), t, np.inf)
    if kind == CYLINDER:
        axis = int(prims.axis[index])
        i, j = [k for k in range(3) if k != axis]
        centre = 0.5 * (lo + hi)
        radius = 0.5 * (hi[i] - lo[i])
        oi, oj = origin[i] - centre[i], origin[j] - centre[j]
        di, dj = d[..., i], d[..., j]
        a = di * di + dj * dj
        b = oi * di + oj * dj
        c = oi * oi + oj * oj - radius * radius
        disc = b * b - a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t_side = (-b - np.sqrt(disc)) / a
        along = origin[axis] + t_side * d[..., axis]
        on_side = (disc >= 0) & (a > 1e-12) & (t_side > _EPS) & (along >= lo[axis]) & (along <= hi[axis])
        best = np.where(on_side, t_side, np.inf)
        for plane in (lo[axis], hi[axis]):
            t_cap = (plane - origin[axis]) * inv_d[..., axis]
            ri = oi + t_cap * di
            rj = oj + t_cap * dj
            ok = (t_cap > _EPS) & (ri * ri + rj * rj <= radius * radius)
            best = np.where(ok & (t_cap < best), t_cap, best)
        return best
    raise ValueError(f"unknown primitive kind {kind} at index {index}")


def surface_normals(prims: Primitives, ids: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M, 3) outward unit normals at `points` (M, 3) on primitives `ids` (M,), all >= 0."""
    normals = np.zeros_like(points)
    kind = prims.kind[ids]
    box = np.flatnonzero(kind == BOX)
    if box.size:
        # The face a point lies on is the one it is closest to.
        p, lo, hi = points[box], prims.lo[ids[box]], prims.hi[ids[box]]
        face = np.argmin(np.concatenate([np.abs(p - lo), np.abs(p - hi)], axis=1), axis=1)
        n = np.zeros_like(p)
        n[np.arange(box.size), face % 3] = np.where(face < 3, -1.0, 1.0)
        normals[box] = n
    sphere = np.flatnonzero(kind == SPHERE)
    if sphere.size:
        normals[sphere] = points[sphere] - 0.5 * (prims.lo[ids[sphere]] + prims.hi[ids[sphere]])
    cyl = np.flatnonzero(kind == CYLINDER)
    if cyl.size:
        p, lo, hi = points[cyl], prims.lo[ids[cyl]], prims.hi[ids[cyl]]
        onehot = np.eye(3)[prims.axis[ids[cyl]].astype(np.int64)]
        radial = (p - 0.5 * (lo + hi)) * (1.0 - onehot)
        radius = 0.5 * np.max((hi - lo) * (1.0 - onehot), axis=1)
        p_axis = np.sum(p * onehot, axis=1)
        gap_lo = np.abs(p_axis - np.sum(lo * onehot, axis=1))
        gap_hi = np.abs(p_axis - np.sum(hi * onehot, axis=1))
        side_gap = np.abs(np.linalg.norm(radial, axis=1) - radius)
        cap_sign = np.where(gap_hi < gap_lo, 1.0, -1.0)
        normals[cyl] = np.where((np.minimum(gap_lo, gap_hi) < side_gap)[:, None], onehot * cap_sign[:, None], radial)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def camera_rects(
    prims: Primitives, world_from_cam: np.ndarray, K: np.ndarray, width: int, height: int, near: float, far: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel rectangles that can see each primitive, for a pinhole camera.

    The bounding box is clipped against the plane z = near and its vertices projected; a convex
    polytope in front of the camera projects inside the hull of its projected vertices, so the
    rectangle is exact up to one pixel of padding. Returns rects (N, 4) int [row0, row1, col0, col1]
    (half-open), z_min (N,) the least camera z of the box (a lower bound of any hit depth) and
    visible (N,) bool.
    """
    cam_from_world = np.linalg.inv(world_from_cam)
    corners = rotate(aabb_corners(prims), cam_from_world[:3, :3]) + cam_from_world[:3, 3]  # (N, 8, 3)
    a = corners[:, _EDGES[:, 0]]
    b = corners[:, _EDGES[:, 1]]
    za, zb = a[..., 2], b[..., 2]
    crossing = (za - near) * (zb - near) < 0
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(crossing, (near - za) / (zb - za), 0.0)
    cut = a + s[..., None] * (b - a)
    points = np.concatenate([corners, cut], axis=1)  # (N, 20, 3)
    valid = np.concatenate([corners[..., 2] >= near, crossing], axis=1)
    z = np.where(valid, np.maximum(points[..., 2], near), np.inf)
    zz = np.where(valid, points[..., 2], 1.0)
    zz = np.maximum(zz, near * 0.999)
    u = K[0, 0] * points[..., 0] / zz + K[0, 2]
    v = K[1, 1] * points[..., 1] / zz + K[1, 2]
    big = 1e9
    u_min = np.where(valid, u, big).min(axis=1)
    u_max = np.where(valid, u, -big).max(axis=1)
    v_min = np.where(valid, v, big).min(axis=1)
    v_max = np.where(valid, v, -big).max(axis=1)
    z_min = z.min(axis=1)
    col0 = np.clip(np.floor(u_min) - 1, 0, width).astype(np.int64)
    col1 = np.clip(np.ceil(u_max) + 2, 0, width).astype(np.int64)
    row0 = np.clip(np.floor(v_min) - 1, 0, height).astype(np.int64)
    row1 = np.clip(np.ceil(v_max) + 2, 0, height).astype(np.int64)
    visible = valid.any(axis=1) & (col1 > col0) & (row1 > row0) & (z_min < far)
    return np.stack([row0, row1, col0, col1], axis=1), z_min, visible


def lidar_rects(
    prims: Primitives, world_from_lidar: np.ndarray, azimuth_deg: np.ndarray, n_rows: int, max_range: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Beam-grid rectangles (all rows, an azimuth column range) that can see each primitive.

    azimuth_deg: (A,) column azimuths, evenly spaced and decreasing (left to right). The angular
    span of a convex footprint seen from outside its bounding circle is below 180 degrees and
    bounded by its corners; a primitive whose bounding circle contains the lidar gets all columns.
    Returns rects (N, 4), range_min (N,) the distance from the lidar to the box, visible (N,).
    """
    origin = world_from_lidar[:3, 3]
    range_min = np.linalg.norm(np.maximum(np.maximum(prims.lo - origin, origin - prims.hi), 0.0), axis=1)
    lidar_from_world = np.linalg.inv(world_from_lidar)
    corners = rotate(aabb_corners(prims), lidar_from_world[:3, :3]) + lidar_from_world[:3, 3]
    centre = corners.mean(axis=1)
    radius = np.linalg.norm(corners[..., :2] - centre[:, None, :2], axis=2).max(axis=1)
    enclosing = np.hypot(centre[:, 0], centre[:, 1]) <= radius + 0.05
    a_centre = np.degrees(np.arctan2(centre[:, 1], centre[:, 0]))
    a = np.degrees(np.arctan2(corners[..., 1], corners[..., 0]))
    rel = (a - a_centre[:, None] + 180.0) % 360.0 - 180.0
    a_max = a_centre + rel.max(axis=1)
    a_min = a_centre + rel.min(axis=1)
    step = azimuth_deg[0] - azimuth_deg[1]
    first = azimuth_deg[0]
    n_cols = len(azimuth_deg)
    col0 = np.clip(np.floor((first - a_max) / step) - 1, 0, n_cols).astype(np.int64)
    col1 = np.clip(np.ceil((first - a_min) / step) + 2, 0, n_cols).astype(np.int64)
    wraps = (a_max > 180.0) | (a_min < -180.0) | enclosing
    col0 = np.where(wraps, 0, col0)
    col1 = np.where(wraps, n_cols, col1)
    rects = np.stack([np.zeros_like(col0), np.full_like(col0, n_rows), col0, col1], axis=1)
    visible = (col1 > col0) & (range_min < max_range)
    return rects, range_min, visible


def cast(
    prims: Primitives,
    origin: np.ndarray,
    directions: np.ndarray,
    rects: np.ndarray,
    lower_bounds: np.ndarray,
    visible: np.ndarray,
    max_t: float,
    ground_max_t: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """First hits of the ray grid `directions` (h, w, 3) (world) from `origin` (3,).

    rects, lower_bounds, visible: from camera_rects or lidar_rects (lower_bounds in units of t).
    Returns t (h, w) (inf for sky) and ids (h, w) int32: primitive index, GROUND or SKY.
    Primitive hits beyond max_t count as sky, ground hits beyond ground_max_t (default max_t).
    """
    h, w = directions.shape[:2]
    t_buf = np.full((h, w), np.inf)
    ids = np.full((h, w), SKY, dtype=np.int32)
    dz = directions[..., 2]
    with np.errstate(divide="ignore"):
        t_ground = np.where(dz < -1e-12, -origin[2] / np.where(dz < -1e-12, dz, -1.0), np.inf)
    ground = t_ground < (max_t if ground_max_t is None else ground_max_t)
    t_buf[ground] = t_ground[ground]
    ids[ground] = GROUND
    inv_d = safe_inverse(directions)
    candidates = np.flatnonzero(visible & (lower_bounds < max_t))
    for index in candidates[np.argsort(lower_bounds[candidates], kind="stable")]:
        r0, r1, c0, c1 = rects[index]
        t_view = t_buf[r0:r1, c0:c1]
        if lower_bounds[index] >= t_view.max():
            continue  # fully hidden behind what is already drawn
        t = intersect(prims, int(index), origin, directions[r0:r1, c0:c1], inv_d[r0:r1, c0:c1])
        closer = t < t_view
        if closer.any():
            t_view[closer] = t[closer]
            ids[r0:r1, c0:c1][closer] = index
    far = (t_buf >= max_t) & (ids != GROUND)
    t_buf[far] = np.inf
    ids[far] = SKY
    return t_buf, ids
