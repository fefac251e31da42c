"""Vectorised ray casting of the primitive table on the CPU (numpy).

A ray grid (h, w) is cast z-buffer style: every primitive is intersected only with the rays of the
grid rectangle its projection can cover (found analytically and conservatively), nearest
primitives first, and skipped outright when everything in its rectangle is already closer. The
result is, per ray, the parameter t of the first hit and the index of the primitive hit (of equally
near ones, the first in depth order). cast() draws boxes one by one and the small spheres and
cylinders in one batch, with intersect()'s arithmetic, so its result is bit for bit that of the
plain loop over intersect() (tests/data/test_synthetic_render_speed.py checks it).
"""

from __future__ import annotations

import numpy as np

from .scene import BOX, CYLINDER, SPHERE, Primitives, put_rows, take_rows

SKY = -1  # no hit
GROUND = -2  # the plane z = 0
_EPS = 1e-6

_CORNER_BITS = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], dtype=bool)  # (8, 3)
_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])  # (12, 2)


def rotate(vectors: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """vectors (..., 3) @ rotation.T, written out element-wise: BLAS kernels may round differently
    with the thread count, and the world's bytes must not depend on it."""
    x, y, z = vectors[..., 0:1], vectors[..., 1:2], vectors[..., 2:3]
    out = x * rotation[:, 0]
    out += y * rotation[:, 1]
    out += z * rotation[:, 2]
    return out


def aabb_corners(prims: Primitives) -> np.ndarray:
    """(N, 8, 3) world corners of every primitive's bounding box."""
    return np.where(_CORNER_BITS[None], prims.hi[:, None, :], prims.lo[:, None, :])


def safe_inverse(d: np.ndarray) -> np.ndarray:
    """Component-wise 1 / d with zero components nudged, so slab tests never divide by zero."""
    d = np.where(np.abs(d) < 1e-12, 1e-12, d)
    return 1.0 / d


def intersect(prims: Primitives, index: int, origin: np.ndarray, d: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
    """Ray parameter t (...,) of the first hit of primitive `index`; inf where the ray misses.

    origin: (3,) world; d: (..., 3) directions; inv_d: safe_inverse(d). The reference for cast(),
    which computes the same values in fused (boxes) and batched (spheres, cylinders) form.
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
        # The face a point lies on is the one it is closest to (the first of equally close ones).
        box_ids = ids[box]
        lo, hi = take_rows(prims.lo, box_ids), take_rows(prims.hi, box_ids)
        put_rows(normals, box, _box_face_normals(take_rows(points, box), lo, hi))
    rest = np.flatnonzero(kind != BOX)
    if rest.size == 0:
        return normals  # axis-aligned unit normals: normalising them changes nothing
    sphere = np.flatnonzero(kind == SPHERE)
    if sphere.size:
        sphere_ids = ids[sphere]
        centre = 0.5 * (take_rows(prims.lo, sphere_ids) + take_rows(prims.hi, sphere_ids))
        put_rows(normals, sphere, take_rows(points, sphere) - centre)
    cyl = np.flatnonzero(kind == CYLINDER)
    if cyl.size:
        cyl_ids = ids[cyl]
        p, lo, hi = take_rows(points, cyl), take_rows(prims.lo, cyl_ids), take_rows(prims.hi, cyl_ids)
        onehot = np.eye(3)[prims.axis[ids[cyl]].astype(np.int64)]
        radial = (p - 0.5 * (lo + hi)) * (1.0 - onehot)
        radius = 0.5 * np.max((hi - lo) * (1.0 - onehot), axis=1)
        p_axis = np.sum(p * onehot, axis=1)
        gap_lo = np.abs(p_axis - np.sum(lo * onehot, axis=1))
        gap_hi = np.abs(p_axis - np.sum(hi * onehot, axis=1))
        side_gap = np.abs(np.linalg.norm(radial, axis=1) - radius)
        cap_sign = np.where(gap_hi < gap_lo, 1.0, -1.0)
        on_cap = (np.minimum(gap_lo, gap_hi) < side_gap)[:, None]
        put_rows(normals, cyl, np.where(on_cap, onehot * cap_sign[:, None], radial))
    # Box normals are exact unit vectors (their norm is 1 and dividing by it changes nothing).
    n = take_rows(normals, rest)
    put_rows(normals, rest, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12))
    return normals


def _box_face_normals(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Unit normals (M, 3) of the box faces nearest to points p (M, 3): faces ordered -x, -y, -z,
    +x, +y, +z, the first of equally near ones winning (np.argmin's choice)."""
    gaps = [np.abs(p[:, k] - lo[:, k]) for k in range(3)] + [np.abs(p[:, k] - hi[:, k]) for k in range(3)]
    if not all(np.isfinite(g).all() for g in gaps):  # argmin's NaN rules: take its own path
        face = np.argmin(np.stack(gaps, axis=1), axis=1)
    else:
        face = np.zeros(len(p), dtype=np.int64)
        best = gaps[0]
        for k in range(1, 6):
            nearer = gaps[k] < best
            face[nearer] = k
            best = np.minimum(best, gaps[k]) if k < 5 else best
    n = np.zeros_like(p)
    for k in range(3):
        n[:, k] = np.where(face == k, -1.0, np.where(face == k + 3, 1.0, 0.0))
    return n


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
    # A box entirely behind the near plane has no valid vertex: its outputs are these constants
    # (what the general formulas give it), so only the others go through them.
    behind = (corners[..., 2] < near).all(axis=1)
    if not behind.any():
        return _camera_rects(corners, K, width, height, near, far)
    rects = np.tile(np.array([height, 0, width, 0], dtype=np.int64), (len(corners), 1))
    z_min = np.full(len(corners), np.inf)
    visible = np.zeros(len(corners), dtype=bool)
    keep = np.flatnonzero(~behind)
    if keep.size:
        rects[keep], z_min[keep], visible[keep] = _camera_rects(corners[keep], K, width, height, near, far)
    return rects, z_min, visible


def _camera_rects(
    corners: np.ndarray, K: np.ndarray, width: int, height: int, near: float, far: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """camera_rects from the boxes' camera-frame corners (N, 8, 3)."""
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
    prims: Primitives,
    world_from_lidar: np.ndarray,
    azimuth_deg: np.ndarray,
    n_rows: int,
    max_range: float,
    elevation_deg: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Beam-grid rectangles (a beam row range, an azimuth column range) that can see each primitive.

    azimuth_deg: (A,) column azimuths, evenly spaced and decreasing (left to right). The angular
    span of a convex footprint seen from outside its bounding circle is below 180 degrees and
    bounded by its corners; a primitive whose bounding circle contains the lidar gets all columns.
    elevation_deg: (n_rows,) the beams' elevations, decreasing (top beam first), or None for all
    rows: a box's points p (lidar frame) have sin(elevation) = z / |p| within bounds taken from its
    extreme z (at corners) and its least and greatest distance, and rows beyond them, with a
    row of margin, cannot see it.
    Returns rects (N, 4), range_min (N,) the distance from the lidar to the box, visible (N,);
    the rects of boxes out of range are empty ([0, n_rows, 0, 0]).
    """
    origin = world_from_lidar[:3, 3]
    range_min = np.linalg.norm(np.maximum(np.maximum(prims.lo - origin, origin - prims.hi), 0.0), axis=1)
    in_range = np.flatnonzero(range_min < max_range)
    rects = np.zeros((len(prims), 4), dtype=np.int64)
    rects[:, 1] = n_rows
    visible = np.zeros(len(prims), dtype=bool)
    if in_range.size:
        rects[in_range], visible[in_range] = _lidar_rects(
            prims.subset(in_range), world_from_lidar, azimuth_deg, n_rows, range_min[in_range], elevation_deg
        )
    return rects, range_min, visible


def _lidar_rects(
    prims: Primitives,
    world_from_lidar: np.ndarray,
    azimuth_deg: np.ndarray,
    n_rows: int,
    range_min: np.ndarray,
    elevation_deg: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """lidar_rects' rects and visibility for boxes within range."""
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
    row0, row1 = _lidar_rows(corners, range_min, elevation_deg, n_rows)
    rects = np.stack([row0, row1, col0, col1], axis=1)
    return rects, (col1 > col0) & (row1 > row0)


def _lidar_rows(
    corners: np.ndarray, range_min: np.ndarray, elevation_deg: np.ndarray | None, n_rows: int
) -> tuple[np.ndarray, np.ndarray]:
    """Beam rows [row0, row1) that can see boxes with lidar-frame corners (N, 8, 3) at least
    range_min (N,) away; all rows where elevation_deg is None or a bound is not finite."""
    all_rows = np.zeros(len(corners), dtype=np.int64), np.full(len(corners), n_rows, dtype=np.int64)
    if elevation_deg is None or len(corners) == 0:
        return all_rows
    sines = np.sin(np.deg2rad(np.asarray(elevation_deg, dtype=np.float64)))
    if len(sines) != n_rows or not (np.diff(sines) < 0).all():
        return all_rows
    z_top = corners[..., 2].max(axis=1)
    z_bottom = corners[..., 2].min(axis=1)
    range_max = np.linalg.norm(corners, axis=2).max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_top = np.where(z_top >= 0, z_top / range_min, z_top / range_max)
        s_bottom = np.where(z_bottom <= 0, z_bottom / range_min, z_bottom / range_max)
    ascending = sines[::-1]
    above = n_rows - np.searchsorted(ascending, s_top, side="right")  # rows with sin > s_top: the top ones
    reach = n_rows - np.searchsorted(ascending, s_bottom, side="left")  # rows with sin >= s_bottom
    row0 = np.maximum(above - 1, 0)
    row1 = np.minimum(reach + 1, n_rows)
    bounded = np.isfinite(s_top) & np.isfinite(s_bottom) & (range_min > 0)
    return np.where(bounded, row0, 0).astype(np.int64), np.where(bounded, row1, n_rows).astype(np.int64)


class Rays:
    """Per-cast ray data as contiguous (h, w) planes, and per-ray terms shared by all primitives.

    Everything here is a function of the directions alone, so casts of one ray grid from several origins
    (a rectified stereo pair) can share one Rays (cast's `rays`): the same arrays, so the same hits.
    """

    def __init__(self, directions: np.ndarray) -> None:
        self.shape = directions.shape
        inv_d = safe_inverse(directions)
        self.d = [np.ascontiguousarray(directions[..., k]) for k in range(3)]
        self.inv = [np.ascontiguousarray(inv_d[..., k]) for k in range(3)]
        for plane in self.d + self.inv:
            plane.setflags(write=False)  # shared between casts: never written
        self.flat_d = [d.reshape(-1) for d in self.d]
        self.flat_inv = [inv.reshape(-1) for inv in self.inv]
        self._square = [None, None, None]
        self._a_sphere = None
        self._a_cylinder: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def square(self, k: int) -> np.ndarray:
        if self._square[k] is None:
            self._square[k] = self.d[k] * self.d[k]
        return self._square[k]

    def a_sphere(self) -> np.ndarray:
        """d . d, as intersect computes it."""
        if self._a_sphere is None:
            self._a_sphere = self.square(0) + self.square(1) + self.square(2)
        return self._a_sphere

    def a_cylinder(self, axis: int) -> tuple[np.ndarray, np.ndarray]:
        """d_i^2 + d_j^2 over the two axes other than `axis`, and where it is above 1e-12."""
        if axis not in self._a_cylinder:
            i, j = [k for k in range(3) if k != axis]
            a = self.square(i) + self.square(j)
            self._a_cylinder[axis] = (a, a > 1e-12)
        return self._a_cylinder[axis]


def _box_closer(lo, hi, origin, rays: Rays, window, t_view: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """intersect() of a box, fused with the depth test: (mask of rays where the box is hit closer
    than t_view, hit t). Same arithmetic as intersect, so the same t bit for bit."""
    t_near = t_far = None
    for k in range(3):
        inv = rays.inv[k][window]
        t1 = (lo[k] - origin[k]) * inv
        t2 = (hi[k] - origin[k]) * inv
        if t_near is None:
            t_near = np.minimum(t1, t2)
            t_far = np.maximum(t1, t2, out=t2)
        else:
            np.maximum(t_near, np.minimum(t1, t2), out=t_near)
            np.minimum(t_far, np.maximum(t1, t2, out=t2), out=t_far)
    mask = t_far >= t_near
    mask &= t_near > _EPS
    mask &= t_near < t_view
    return mask, t_near


def _rect_pixels(rects: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat pixel indices of all pixels of non-empty rects (G, 4): (pixels (E,), owner (E,) the rect
    of each, starts (G,) where each rect's pixels begin), rect by rect, row-major within a rect."""
    r0, r1, c0, c1 = rects.T
    cols = c1 - c0
    sizes = (r1 - r0) * cols
    starts = np.cumsum(sizes) - sizes
    owner = np.repeat(np.arange(len(rects)), sizes)
    local = np.arange(int(sizes.sum())) - starts[owner]
    cols_e = cols[owner]
    pixels = (r0[owner] + local // cols_e) * width + c0[owner] + local % cols_e
    return pixels, owner, starts


def _sphere_t(prims: Primitives, index: np.ndarray, origin, rays: Rays, pixels, owner) -> np.ndarray:
    """intersect() of spheres `index` (G,) at flat `pixels` (E,) of rays, pixel e on sphere owner[e]."""
    lo, hi = take_rows(prims.lo, index), take_rows(prims.hi, index)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * (hi[:, 0] - lo[:, 0])
    oc = origin - centre
    c = oc[:, 0] * oc[:, 0] + oc[:, 1] * oc[:, 1] + oc[:, 2] * oc[:, 2] - radius * radius
    b = np.take(rays.flat_d[0], pixels) * np.take(oc[:, 0], owner)
    b += np.take(rays.flat_d[1], pixels) * np.take(oc[:, 1], owner)
    b += np.take(rays.flat_d[2], pixels) * np.take(oc[:, 2], owner)
    a = np.take(rays.a_sphere().reshape(-1), pixels)
    disc = b * b
    disc -= a * np.take(c, owner)
    with np.errstate(invalid="ignore"):
        t = np.negative(b, out=b)
        t -= np.sqrt(disc)
        t /= a
    return np.where((disc >= 0) & (t > _EPS), t, np.inf)


def _cylinder_t(prims: Primitives, index: np.ndarray, axis: int, origin, rays: Rays, pixels, owner) -> np.ndarray:
    """intersect() of cylinders `index` (G,), all along `axis`, at flat `pixels` (E,), pixel e on owner[e]."""
    i, j = [k for k in range(3) if k != axis]
    lo, hi = take_rows(prims.lo, index), take_rows(prims.hi, index)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * (hi[:, i] - lo[:, i])
    oi, oj = origin[i] - centre[:, i], origin[j] - centre[:, j]
    c = oi * oi + oj * oj - radius * radius
    di = np.take(rays.flat_d[i], pixels)
    dj = np.take(rays.flat_d[j], pixels)
    a_full, a_ok = rays.a_cylinder(axis)
    a = np.take(a_full.reshape(-1), pixels)
    oi_e, oj_e = np.take(oi, owner), np.take(oj, owner)
    b = oi_e * di
    b += oj_e * dj
    disc = b * b
    disc -= a * np.take(c, owner)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = np.negative(b, out=b)
        t_side -= np.sqrt(disc)
        t_side /= a
    along = t_side * np.take(rays.flat_d[axis], pixels)
    along += origin[axis]
    lo_axis, hi_axis = np.take(lo[:, axis], owner), np.take(hi[:, axis], owner)
    on_side = disc >= 0
    on_side &= np.take(a_ok.reshape(-1), pixels)
    on_side &= t_side > _EPS
    on_side &= along >= lo_axis
    on_side &= along <= hi_axis
    best = np.where(on_side, t_side, np.inf)
    inv_axis = np.take(rays.flat_inv[axis], pixels)
    r2 = np.take(radius * radius, owner)
    for plane in (lo[:, axis], hi[:, axis]):
        t_cap = np.take(plane - origin[axis], owner) * inv_axis
        ri = t_cap * di
        ri += oi_e
        rj = t_cap * dj
        rj += oj_e
        ri *= ri
        rj *= rj
        ri += rj
        ok = ri <= r2
        ok &= t_cap > _EPS
        ok &= t_cap < best
        np.copyto(best, t_cap, where=ok)
    return best


def _draw_batch(
    prims: Primitives,
    index: np.ndarray,
    rank: np.ndarray,
    rects: np.ndarray,
    bounds: np.ndarray,
    origin: np.ndarray,
    rays: Rays,
    t_buf: np.ndarray,
    ids: np.ndarray,
    rank_of_id: np.ndarray,
) -> None:
    """Draw primitives `index` (spheres and cylinders) into t_buf / ids all at once, as drawing them
    one by one in depth order among the others would: a pixel takes the least (t, rank) of its
    current primitive and theirs, rank being the position in the depth order (the ground first)."""
    width = t_buf.shape[1]
    t_flat, ids_flat = t_buf.reshape(-1), ids.reshape(-1)
    # Grouped by shape (spheres, then cylinders along x, y, z), so that each group's pixels are contiguous.
    kind = prims.kind[index]
    group = np.where(kind == SPHERE, 0, 1 + prims.axis[index].astype(np.int64))
    if ((group < 0) | (group > 3)).any():
        raise ValueError("cylinder axis must be 0, 1 or 2")
    keep = np.flatnonzero((rects[:, 1] > rects[:, 0]) & (rects[:, 3] > rects[:, 2]))  # non-empty rects
    keep = keep[np.argsort(group[keep], kind="stable")]
    index, rank, rects, bounds, group = index[keep], rank[keep], rects[keep], bounds[keep], group[keep]
    if index.size == 0:
        return
    pixels, owner, starts = _rect_pixels(rects, width)
    t_now = np.take(t_flat, pixels)
    # Fully hidden primitives are skipped; strictly, as one of lower rank wins a tie.
    live = bounds <= np.maximum.reduceat(t_now, starts)
    if not live.all():
        index, rank, group = index[live], rank[live], group[live]
        at = np.flatnonzero(np.take(live, owner))
        pixels, t_now = np.take(pixels, at), np.take(t_now, at)
        owner = (np.cumsum(live) - 1)[np.take(owner, at)]
    t_new = np.empty(pixels.size)
    prim_bounds = np.searchsorted(group, np.arange(5))  # group g: primitives [prim_bounds[g], prim_bounds[g + 1])
    pixel_bounds = np.searchsorted(owner, prim_bounds)
    for g in range(4):
        p0, p1 = prim_bounds[g], prim_bounds[g + 1]
        if p1 == p0:
            continue
        e0, e1 = pixel_bounds[g], pixel_bounds[g + 1]
        px, local = pixels[e0:e1], owner[e0:e1] - p0
        if g == 0:
            t_new[e0:e1] = _sphere_t(prims, index[p0:p1], origin, rays, px, local)
        else:
            t_new[e0:e1] = _cylinder_t(prims, index[p0:p1], g - 1, origin, rays, px, local)
    rank_e = np.take(rank, owner)
    rank_now = np.take(rank_of_id, np.take(ids_flat, pixels) + 2)
    wins = (t_new < t_now) | ((t_new == t_now) & (rank_e < rank_now) & (t_new < np.inf))
    win = np.flatnonzero(wins)
    if win.size == 0:
        return
    px, t_w, r_w = np.take(pixels, win), np.take(t_new, win), np.take(rank_e, win)
    id_w = np.take(index, np.take(owner, win))
    order = np.lexsort((r_w, t_w, px))  # per pixel, the least (t, rank) first
    px, t_w, id_w = px[order], t_w[order], id_w[order]
    first = np.ones(px.size, dtype=bool)
    first[1:] = px[1:] != px[:-1]
    t_flat[px[first]] = t_w[first]
    ids_flat[px[first]] = id_w[first]


def cast(
    prims: Primitives,
    origin: np.ndarray,
    directions: np.ndarray,
    rects: np.ndarray,
    lower_bounds: np.ndarray,
    visible: np.ndarray,
    max_t: float,
    ground_max_t: float | None = None,
    rays: Rays | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """First hits of the ray grid `directions` (h, w, 3) (world) from `origin` (3,).

    rects, lower_bounds, visible: from camera_rects or lidar_rects (lower_bounds in units of t).
    rays: Rays(directions), to share its per-ray terms with other casts of the same directions (built here
    if None).
    Returns t (h, w) (inf for sky) and ids (h, w) int32: primitive index, GROUND or SKY.
    Primitive hits beyond max_t count as sky, ground hits beyond ground_max_t (default max_t).
    Each primitive's hits are exactly intersect()'s (the same arithmetic, fused with the depth test).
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
    if rays is None:
        rays = Rays(directions)
    elif rays.shape != directions.shape:
        raise ValueError(f"rays are of directions {rays.shape}, not of these {directions.shape}")
    candidates = np.flatnonzero(visible & (lower_bounds < max_t))
    order = candidates[np.argsort(lower_bounds[candidates], kind="stable")]
    kind = prims.kind[order]
    unknown = ~np.isin(kind, (BOX, SPHERE, CYLINDER))
    if unknown.any():
        index = int(order[np.argmax(unknown)])
        raise ValueError(f"unknown primitive kind {prims.kind[index]} at index {index}")
    # The result is, per ray, the least (t, depth-order rank) over the ground (rank -1) and all
    # primitives. Boxes, the big occluders, are drawn one by one in depth order (a strict t < test
    # then suffices, and hidden ones are skipped); the many small spheres and cylinders afterwards,
    # all at once, comparing ranks on ties.
    boxes = np.flatnonzero(kind == BOX)
    for index, (r0, r1, c0, c1), bound, lo, hi in zip(
        order[boxes].tolist(),
        rects[order[boxes]].tolist(),
        lower_bounds[order[boxes]].tolist(),
        prims.lo[order[boxes]],
        prims.hi[order[boxes]],
    ):
        window = (slice(r0, r1), slice(c0, c1))
        t_view = t_buf[window]
        if bound >= t_view.max():
            continue  # fully hidden behind what is already drawn
        closer, t = _box_closer(lo, hi, origin, rays, window, t_view)
        np.copyto(t_view, t, where=closer)
        np.copyto(ids[window], index, where=closer)
    rest = np.flatnonzero(kind != BOX)
    if rest.size:
        rank_of_id = np.full(len(prims) + 2, -1, dtype=np.int64)  # indexed by id + 2: GROUND, SKY -> -1
        rank_of_id[order + 2] = np.arange(order.size)
        batch = order[rest]
        _draw_batch(prims, batch, rest, rects[batch], lower_bounds[batch], origin, rays, t_buf, ids, rank_of_id)
    far = (t_buf >= max_t) & (ids != GROUND)
    t_buf[far] = np.inf
    ids[far] = SKY
    return t_buf, ids
