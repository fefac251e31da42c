"""Rendering one frame of a drive: the stereo pair with dense depth, and the lidar scan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import materials, raycast
from .path import blocks_near_path
from .rig import Rig
from .scene import Primitives, city_primitives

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


def render_camera(scene: DriveScene, prims: Primitives, rig: Rig, world_from_cam: np.ndarray) -> CameraRender:
    rays = rig.camera_rays()
    directions = raycast.rotate(rays, world_from_cam[:3, :3])
    origin = world_from_cam[:3, 3]
    rects, z_min, visible = raycast.camera_rects(
        prims, world_from_cam, rig.K, rig.width, rig.height, NEAR_M, MAX_DEPTH_M
    )
    # Rays have unit camera z, so the ray parameter t is the camera z (depth) directly. The road is
    # drawn up to the horizon (beyond MAX_DEPTH_M it has no ground truth) so that sky never shows below it.
    t, ids = raycast.cast(prims, origin, directions, rects, z_min, visible, MAX_DEPTH_M, GROUND_DRAW_DISTANCE_M)
    flat_ids = ids.reshape(-1)
    flat_dirs = directions.reshape(-1, 3)
    radiance = np.empty((flat_ids.size, 3))
    hit = flat_ids != raycast.SKY
    unit = flat_dirs / np.linalg.norm(flat_dirs, axis=1, keepdims=True)
    radiance[~hit] = materials.sky(unit[~hit], scene.salt)
    if hit.any():
        t_hit = t.reshape(-1)[hit]
        points = origin + t_hit[:, None] * flat_dirs[hit]
        hit_ids = flat_ids[hit]
        normals = np.tile(np.array([0.0, 0.0, 1.0]), (hit_ids.size, 1))
        objects = hit_ids >= 0
        if objects.any():
            normals[objects] = raycast.surface_normals(prims, hit_ids[objects], points[objects])
        distance = t_hit * np.linalg.norm(flat_dirs[hit], axis=1)
        cosine = np.maximum(np.abs(np.sum(normals * unit[hit], axis=1)), 0.25)
        footprint = distance / rig.fx / cosine
        albedo = materials.albedo(prims, hit_ids, points, normals, footprint, scene.salt)
        radiance[hit] = materials.shade(albedo, normals, scene.sun_direction)
    depth = np.where((ids == raycast.SKY) | (t > MAX_DEPTH_M), 0.0, t)
    return CameraRender(radiance.reshape(rig.height, rig.width, 3), depth.astype(np.float32))


def render_lidar(scene: DriveScene, prims: Primitives, rig: Rig, world_from_lidar: np.ndarray) -> np.ndarray:
    """(N, 4) float32 lidar returns in the lidar frame (x forward, y left, z up) plus reflectance."""
    rays = rig.lidar_rays()
    directions = raycast.rotate(rays, world_from_lidar[:3, :3])
    origin = world_from_lidar[:3, 3]
    rects, r_min, visible = raycast.lidar_rects(
        prims, world_from_lidar, rig.lidar_azimuth_deg, rays.shape[0], rig.lidar_max_range
    )
    t, ids = raycast.cast(prims, origin, directions, rects, r_min, visible, rig.lidar_max_range)
    hit = ids != raycast.SKY
    t_hit = t[hit]
    hit_ids = ids[hit]
    points_world = origin + t_hit[:, None] * directions[hit]
    normals = np.tile(np.array([0.0, 0.0, 1.0]), (hit_ids.size, 1))
    objects = hit_ids >= 0
    if objects.any():
        normals[objects] = raycast.surface_normals(prims, hit_ids[objects], points_world[objects])
    albedo = materials.albedo(prims, hit_ids, points_world, normals, t_hit * 0.003, scene.salt)
    points = t_hit[:, None] * rays[hit]
    reflectance = np.clip(albedo.mean(axis=1) * 1.5, 0.0, 1.0)
    return np.concatenate([points, reflectance[:, None]], axis=1).astype(np.float32)


def to_srgb8(radiance: np.ndarray, gain: float, noise: np.ndarray | None) -> np.ndarray:
    """Sensor: exposure gain, optional additive noise (same shape), gamma 2.2, 8-bit quantisation."""
    value = np.clip(radiance * gain, 0.0, 1.0) ** (1.0 / 2.2)
    if noise is not None:
        value = value + noise
    return np.clip(np.round(value * 255.0), 0, 255).astype(np.uint8)


def render_frame(
    scene: DriveScene,
    rig: Rig,
    vehicle_pose: np.ndarray,
    sensor: SensorModel | None,
    noise_rng: np.random.Generator,
    right_gain: float = 1.0,
) -> FrameRender:
    """Render the stereo pair, both dense depths and the lidar scan at vehicle-to-world `vehicle_pose` (4, 4)."""
    prims = scene.near(vehicle_pose[:3, 3], MAX_DEPTH_M + 20.0)
    left = render_camera(scene, prims, rig, vehicle_pose @ rig.vehicle_from_cam2)
    right = render_camera(scene, prims, rig, vehicle_pose @ rig.vehicle_from_cam3)
    lidar = render_lidar(scene, prims, rig, vehicle_pose @ rig.vehicle_from_lidar)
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
