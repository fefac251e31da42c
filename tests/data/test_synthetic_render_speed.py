"""The synthetic renderer's fast paths give exactly (bit for bit) what straightforward implementations give.

The world's bytes must not change when the renderer is made faster (trained checkpoints and published
results depend on them), so each optimised function is checked here against a plain reference version
(the renderer's earlier code) on random input built to hit the edge cases: lattice cells of negative
coordinates, faded-out noise octaves, equidistant faces, and exact depth ties between primitives.
"""

from __future__ import annotations

import numpy as np
import pytest

from superdepth.data.synthetic import materials, noise, raycast, render, scene
from superdepth.data.synthetic.rig import make_rig
from superdepth.data.synthetic.scene import BOX, CYLINDER, SPHERE, Primitives, put_rows, take_rows


def same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


# ---------------------------------------------------------------- reference implementations

_M1, _M2, _M3 = np.uint32(0x8DA6B343), np.uint32(0xD8163841), np.uint32(0xCB1AB31F)
_MIX1, _MIX2 = np.uint32(0x85EBCA6B), np.uint32(0xC2B2AE35)


def ref_hash_to_unit(ix, iy, salt, iz=0):
    with np.errstate(over="ignore"):
        h = np.asarray(ix).astype(np.int64).astype(np.uint32) * _M1
        h ^= np.asarray(iy).astype(np.int64).astype(np.uint32) * _M2
        h ^= np.asarray(iz).astype(np.int64).astype(np.uint32) * _M3
        h ^= np.asarray(salt).astype(np.int64).astype(np.uint32)
        h ^= h >> np.uint32(16)
        h *= _MIX1
        h ^= h >> np.uint32(13)
        h *= _MIX2
        h ^= h >> np.uint32(16)
    return h.astype(np.float64) * (1.0 / 4294967296.0)


def ref_value_noise(x, y, salt):
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    sx = fx * fx * (3.0 - 2.0 * fx)
    sy = fy * fy * (3.0 - 2.0 * fy)
    ix, iy = x0.astype(np.int64), y0.astype(np.int64)
    n00 = ref_hash_to_unit(ix, iy, salt)
    n10 = ref_hash_to_unit(ix + 1, iy, salt)
    n01 = ref_hash_to_unit(ix, iy + 1, salt)
    n11 = ref_hash_to_unit(ix + 1, iy + 1, salt)
    top = n00 + sx * (n10 - n00)
    bottom = n01 + sx * (n11 - n01)
    return top + sy * (bottom - top)


def ref_fractal_noise(x, y, salt, *, scale, octaves, footprint=0.0, gain=0.5):
    total = np.zeros(np.broadcast(x, y).shape)
    amplitude, norm, wavelength = 1.0, 0.0, scale
    for octave in range(octaves):
        weight = np.clip(wavelength / (4.0 * np.asarray(footprint) + 1e-9) - 1.0, 0.0, 1.0)
        octave_noise = ref_value_noise(x / wavelength, y / wavelength, np.asarray(salt) + 7919 * octave)
        total += amplitude * weight * (octave_noise - 0.5)
        norm += amplitude
        amplitude *= gain
        wavelength *= 0.5
    return total / norm * 1.6


def ref_surface_normals(prims, ids, points):
    normals = np.zeros_like(points)
    kind = prims.kind[ids]
    box = np.flatnonzero(kind == BOX)
    if box.size:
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
        on_cap = (np.minimum(gap_lo, gap_hi) < side_gap)[:, None]
        normals[cyl] = np.where(on_cap, onehot * cap_sign[:, None], radial)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def ref_camera_rects(prims, world_from_cam, K, width, height, near, far):
    cam_from_world = np.linalg.inv(world_from_cam)
    corners = raycast.rotate(raycast.aabb_corners(prims), cam_from_world[:3, :3]) + cam_from_world[:3, 3]
    a, b = corners[:, raycast._EDGES[:, 0]], corners[:, raycast._EDGES[:, 1]]
    za, zb = a[..., 2], b[..., 2]
    crossing = (za - near) * (zb - near) < 0
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(crossing, (near - za) / (zb - za), 0.0)
    cut = a + s[..., None] * (b - a)
    points = np.concatenate([corners, cut], axis=1)
    valid = np.concatenate([corners[..., 2] >= near, crossing], axis=1)
    z = np.where(valid, np.maximum(points[..., 2], near), np.inf)
    zz = np.maximum(np.where(valid, points[..., 2], 1.0), near * 0.999)
    u = K[0, 0] * points[..., 0] / zz + K[0, 2]
    v = K[1, 1] * points[..., 1] / zz + K[1, 2]
    u_min, u_max = np.where(valid, u, 1e9).min(axis=1), np.where(valid, u, -1e9).max(axis=1)
    v_min, v_max = np.where(valid, v, 1e9).min(axis=1), np.where(valid, v, -1e9).max(axis=1)
    z_min = z.min(axis=1)
    col0 = np.clip(np.floor(u_min) - 1, 0, width).astype(np.int64)
    col1 = np.clip(np.ceil(u_max) + 2, 0, width).astype(np.int64)
    row0 = np.clip(np.floor(v_min) - 1, 0, height).astype(np.int64)
    row1 = np.clip(np.ceil(v_max) + 2, 0, height).astype(np.int64)
    visible = valid.any(axis=1) & (col1 > col0) & (row1 > row0) & (z_min < far)
    return np.stack([row0, row1, col0, col1], axis=1), z_min, visible


def ref_cast(prims, origin, directions, rects, lower_bounds, visible, max_t, ground_max_t=None):
    """The plain z-buffer: every primitive in depth order, intersect() on its rectangle, strict t < test."""
    h, w = directions.shape[:2]
    t_buf = np.full((h, w), np.inf)
    ids = np.full((h, w), raycast.SKY, dtype=np.int32)
    dz = directions[..., 2]
    with np.errstate(divide="ignore"):
        t_ground = np.where(dz < -1e-12, -origin[2] / np.where(dz < -1e-12, dz, -1.0), np.inf)
    ground = t_ground < (max_t if ground_max_t is None else ground_max_t)
    t_buf[ground] = t_ground[ground]
    ids[ground] = raycast.GROUND
    inv_d = raycast.safe_inverse(directions)
    candidates = np.flatnonzero(visible & (lower_bounds < max_t))
    for index in candidates[np.argsort(lower_bounds[candidates], kind="stable")]:
        r0, r1, c0, c1 = rects[index]
        t = raycast.intersect(prims, int(index), origin, directions[r0:r1, c0:c1], inv_d[r0:r1, c0:c1])
        t_view = t_buf[r0:r1, c0:c1]
        closer = t < t_view
        t_view[closer] = t[closer]
        ids[r0:r1, c0:c1][closer] = index
    far = (t_buf >= max_t) & (ids != raycast.GROUND)
    t_buf[far] = np.inf
    ids[far] = raycast.SKY
    return t_buf, ids


def ref_asphalt(points, footprint, salt):
    x, y = points[:, 0], points[:, 1]
    grey = 0.11 + 0.035 * ref_fractal_noise(x, y, salt, scale=6.0, octaves=4, footprint=footprint)
    grey = grey + 0.04 * ref_fractal_noise(x, y, salt + 1, scale=0.12, octaves=3, footprint=footprint)
    pitch, half = scene.BLOCK_PITCH, scene.ROAD_WIDTH / 2
    ox = x - np.round(x / pitch) * pitch
    oy = y - np.round(y / pitch) * pitch
    paint = np.zeros_like(x, dtype=bool)
    for across, along in ((ox, oy), (oy, ox)):
        on_road = (np.abs(across) < half) & (np.abs(along) > half)
        lane = (np.abs(across) < 0.07) & ((np.abs(along) % 9.0) < 3.5)
        parking = np.abs(np.abs(across) - (half - 2.4)) < 0.06
        near_junction = (np.abs(along) > half + 0.6) & (np.abs(along) < half + 3.6)
        zebra = near_junction & ((across % 1.0) < 0.5) & (np.abs(across) < half - 0.4)
        paint |= on_road & (lane | parking | zebra)
    wear = 0.78 + 0.12 * ref_fractal_noise(x, y, salt + 2, scale=1.5, octaves=3, footprint=footprint)
    visible_paint = np.clip(2.0 * 0.15 / (0.25 * footprint + 1e-9) - 1.0, 0.0, 1.0)
    albedo = grey + paint * visible_paint * (wear - grey)
    return np.repeat(albedo[:, None], 3, axis=1) * np.array([1.0, 1.0, 1.04])


def ref_sidewalk(points, normals, params, footprint):
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    x0, x1, y0, y1 = params[:, 4], params[:, 5], params[:, 6], params[:, 7]
    edge = np.minimum(np.minimum(x - x0, x1 - x), np.minimum(y - y0, y1 - y))
    salt = 101
    concrete = 0.5 + 0.06 * ref_fractal_noise(x + y, z * 3, salt, scale=0.8, octaves=3, footprint=footprint)
    tile = 0.4
    tx, ty = np.floor(x / tile), np.floor(y / tile)
    jitter = ref_hash_to_unit(tx, ty, salt + 1) - 0.5
    fx, fy = x / tile - tx, y / tile - ty
    grout = (np.minimum(np.minimum(fx, 1 - fx), np.minimum(fy, 1 - fy)) < 0.04) * materials._lod(0.03, footprint)
    paving = (0.42 + 0.08 * jitter) * (1 - 0.35 * grout)
    paving = paving + 0.04 * ref_fractal_noise(x, y, salt + 2, scale=0.5, octaves=3, footprint=footprint)
    grass_n = ref_fractal_noise(x, y, salt + 3, scale=3.0, octaves=5, footprint=footprint)
    grass = np.array([0.10, 0.22, 0.06]) * (1.0 + 0.9 * grass_n)[:, None]
    top = normals[:, 2] > 0.5
    kerb = edge < 0.25
    grey = np.where(kerb, concrete + 0.08, paving)
    albedo = np.repeat(grey[:, None], 3, axis=1)
    albedo = np.where((top & (edge > scene.SIDEWALK_WIDTH))[:, None], grass, albedo)
    return np.where((~top)[:, None], np.repeat(concrete[:, None], 3, axis=1) + 0.05, albedo)


def ref_facade(points, normals, params, footprint):
    lod = materials._lod
    colour = params[:, :3]
    style, window_pitch, floor_height, door_every, salt = (params[:, k] for k in range(3, 8))
    along, up = materials._face_coordinates(points, normals)
    height = up - scene.KERB_HEIGHT
    row = np.floor(height / 0.075)
    shifted = along / 0.24 + 0.5 * (row % 2)
    col = np.floor(shifted)
    brick_shade = 0.82 + 0.36 * ref_hash_to_unit(col, row, salt.astype(np.int64))
    mortar = ((shifted - col < 0.05) | (height / 0.075 - row < 0.14)) * lod(0.02, footprint)
    brick_detail = lod(0.075, footprint)
    brick = (1 - brick_detail) * 1.0 + brick_detail * brick_shade
    brick = brick * (1 - mortar) + 1.25 * mortar
    plaster = 1.0 + 0.18 * ref_fractal_noise(along, height, salt, scale=3.0, octaves=5, footprint=footprint)
    streaks = ref_fractal_noise(along * 3, height * 0.4, salt + 9, scale=2.0, octaves=2, footprint=footprint)
    grime = 1.0 - 0.12 * np.clip(streaks, 0, 1)
    shade = np.where(style == 0, brick, plaster) * grime
    albedo = colour * shade[:, None]
    floor = np.floor(height / floor_height)
    in_floor = height - floor * floor_height
    bay = np.floor(along / window_pitch)
    across = along - (bay + 0.5) * window_pitch
    is_door = (floor == 0) & (np.mod(bay, np.maximum(door_every, 1)) == 0)
    w_half = np.where(is_door, 0.6, 0.65)
    bottom = np.where(is_door, 0.0, 0.9)
    top = np.where(is_door, 2.3, 2.3)
    inside = (np.abs(across) < w_half) & (in_floor > bottom) & (in_floor < top)
    frame = inside & ((w_half - np.abs(across) < 0.07) | (in_floor - bottom < 0.07) | (top - in_floor < 0.07))
    lit = ref_hash_to_unit(bay, floor, salt.astype(np.int64) + 3)
    glass = np.stack([0.10 + 0.05 * lit, 0.13 + 0.05 * lit, 0.17 + 0.06 * lit], axis=1)
    glass = glass * (1 + 0.3 * (in_floor - bottom)[:, None] / 1.4)
    door = np.array([0.25, 0.15, 0.08]) * (0.8 + 0.4 * lit[:, None])
    wall = np.abs(normals[:, 2]) < 0.5
    albedo = np.where((wall & inside & ~frame & ~is_door)[:, None], glass, albedo)
    albedo = np.where((wall & inside & ~frame & is_door)[:, None], door, albedo)
    albedo = np.where((wall & frame)[:, None], 0.75, albedo)
    roof = 0.3 + 0.06 * ref_fractal_noise(points[:, 0], points[:, 1], 55, scale=1.0, octaves=4, footprint=footprint)
    return np.where(wall[:, None], albedo, np.repeat(roof[:, None], 3, axis=1))


def ref_to_srgb8(radiance, gain, noise_):
    value = np.clip(radiance * gain, 0.0, 1.0) ** (1.0 / 2.2)
    if noise_ is not None:
        value = value + noise_
    return np.clip(np.round(value * 255.0), 0, 255).astype(np.uint8)


# ---------------------------------------------------------------- random input


def random_footprint(rng, n):
    footprint = 10.0 ** rng.uniform(-3.5, 0.5, n)
    footprint[rng.random(n) < 0.05] = 0.0
    return footprint


def random_prims(rng, n, centre, spread) -> Primitives:
    """Boxes, spheres and cylinders along each axis, with duplicates and shared faces (exact depth ties)."""
    lo, hi, kind, axis = [], [], [], []
    for _ in range(n):
        c = centre + rng.uniform(-spread, spread, 3)
        c[2] = abs(c[2])
        k = rng.choice([BOX, SPHERE, CYLINDER])
        if k == BOX:
            half = rng.uniform(0.05, 3.0, 3)
            a = 0
        elif k == SPHERE:
            half = np.full(3, rng.uniform(0.1, 2.0))
            a = 0
        else:
            a = int(rng.integers(3))
            half = np.full(3, rng.uniform(0.03, 1.0))
            half[a] = rng.uniform(0.01, 3.0)
        lo.append(c - half), hi.append(c + half), kind.append(k), axis.append(a)
        if rng.random() < 0.15:  # an exact duplicate
            lo.append(lo[-1]), hi.append(hi[-1]), kind.append(k), axis.append(a)
        if k == BOX and rng.random() < 0.3:  # a box or an x cylinder sharing the near x face
            cyl = rng.random() < 0.5
            extent = np.minimum(half[1], half[2])
            l2, h2 = lo[-1].copy(), hi[-1].copy()
            h2[0] = l2[0] + rng.uniform(0.1, 2.0)
            if cyl:
                mid = 0.5 * (l2 + h2)
                r = rng.uniform(0.05, 1.6) * extent  # larger than the face too: the cylinder may come first
                l2[1:], h2[1:] = mid[1:] - r, mid[1:] + r
            lo.append(l2), hi.append(h2), kind.append(CYLINDER if cyl else BOX), axis.append(0)
    m = len(lo)
    params = rng.uniform(0, 1, (m, scene.N_PARAMS))
    return Primitives(
        np.array(lo),
        np.array(hi),
        np.array(kind, np.int8),
        np.array(axis, np.int8),
        rng.integers(1, 10, m).astype(np.int16),
        params,
    )


# ---------------------------------------------------------------- tests


def test_noise_equals_reference():
    rng = np.random.default_rng(0)
    for trial in range(12):
        n = int(rng.integers(0, 3000))
        x = rng.normal(0, 10 ** rng.uniform(-1, 4), n)
        y = rng.normal(0, 10 ** rng.uniform(-1, 4), n)
        footprint = random_footprint(rng, n)
        if n and trial == 3:
            footprint[0] = np.nan
        salt = rng.integers(0, 1 << 30, n).astype(float) if trial % 2 else int(rng.integers(1 << 30))
        for kw in (
            dict(scale=0.12, octaves=3, footprint=footprint),
            dict(scale=3.0, octaves=5, footprint=footprint),
            dict(scale=3.0, octaves=4),
            dict(scale=1.5, octaves=3, footprint=0.01),
        ):
            assert same(noise.fractal_noise(x, y, salt, **kw), ref_fractal_noise(x, y, salt, **kw))
        ix, iy = np.floor(x), np.floor(y)
        assert same(noise.hash_to_unit(ix, iy, salt), ref_hash_to_unit(ix, iy, salt))
        assert same(noise.hash_to_unit(ix, iy, salt, ix), ref_hash_to_unit(ix, iy, salt, ix))
        assert same(noise.value_noise(x, y, salt), ref_value_noise(x, y, salt))
    # Non-finite coordinates and 2-D input take the dense path.
    x = np.array([0.5, np.inf, -3.2, np.nan])
    with np.errstate(invalid="ignore"):
        assert same(
            noise.fractal_noise(x, x, 7, scale=1.0, octaves=3, footprint=np.ones(4)),
            ref_fractal_noise(x, x, 7, scale=1.0, octaves=3, footprint=np.ones(4)),
        )
    grid = rng.normal(0, 50, (7, 9))
    assert same(
        noise.fractal_noise(grid, grid.T[:1].T, 3, scale=2.0, octaves=3),
        ref_fractal_noise(grid, grid.T[:1].T, 3, scale=2.0, octaves=3),
    )


def test_row_helpers_equal_fancy_indexing():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(50, 3))
    index = rng.permutation(50)[:20]
    assert same(take_rows(a, index), a[index])
    for values in (rng.normal(size=(20, 3)), rng.normal(size=(20, 1)), 0.5):
        out, expected = np.zeros((50, 3)), np.zeros((50, 3))
        put_rows(out, index, values)
        expected[index] = values
        assert same(out, expected)
    prims = random_prims(rng, 30, np.zeros(3), 10.0)
    mask = rng.random(len(prims)) < 0.5
    some = index[index < len(prims)]
    fields = ("lo", "hi", "kind", "axis", "material", "params")
    for sub, rows in ((prims.subset(mask), mask), (prims.subset(some), some)):
        assert all(same(getattr(sub, f), getattr(prims, f)[rows]) for f in fields)


def test_surface_normals_equal_reference():
    rng = np.random.default_rng(2)
    prims = random_prims(rng, 80, np.zeros(3), 20.0)
    ids = rng.integers(0, len(prims), 4000)
    lo, hi = prims.lo[ids], prims.hi[ids]
    # Points on and near the surfaces, including corners, edge midpoints and box centres (face ties).
    u = rng.random((ids.size, 3))
    points = lo + u * (hi - lo)
    snap = rng.integers(0, 3, (ids.size, 3))
    points = np.where(snap == 0, lo, np.where(snap == 1, hi, points))
    points[::7] = 0.5 * (lo[::7] + hi[::7])
    assert same(raycast.surface_normals(prims, ids, points), ref_surface_normals(prims, ids, points))


def _camera_setup(rng, width=96, height=32):
    rig = make_rig(width, height)
    pose = np.eye(4)
    pose[:3, 3] = [rng.uniform(-5, 5), rng.uniform(-5, 5), 0.0]
    return rig, pose @ rig.vehicle_from_cam2, pose @ rig.vehicle_from_lidar


def test_camera_rects_and_cast_equal_the_plain_z_buffer():
    for seed in range(4):
        rng = np.random.default_rng(10 + seed)
        rig, world_from_cam, _ = _camera_setup(rng)
        prims = random_prims(rng, 120, world_from_cam[:3, 3] + [15.0, 0.0, 0.0], 16.0)
        args = (prims, world_from_cam, rig.K, rig.width, rig.height, render.NEAR_M, render.MAX_DEPTH_M)
        rects, z_min, visible = raycast.camera_rects(*args)
        ref = ref_camera_rects(*args)
        assert same(rects, ref[0]) and same(z_min, ref[1]) and same(visible, ref[2])
        assert (~visible).any()  # some boxes are behind the camera
        directions = raycast.rotate(rig.camera_rays(), world_from_cam[:3, :3])
        origin = world_from_cam[:3, 3]
        cast_args = (prims, origin, directions, rects, z_min, visible, render.MAX_DEPTH_M, 500.0)
        t, ids = raycast.cast(*cast_args)
        t_ref, ids_ref = ref_cast(*cast_args)
        assert same(t, t_ref) and same(ids, ids_ref)
        assert (ids >= 0).mean() > 0.2


def test_lidar_rects_and_cast_equal_the_plain_z_buffer():
    for seed in range(4):
        rng = np.random.default_rng(20 + seed)
        rig, _, world_from_lidar = _camera_setup(rng)
        rig = make_rig(96, 32, lidar_azimuth_step_deg=1.0)
        prims = random_prims(rng, 200, world_from_lidar[:3, 3] + [15.0, 0.0, 0.0], 15.0)
        rays = rig.lidar_rays()
        directions = raycast.rotate(rays, world_from_lidar[:3, :3])
        origin = world_from_lidar[:3, 3]
        common = (prims, world_from_lidar, rig.lidar_azimuth_deg, rays.shape[0], rig.lidar_max_range)
        all_rows = raycast.lidar_rects(*common)
        rows = raycast.lidar_rects(*common, rig.lidar_elevation_deg)
        assert same(all_rows[1], rows[1])
        assert (all_rows[0][:, 1] - all_rows[0][:, 0] == rays.shape[0]).all()
        narrowed = rows[2] & (rows[0][:, 1] - rows[0][:, 0] < rays.shape[0])
        assert narrowed.any()  # the row bounds do cut
        expected = ref_cast(prims, origin, directions, *all_rows, rig.lidar_max_range)
        assert (expected[1] >= 0).mean() > 0.1  # the scan sees primitives
        for rects, range_min, visible in (all_rows, rows):
            t, ids = raycast.cast(prims, origin, directions, rects, range_min, visible, rig.lidar_max_range)
            assert same(t, expected[0]) and same(ids, expected[1])


def test_cast_with_shared_rays_equals_a_cast_with_its_own():
    """A stereo pair's casts share one raycast.Rays (the per-ray terms of their common directions): each
    cast equals one that builds its own, the later ones finding the lazily computed terms already there."""
    rng = np.random.default_rng(30)
    rig, world_from_cam, _ = _camera_setup(rng)
    prims = random_prims(rng, 120, world_from_cam[:3, 3] + [15.0, 0.0, 0.0], 16.0)
    directions = raycast.rotate(rig.camera_rays(), world_from_cam[:3, :3])
    shared = raycast.Rays(directions)
    for offset in (0.0, -0.54, 0.31):  # along the camera x axis, as the right camera sits
        pose = world_from_cam.copy()
        pose[:3, 3] += offset * pose[:3, 0]
        rects, z_min, visible = raycast.camera_rects(
            prims, pose, rig.K, rig.width, rig.height, render.NEAR_M, render.MAX_DEPTH_M
        )
        args = (prims, pose[:3, 3], directions, rects, z_min, visible, render.MAX_DEPTH_M, 500.0)
        t, ids = raycast.cast(*args, rays=shared)
        t_own, ids_own = raycast.cast(*args)
        assert same(t, t_own) and same(ids, ids_own)
        assert (ids >= 0).mean() > 0.2
    with pytest.raises(ValueError, match="rays are of directions"):
        raycast.cast(*args, rays=raycast.Rays(directions[:-1]))


def test_row_helpers_equal_numpy_reductions():
    """render's 3-column |dot| and norm are numpy's axis-1 reductions bit for bit (zeros of either sign,
    infinities, NaN, subnormals, any row count), and a view's rays are the plain computation's."""
    rng = np.random.default_rng(31)
    specials = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 5e-324, -1e-310, 1e308, -1e308])
    edge_rows = np.array([[-0.0, -0.0, -0.0], [0.0, -0.0, -0.0], [np.inf, -np.inf, 1.0], [np.nan, 1.0, -np.nan]])
    for m in [*range(0, 40), 1000, 16384, 16387]:
        a = rng.normal(size=(m, 3)) * 10.0 ** rng.uniform(-8, 8, (m, 3))
        b = rng.normal(size=(m, 3)) * 10.0 ** rng.uniform(-8, 8, (m, 3))
        for x in (a, b):
            pick = rng.random((m, 3)) < 0.1
            x[pick] = rng.choice(specials, int(pick.sum()))
        if m >= len(edge_rows):
            a[: len(edge_rows)] = edge_rows
            b[: len(edge_rows)] = 1.0
        with np.errstate(invalid="ignore", over="ignore", under="ignore"):
            assert same(render._abs_row_dot3(a, b), np.abs(np.sum(a * b, axis=1)))
            assert same(render._row_norm3(a), np.linalg.norm(a, axis=1))
    rig = make_rig(96, 32)
    rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    view = render._View.of(rig, rotation)
    flat = raycast.rotate(rig.camera_rays(), rotation).reshape(-1, 3)
    length = np.linalg.norm(flat, axis=1, keepdims=True)
    assert same(view.flat, flat) and same(view.length, length[:, 0]) and same(view.unit, flat / length)


def test_materials_equal_reference():
    rng = np.random.default_rng(3)
    n = 6000
    points = np.stack([rng.uniform(-200, 200, n), rng.uniform(-200, 200, n), rng.uniform(0, 20, n)], axis=1)
    axis = rng.integers(0, 3, n)
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis] = rng.choice([-1.0, 1.0], n)
    footprint = random_footprint(rng, n)
    params = rng.uniform(0, 1, (n, scene.N_PARAMS))
    params[:, 3] = rng.integers(0, 2, n)  # brick or plaster
    params[:, 4] = rng.uniform(2.4, 3.6, n)  # window pitch
    params[:, 5] = rng.uniform(2.9, 3.4, n)  # floor height
    params[:, 6] = rng.integers(3, 7, n)  # door every
    params[:, 7] = rng.integers(0, 1 << 30, n)  # salt
    facade_points = points.copy()
    facade_points[:, 2] = rng.uniform(0.15, 3.0, n)  # ground floor: doors
    for p in (points, facade_points):
        assert same(materials._facade(p, normals, params, footprint), ref_facade(p, normals, params, footprint))
    slab = np.stack(
        [
            points[:, 0] - rng.uniform(0, 6, n),
            points[:, 0] + rng.uniform(0, 6, n),
            points[:, 1] - rng.uniform(0, 6, n),
            points[:, 1] + rng.uniform(0, 6, n),
        ],
        axis=1,
    )
    side_params = params.copy()
    side_params[:, 4:8] = slab
    assert same(
        materials._sidewalk(points, normals, side_params, footprint),
        ref_sidewalk(points, normals, side_params, footprint),
    )
    road = points.copy()
    road[:, 2] = 0.0
    near_road = road[: n // 2, :2]  # within 9 m of a road centre line: lanes, parking lines, zebras
    near_road[:] = np.round(near_road / scene.BLOCK_PITCH) * scene.BLOCK_PITCH + rng.uniform(-9, 9, near_road.shape)
    assert same(materials.asphalt(road, footprint, 12345), ref_asphalt(road, footprint, 12345))


def test_sensor_quantisation_equals_reference(monkeypatch):
    monkeypatch.setattr(render, "_CHUNK", 7)  # many chunks, the last one partial
    rng = np.random.default_rng(4)
    radiance = rng.uniform(-0.1, 1.3, (5, 11, 3))
    noise_ = rng.normal(0, 0.01, radiance.shape)
    for gain, nz in ((1.0, None), (1.02, noise_), (0.97, noise_)):
        assert same(render.to_srgb8(radiance, gain, nz), ref_to_srgb8(radiance, gain, nz))


@pytest.mark.parametrize("chunk", [render._CHUNK, 500])
def test_stereo_frame_equals_separate_camera_renders(monkeypatch, chunk):
    """render_frame shares ray directions and sky between the two cameras: each equals its own render."""
    from superdepth.data.synthetic.path import drive_path

    monkeypatch.setattr(render, "_CHUNK", chunk)
    rig = make_rig(128, 40)
    poses = drive_path(0, 0, 3)
    drive = render.DriveScene.build(0, poses)
    pose = poses[1]
    frame = render.render_frame(drive, rig, pose, None, np.random.default_rng(0), right_gain=1.03)
    prims = drive.near(pose[:3, 3], render.MAX_DEPTH_M + 20.0)
    for camera, image, depth, gain in (
        (rig.vehicle_from_cam2, frame.left, frame.depth_left, 1.0),
        (rig.vehicle_from_cam3, frame.right, frame.depth_right, 1.03),
    ):
        alone = render.render_camera(drive, prims, rig, pose @ camera)
        assert same(depth, alone.depth)
        assert same(image, ref_to_srgb8(alone.radiance, gain, None))
    assert (frame.depth_left == 0).any() and (frame.depth_left > 0).mean() > 0.5  # sky and surfaces
