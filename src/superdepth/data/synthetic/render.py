"""Rendering one frame of a drive: the stereo pair with dense depth, and the lidar scan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import materials, raycast
from .path import blocks_near_path
from .rig import Rig
from .scene import Primitives, city_primitives, put_rows, take_rows

MAX_DEPTH_M = 250.0  # beyond this a hit counts as sky (the 16-bit depth PNG stores up to 255.99 m)
SCENE_RADIUS_M = 160.0  # city generated within this distance of the path
NEAR_M = 0.05
GROUND_DRAW_DISTANCE_M = 5000.0


@dataclass(frozen=True)
class SensorModel:
    """Mild per-camera imperfections: Gaussian read noise (std, in [0, 1] intensity units) and an
    exposure gain of the right camera relative to the left (drawn per drive within +-exposure_spread)."""

    noise_std: float = 0.006
    exposure_spread: float = 0.03

    def to_dict(self) -> dict:
        return {"noise_std": self.noise_std, "exposure_spread": self.exposure_spread}


@dataclass(frozen=True)
class DriveScene:
    """Everything static about one drive: its primitives, sun and texture salt."""

    prims: Primitives
    sun_direction: np.ndarray
    salt: int

    @staticmethod
    def build(seed: int, vehicle_poses: np.ndarray) -> DriveScene:
        blocks = blocks_near_path(vehicle_poses, SCENE_RADIUS_M)
        rng = np.random.default_rng([seed, 3 << 20])
        elevation = np.deg2rad(rng.uniform(30.0, 60.0))
        azimuth = rng.uniform(0.0, 2 * np.pi)
        sun = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        return DriveScene(city_primitives(seed, blocks), sun, int(rng.integers(1 << 30)))

    def near(self, position: np.ndarray, radius: float) -> Primitives:
        gap = np.maximum(np.maximum(self.prims.lo - position, position - self.prims.hi), 0.0)
        return self.prims.subset(np.flatnonzero(np.linalg.norm(gap, axis=1) < radius))


@dataclass(frozen=True)
class CameraRender:
    """image: (H, W, 3) float linear radiance before the sensor; depth: (H, W) camera z in metres, 0 for sky."""

    radiance: np.ndarray
    depth: np.ndarray


@dataclass(frozen=True)
class FrameRender:
    """left, right: (H, W, 3) uint8 sRGB; depth_left, depth_right: (H, W) float32 camera z in metres,
    0 = sky; lidar: (N, 4) float32 x, y, z (lidar frame, metres), reflectance in [0, 1]."""

    left: np.ndarray
    right: np.ndarray
    depth_left: np.ndarray
    depth_right: np.ndarray
    lidar: np.ndarray


# Per-point work (shading, sky, the sensor) runs in chunks of this many points: every step is
# element-wise, so chunking changes no value, and chunk-sized temporaries stay in the CPU caches.
_CHUNK = 16384


def _chunks(index: np.ndarray):
    for start in range(0, index.size, _CHUNK):
        yield index[start : start + _CHUNK]


_RAY_CACHE: dict[tuple, np.ndarray] = {}


def _cached_rays(key: tuple, make) -> np.ndarray:
    """Ray grids depend only on the rig's geometry (the key): computed once per process, read-only."""
    rays = _RAY_CACHE.get(key)
    if rays is None:
        if len(_RAY_CACHE) >= 16:
            _RAY_CACHE.clear()
        rays = make()
        rays.setflags(write=False)
        _RAY_CACHE[key] = rays
    return rays


def _camera_rays(rig: Rig) -> np.ndarray:
    return _cached_rays(("camera", rig.width, rig.height, rig.K.tobytes()), rig.camera_rays)


def _lidar_rays(rig: Rig) -> np.ndarray:
    key = ("lidar", rig.lidar_elevation_deg.tobytes(), rig.lidar_azimuth_deg.tobytes())
    return _cached_rays(key, rig.lidar_rays)


def _abs_row_dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.abs(np.sum(a * b, axis=1)) of (M, 3) arrays, bit for bit: the same products, added left to right as
    numpy adds three columns (its +0.0 start can only change the sign of a zero, which abs drops), without the
    per-row cost of numpy's reduction along a short axis (about 20x faster)."""
    out = a[:, 0] * b[:, 0]
    out += a[:, 1] * b[:, 1]
    out += a[:, 2] * b[:, 2]
    return np.abs(out, out=out)


def _row_norm3(a: np.ndarray) -> np.ndarray:
    """np.linalg.norm(a, axis=1) of a real (M, 3) array, bit for bit: numpy's sqrt of the squares added left to
    right (squares are never -0.0, so numpy's +0.0 start changes nothing), without its slow short-axis reduction."""
    square = a * a
    total = square[:, 0] + square[:, 1]
    total += square[:, 2]
    return np.sqrt(total, out=total)


def _hit_normals(prims: Primitives, ids: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M, 3) unit normals at hit points (M, 3): the primitives' for ids >= 0, up for the ground."""
    normals = np.tile(np.array([0.0, 0.0, 1.0]), (ids.size, 1))
    objects = np.flatnonzero(ids >= 0)
    if objects.size:
        put_rows(normals, objects, raycast.surface_normals(prims, ids[objects], take_rows(points, objects)))
    return normals


def _shade_hits(
    scene: DriveScene,
    prims: Primitives,
    ids: np.ndarray,
    t_hit: np.ndarray,
    origin: np.ndarray,
    directions: np.ndarray,
    unit: np.ndarray,
    length: np.ndarray,
    fx: float,
) -> np.ndarray:
    """Radiance (M, 3) of M camera hits: ids (M,) primitive or GROUND, ray parameters t_hit (M,),
    world ray directions (M, 3), their unit vectors (M, 3) and lengths (M,)."""
    points = origin + t_hit[:, None] * directions
    normals = _hit_normals(prims, ids, points)
    distance = t_hit * length
    cosine = np.maximum(_abs_row_dot3(normals, unit), 0.25)
    footprint = distance / fx / cosine
    albedo = materials.albedo(prims, ids, points, normals, footprint, scene.salt)
    return materials.shade(albedo, normals, scene.sun_direction)


@dataclass
class _View:
    """The world rays of one camera orientation: directions (H, W, 3) (unit camera z) and, per
    pixel, flat (H*W, 3), unit (H*W, 3) and length (H*W,). A stereo pair shares one."""

    rotation: np.ndarray
    directions: np.ndarray
    flat: np.ndarray
    unit: np.ndarray
    length: np.ndarray

    @staticmethod
    def of(rig: Rig, rotation: np.ndarray) -> _View:
        directions = raycast.rotate(_camera_rays(rig), rotation)
        flat = directions.reshape(-1, 3)
        length = _row_norm3(flat)
        return _View(rotation, directions, flat, flat / length[:, None], length)


def _render_cameras(
    scene: DriveScene, prims: Primitives, rig: Rig, world_from_cams: list[np.ndarray]
) -> list[CameraRender]:
    """render_camera for several cameras: those of one orientation (a rectified stereo pair) share
    their ray directions and the sky, which is a function of the direction alone."""
    views: list[_View] = []
    view_of = []
    for world_from_cam in world_from_cams:
        rotation = world_from_cam[:3, :3]
        match = [k for k, v in enumerate(views) if np.array_equal(v.rotation, rotation)]
        if not match:
            views.append(_View.of(rig, rotation))
            match = [len(views) - 1]
        view_of.append(match[0])
    # The ray caster's per-ray terms of each view's directions, shared by its cameras (the same arrays, so
    # the same hits), and dropped after the casts.
    rays = [raycast.Rays(view.directions) for view in views]
    casts = []
    for world_from_cam, k in zip(world_from_cams, view_of):
        origin = world_from_cam[:3, 3]
        rects, z_min, visible = raycast.camera_rects(
            prims, world_from_cam, rig.K, rig.width, rig.height, NEAR_M, MAX_DEPTH_M
        )
        # Rays have unit camera z, so the ray parameter t is the camera z (depth) directly. The road is
        # drawn up to the horizon (beyond MAX_DEPTH_M it has no ground truth) so that sky never shows below it.
        t, ids = raycast.cast(
            prims, origin, views[k].directions, rects, z_min, visible, MAX_DEPTH_M, GROUND_DRAW_DISTANCE_M, rays[k]
        )
        casts.append((origin, t.reshape(-1), ids.reshape(-1)))
    del rays
    # Sky radiance of each view at the pixels that are sky in any of its cameras.
    skies = []
    for k, view in enumerate(views):
        sky_any = np.logical_or.reduce([ids == raycast.SKY for (_, _, ids), v in zip(casts, view_of) if v == k])
        radiance = np.empty_like(view.unit)
        for chunk in _chunks(np.flatnonzero(sky_any)):
            put_rows(radiance, chunk, materials.sky(take_rows(view.unit, chunk), scene.salt))
        skies.append(radiance)
    renders = []
    for (origin, t, ids), k in zip(casts, view_of):
        view = views[k]
        radiance = np.empty((ids.size, 3))
        sky = ids == raycast.SKY
        sky_at = np.flatnonzero(sky)
        put_rows(radiance, sky_at, take_rows(skies[k], sky_at))
        for chunk in _chunks(np.flatnonzero(~sky)):
            put_rows(
                radiance,
                chunk,
                _shade_hits(
                    scene,
                    prims,
                    ids[chunk],
                    t[chunk],
                    origin,
                    take_rows(view.flat, chunk),
                    take_rows(view.unit, chunk),
                    view.length[chunk],
                    rig.fx,
                ),
            )
        depth = np.where(sky | (t > MAX_DEPTH_M), 0.0, t).astype(np.float32)
        renders.append(CameraRender(radiance.reshape(rig.height, rig.width, 3), depth.reshape(rig.height, rig.width)))
    return renders


def render_camera(scene: DriveScene, prims: Primitives, rig: Rig, world_from_cam: np.ndarray) -> CameraRender:
    return _render_cameras(scene, prims, rig, [world_from_cam])[0]


def render_lidar(scene: DriveScene, prims: Primitives, rig: Rig, world_from_lidar: np.ndarray) -> np.ndarray:
    """(N, 4) float32 lidar returns in the lidar frame (x forward, y left, z up) plus reflectance."""
    rays = _lidar_rays(rig)
    directions = raycast.rotate(rays, world_from_lidar[:3, :3])
    origin = world_from_lidar[:3, 3]
    rects, r_min, visible = raycast.lidar_rects(
        prims, world_from_lidar, rig.lidar_azimuth_deg, rays.shape[0], rig.lidar_max_range, rig.lidar_elevation_deg
    )
    t, ids = raycast.cast(prims, origin, directions, rects, r_min, visible, rig.lidar_max_range)
    t, ids = t.reshape(-1), ids.reshape(-1)
    flat_dirs, flat_rays = directions.reshape(-1, 3), rays.reshape(-1, 3)
    hit = np.flatnonzero(ids != raycast.SKY)
    out = np.empty((hit.size, 4), dtype=np.float32)
    for start in range(0, hit.size, _CHUNK):
        chunk = hit[start : start + _CHUNK]
        t_hit = t[chunk]
        hit_ids = ids[chunk]
        points_world = origin + t_hit[:, None] * take_rows(flat_dirs, chunk)
        normals = _hit_normals(prims, hit_ids, points_world)
        albedo = materials.albedo(prims, hit_ids, points_world, normals, t_hit * 0.003, scene.salt)
        rows = slice(start, start + chunk.size)
        out[rows, :3] = t_hit[:, None] * take_rows(flat_rays, chunk)
        out[rows, 3] = np.clip(albedo.mean(axis=1) * 1.5, 0.0, 1.0)
    return out


def to_srgb8(radiance: np.ndarray, gain: float, noise: np.ndarray | None) -> np.ndarray:
    """Sensor: exposure gain, optional additive noise (same shape), gamma 2.2, 8-bit quantisation."""
    out = np.empty(radiance.shape, dtype=np.uint8)
    flat_in = radiance.reshape(-1)
    flat_noise = None if noise is None else np.broadcast_to(noise, radiance.shape).reshape(-1)
    flat_out = out.reshape(-1)
    step = 3 * _CHUNK
    for start in range(0, flat_in.size, step):
        stop = start + step
        value = np.clip(flat_in[start:stop] * gain, 0.0, 1.0) ** (1.0 / 2.2)
        if flat_noise is not None:
            value += flat_noise[start:stop]
        value *= 255.0
        flat_out[start:stop] = np.clip(np.round(value), 0, 255)
    return out


def render_frame(
    scene: DriveScene,
    rig: Rig,
    vehicle_pose: np.ndarray,
    sensor: SensorModel | None,
    noise_rng: np.random.Generator,
    right_gain: float = 1.0,
) -> FrameRender:
    """Render the stereo pair, both dense depths and the lidar scan at vehicle-to-world `vehicle_pose` (4, 4)."""
    return through_sensor(render_noise_free(scene, rig, vehicle_pose), sensor, noise_rng, right_gain)


def render_noise_free(scene: DriveScene, rig: Rig, vehicle_pose: np.ndarray) -> tuple:
    """render_frame's scene part, before the sensor: (left CameraRender, right CameraRender, lidar)."""
    prims = scene.near(vehicle_pose[:3, 3], MAX_DEPTH_M + 20.0)
    left, right = _render_cameras(
        scene, prims, rig, [vehicle_pose @ rig.vehicle_from_cam2, vehicle_pose @ rig.vehicle_from_cam3]
    )
    return left, right, render_lidar(scene, prims, rig, vehicle_pose @ rig.vehicle_from_lidar)


def through_sensor(
    noise_free: tuple, sensor: SensorModel | None, noise_rng: np.random.Generator, right_gain: float = 1.0
) -> FrameRender:
    """render_frame's sensor part: read noise (drawn from `noise_rng`) and the right camera's gain applied to a
    :func:`render_noise_free` result. A stopped vehicle's frames share one noise-free render."""
    left, right, lidar = noise_free
    shape = left.radiance.shape
    if sensor is not None and sensor.noise_std > 0:
        noise_l = noise_rng.normal(0.0, sensor.noise_std, shape)
        noise_r = noise_rng.normal(0.0, sensor.noise_std, shape)
    else:
        noise_l = noise_r = None
    return FrameRender(
        left=to_srgb8(left.radiance, 1.0, noise_l),
        right=to_srgb8(right.radiance, right_gain, noise_r),
        depth_left=left.depth,
        depth_right=right.depth,
        lidar=lidar,
    )
