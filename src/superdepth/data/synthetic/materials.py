"""Surface appearance: procedural albedo per material and Lambertian shading.

Albedo depends only on the surface point, its normal and the primitive's parameters, never on the
viewing camera, so a point has the same colour in both views (the photometric assumption holds
exactly, up to the optional sensor model). `footprint` (metres per pixel on the surface) fades out
pattern detail too fine to be resolved, the texture analogue of a mip-map.
"""

from __future__ import annotations

import numpy as np

from . import scene
from .noise import fractal_noise, hash_to_unit
from .scene import put_rows, take_rows

AMBIENT = 0.42
SUN = 0.78


def _lod(feature_m: float, footprint: np.ndarray) -> np.ndarray:
    """1 where a pattern of size feature_m is resolved, fading to 0 when a pixel covers it."""
    return np.clip(feature_m / (3.0 * footprint + 1e-9) - 0.5, 0.0, 1.0)


def _face_coordinates(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two in-plane coordinates (metres) of points on axis-aligned faces: (along, up) on walls."""
    wall_x = np.abs(normals[:, 0]) > 0.5
    wall_y = np.abs(normals[:, 1]) > 0.5
    along = np.where(wall_x, points[:, 1], points[:, 0])
    up = np.where(wall_x | wall_y, points[:, 2], points[:, 1])
    return along, up


def asphalt(points: np.ndarray, footprint: np.ndarray, salt: int) -> np.ndarray:
    """Road surface at points (M, 3) on z = 0: asphalt grain, lane paint, zebra crossings."""
    x, y = points[:, 0], points[:, 1]
    grey = 0.11 + 0.035 * fractal_noise(x, y, salt, scale=6.0, octaves=4, footprint=footprint)
    grey = grey + 0.04 * fractal_noise(x, y, salt + 1, scale=0.12, octaves=3, footprint=footprint)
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
    # Paint lines fade into the asphalt once narrower than a pixel across (footprint * 0.25 undoes the
    # grazing-angle stretch of the footprint) instead of aliasing into speckle near the horizon.
    visible_paint = np.clip(2.0 * 0.15 / (0.25 * footprint + 1e-9) - 1.0, 0.0, 1.0)
    # grey + paint * visible_paint * (wear - grey), with the paint wear evaluated only where it shows:
    # elsewhere the term is +-0.0 and grey (> 0) is unchanged.
    albedo = grey.copy()
    shown = np.flatnonzero(paint & (visible_paint != 0))
    if shown.size:
        wear = 0.78 + 0.12 * fractal_noise(
            x[shown], y[shown], salt + 2, scale=1.5, octaves=3, footprint=footprint[shown]
        )
        albedo[shown] = grey[shown] + paint[shown] * visible_paint[shown] * (wear - grey[shown])
    return albedo[:, None] * np.array([1.0, 1.0, 1.04])  # each row's grey times the tint (no repeated copy first)


def _sidewalk(points, normals, params, footprint):
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    x0, x1, y0, y1 = params[:, 4], params[:, 5], params[:, 6], params[:, 7]
    edge = np.minimum(np.minimum(x - x0, x1 - x), np.minimum(y - y0, y1 - y))
    salt = 101
    top = normals[:, 2] > 0.5
    lawn = top & (edge > scene.SIDEWALK_WIDTH)
    kerb = edge < 0.25
    # Four regions, each pattern evaluated only where it is used: concrete on the slab's sides and
    # kerb stones, paving on the rest of the strip, grass on the lawn.
    side = ~top
    kerb_top = top & ~lawn & kerb
    paved = top & ~lawn & ~kerb
    albedo = np.empty((len(points), 3))
    concrete_at = np.flatnonzero(side | kerb_top)
    if concrete_at.size:
        cx, cy, cz = x[concrete_at], y[concrete_at], z[concrete_at]
        concrete = 0.5 + 0.06 * fractal_noise(
            cx + cy, cz * 3, salt, scale=0.8, octaves=3, footprint=footprint[concrete_at]
        )
        put_rows(albedo, concrete_at, (concrete + np.where(side[concrete_at], 0.05, 0.08))[:, None])
    paved_at = np.flatnonzero(paved)
    if paved_at.size:
        px, py, pf = x[paved_at], y[paved_at], footprint[paved_at]
        tile = 0.4
        tx, ty = np.floor(px / tile), np.floor(py / tile)
        jitter = hash_to_unit(tx, ty, salt + 1) - 0.5
        fx, fy = px / tile - tx, py / tile - ty
        grout = (np.minimum(np.minimum(fx, 1 - fx), np.minimum(fy, 1 - fy)) < 0.04) * _lod(0.03, pf)
        paving = (0.42 + 0.08 * jitter) * (1 - 0.35 * grout)
        paving = paving + 0.04 * fractal_noise(px, py, salt + 2, scale=0.5, octaves=3, footprint=pf)
        put_rows(albedo, paved_at, paving[:, None])
    lawn_at = np.flatnonzero(lawn)
    if lawn_at.size:
        grass_n = fractal_noise(x[lawn_at], y[lawn_at], salt + 3, scale=3.0, octaves=5, footprint=footprint[lawn_at])
        put_rows(albedo, lawn_at, np.array([0.10, 0.22, 0.06]) * (1.0 + 0.9 * grass_n)[:, None])
    return albedo


def _facade(points, normals, params, footprint):
    # Walls and roofs are shaded separately (every step is per point, so this changes no value).
    wall = np.abs(normals[:, 2]) < 0.5
    if wall.all():
        return _facade_wall(points, normals, params, footprint)
    out = np.empty((len(points), 3))
    walls, roofs = np.flatnonzero(wall), np.flatnonzero(~wall)
    if walls.size:
        put_rows(
            out,
            walls,
            _facade_wall(
                take_rows(points, walls), take_rows(normals, walls), take_rows(params, walls), footprint[walls]
            ),
        )
    roof = 0.3 + 0.06 * fractal_noise(
        points[roofs, 0], points[roofs, 1], 55, scale=1.0, octaves=4, footprint=footprint[roofs]
    )
    put_rows(out, roofs, roof[:, None])
    return out


def _brick(along, height, salt, footprint):
    """Brick courses: 24 x 7.5 cm with mortar, each brick its own shade."""
    row = np.floor(height / 0.075)
    shifted = along / 0.24 + 0.5 * (row % 2)
    col = np.floor(shifted)
    brick_shade = 0.82 + 0.36 * hash_to_unit(col, row, salt.astype(np.int64))
    mortar = ((shifted - col < 0.05) | (height / 0.075 - row < 0.14)) * _lod(0.02, footprint)
    brick_detail = _lod(0.075, footprint)
    brick = (1 - brick_detail) * 1.0 + brick_detail * brick_shade
    return brick * (1 - mortar) + 1.25 * mortar


def _facade_wall(points, normals, params, footprint):
    """Facade albedo at points on walls (|normal z| < 0.5)."""
    colour = params[:, :3]
    style, window_pitch, floor_height, door_every, salt = (params[:, k] for k in range(3, 8))
    along, up = _face_coordinates(points, normals)
    height = up - scene.KERB_HEIGHT
    # Windows on every floor, doors on the ground floor.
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
    albedo = np.empty((len(points), 3))
    # The wall itself (brick or plaster, with grime streaks) shows outside the windows and doors only.
    walls = np.flatnonzero(~inside)
    if walls.size:
        w_along, w_height, w_salt, w_footprint = along[walls], height[walls], salt[walls], footprint[walls]
        is_brick = style[walls] == 0
        shade = np.empty(walls.size)
        bricks, plasters = np.flatnonzero(is_brick), np.flatnonzero(~is_brick)
        if bricks.size:
            shade[bricks] = _brick(w_along[bricks], w_height[bricks], w_salt[bricks], w_footprint[bricks])
        if plasters.size:
            shade[plasters] = 1.0 + 0.18 * fractal_noise(
                w_along[plasters],
                w_height[plasters],
                w_salt[plasters],
                scale=3.0,
                octaves=5,
                footprint=w_footprint[plasters],
            )
        streaks = fractal_noise(w_along * 3, w_height * 0.4, w_salt + 9, scale=2.0, octaves=2, footprint=w_footprint)
        grime = 1.0 - 0.12 * np.clip(streaks, 0, 1)
        shade *= grime
        put_rows(albedo, walls, take_rows(colour, walls) * shade[:, None])
    openings = np.flatnonzero(inside)
    if openings.size:
        o_floor, o_door, o_frame = floor[openings], is_door[openings], frame[openings]
        lit = hash_to_unit(bay[openings], o_floor, salt[openings].astype(np.int64) + 3)
        glass = np.stack([0.10 + 0.05 * lit, 0.13 + 0.05 * lit, 0.17 + 0.06 * lit], axis=1)
        glass = glass * (1 + 0.3 * (in_floor[openings] - bottom[openings])[:, None] / 1.4)
        door = np.array([0.25, 0.15, 0.08]) * (0.8 + 0.4 * lit[:, None])
        opening = np.where(o_door[:, None], door, glass)
        put_rows(albedo, openings, np.where(o_frame[:, None], 0.75, opening))
    return albedo


def _car_paint(points, normals, params, footprint):
    low = points[:, 2] < 0.45
    n = fractal_noise(points[:, 0] + points[:, 2], points[:, 1], 77, scale=0.5, octaves=2, footprint=footprint)
    body = params[:, :3] * (1.0 + 0.05 * n)[:, None]
    return np.where(low[:, None], 0.12, body)


def _car_glass(points, normals, params, footprint):
    roof = normals[:, 2] > 0.5
    glass = np.array([0.07, 0.09, 0.11]) * (1.0 + 0.5 * (points[:, 2] - 1.0))[:, None]
    return np.where(roof[:, None], params[:, :3], glass)


def _tyre(points, normals, params, footprint, prims, ids):
    centre = 0.5 * (take_rows(prims.lo, ids) + take_rows(prims.hi, ids))
    axis = prims.axis[ids].astype(np.int64)
    onehot = np.eye(3)[axis]
    radial = np.linalg.norm((points - centre) * (1 - onehot), axis=1)
    on_cap = np.abs(np.sum(normals * onehot, axis=1)) > 0.5
    hub = on_cap & (radial < 0.2)
    return np.where(hub[:, None], 0.45, 0.035)


def _metal(points, normals, params, footprint):
    n = fractal_noise(points[:, 0] + points[:, 1], points[:, 2] * 0.2, 31, scale=0.7, octaves=2, footprint=footprint)
    return params[:, :3] * (1.0 + 0.1 * n)[:, None]


def _sign(points, normals, params, footprint, prims, ids):
    lo, hi = take_rows(prims.lo, ids), take_rows(prims.hi, ids)
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    thin = np.argmin(half, axis=1)  # the axis the plate faces along
    onehot = np.eye(3)[thin]
    facing = np.abs(np.sum(normals * onehot, axis=1)) > 0.5
    rel = (points - centre) / np.maximum(half, 1e-6) * (1 - onehot)
    style = params[:, 3]
    radial = np.linalg.norm(rel, axis=1)
    square = np.max(np.abs(rel), axis=1)
    red, white = np.array([0.55, 0.04, 0.04]), np.array([0.85, 0.85, 0.85])
    blue, black = np.array([0.03, 0.12, 0.5]), np.array([0.03, 0.03, 0.03])
    out = np.repeat(white[None], len(ids), axis=0)
    out = np.where(((style == 0) & (radial > 0.75))[:, None], red, out)
    out = np.where(((style == 1) & (radial < 0.85))[:, None], blue, out)
    bar = (np.abs(rel[:, 2]) < 0.15) & (radial < 0.7)
    out = np.where(((style == 2) & (radial > 0.75))[:, None], red, out)
    out = np.where(((style == 2) & bar)[:, None], black, out)
    out = np.where(((style == 3) & (square < 0.85))[:, None], blue, out)
    out = np.where(((style == 4) & (square > 0.85))[:, None], red, out)
    return np.where(facing[:, None], out, 0.4)


def _bark(points, normals, params, footprint):
    n = fractal_noise((points[:, 0] + points[:, 1]) * 4.0, points[:, 2], 41, scale=0.6, octaves=3, footprint=footprint)
    return params[:, :3] * (1.0 + 0.4 * n)[:, None]


def _foliage(points, normals, params, footprint):
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    n = fractal_noise(x + 0.7 * z, y - 0.6 * z, 43, scale=0.9, octaves=4, footprint=footprint)
    return params[:, :3] * (1.0 + 1.1 * n)[:, None]


_SIMPLE = {
    scene.SIDEWALK: _sidewalk,
    scene.FACADE: _facade,
    scene.CAR_PAINT: _car_paint,
    scene.CAR_GLASS: _car_glass,
    scene.METAL: _metal,
    scene.BARK: _bark,
    scene.FOLIAGE: _foliage,
}
_WITH_GEOMETRY = {scene.TYRE: _tyre, scene.SIGN_FACE: _sign}


def albedo(
    prims: scene.Primitives,
    ids: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    footprint: np.ndarray,
    world_salt: int,
) -> np.ndarray:
    """Linear RGB albedo (M, 3) in [0, 1] at hit points (M, 3) with normals (M, 3).

    ids: (M,) primitive index or raycast.GROUND; footprint: (M,) metres per pixel.
    """
    out = np.empty((len(ids), 3))  # every row is written below
    ground = ids < 0
    on_ground = np.flatnonzero(ground)
    if on_ground.size:
        put_rows(out, on_ground, asphalt(take_rows(points, on_ground), footprint[on_ground], world_salt))
    idx = np.flatnonzero(~ground)
    if idx.size:
        object_ids = ids[idx]
        materials = prims.material[object_ids]
        present = np.flatnonzero(np.bincount(materials)) if materials.min() >= 0 else np.unique(materials)
        for material in present.tolist():
            if len(present) == 1:
                sel, sel_ids = idx, object_ids
            else:
                chosen = materials == material
                sel, sel_ids = idx[chosen], object_ids[chosen]
            args = (take_rows(points, sel), take_rows(normals, sel), take_rows(prims.params, sel_ids), footprint[sel])
            if material in _SIMPLE:
                put_rows(out, sel, _SIMPLE[material](*args))
            else:
                put_rows(out, sel, _WITH_GEOMETRY[material](*args, prims, sel_ids))
    return np.clip(out, 0.0, 1.0, out=out)


def shade(albedo_rgb: np.ndarray, normals: np.ndarray, sun_direction: np.ndarray) -> np.ndarray:
    """Lambertian radiance (M, 3): albedo * (ambient + sun * max(0, n . s)); s is a unit vector to the sun."""
    # Written out rather than `normals @ sun_direction`: BLAS rounding may depend on the thread count.
    cosine = normals[:, 0] * sun_direction[0] + normals[:, 1] * sun_direction[1] + normals[:, 2] * sun_direction[2]
    lambert = np.clip(cosine, 0.0, None)
    return albedo_rgb * (AMBIENT + SUN * lambert)[:, None]


def sky(directions: np.ndarray, salt: int) -> np.ndarray:
    """Sky radiance (M, 3) for unit world directions (M, 3): a gradient with clouds at infinity."""
    elevation = np.clip(directions[:, 2], -1.0, 1.0)
    t = np.clip(elevation * 2.5, 0.0, 1.0)[:, None]
    horizon, zenith = np.array([0.78, 0.83, 0.9]), np.array([0.32, 0.48, 0.82])
    colour = horizon + t * (zenith - horizon)
    e = np.maximum(elevation, 0.03)
    cx, cy = directions[:, 0] / e, directions[:, 1] / e
    cloud = np.clip(fractal_noise(cx, cy, salt + 5, scale=3.0, octaves=4) * 2.2 + 0.1, 0.0, 1.0)[:, None]
    return colour * (1 - 0.8 * cloud) + 0.95 * 0.8 * cloud
