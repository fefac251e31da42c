"""The synthetic world on disk: what it contains (WorldSpec), and ensure_world, which renders it
into the KITTI raw and odometry layouts, resumes a half-written one and reuses a complete one.

Drives, numbered 0, 1, ... in this order (raw folder drive_NNNN = index + 1, odometry sequence XX = index):
  the `drives` depth drives of `frames` frames each (~1 m apart): train / val / test of the raw splits;
  with odometry, `odometry_drives` (>= 2, default 2) long drives of `odometry_frames` frames each
  (path.long_drive_path: 0-15 m/s, turns, stops), indices drives .. drives + odometry_drives - 1. Every long
  drive but the last is in the raw train split (as KITTI's Eigen train split holds the drives of odometry
  sequences); the last is in no raw split: the held-out odometry test sequence.

Layout under root:
  world.json                                  spec + {"complete": true} once everything is written
  raw/<DATE>/calib_{cam_to_cam,velo_to_cam,imu_to_velo}.txt
  raw/<DATE>/<DATE>_drive_NNNN_sync/image_02|image_03/data/%010d.png (+ timestamps.txt)
      velodyne_points/data/%010d.bin, oxts/data/%010d.txt,
      proj_depth/groundtruth/image_02|image_03/%010d.png (dense camera z * 256, uint16)
  splits/synthetic/{train,val,test}_files.txt
  odometry/sequences/XX/{image_2,image_3,velodyne}/%06d.*, calib.txt, times.txt;
  odometry/poses/XX.txt                       rectified camera 0 to the first frame's camera 0, as in KITTI
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

from superdepth.errors import SuperDepthError

from . import kitti_format as kf
from .path import FRAME_RATE_HZ, drive_path, vehicle_path
from .render import MAX_DEPTH_M, DriveScene, SensorModel, render_frame, render_noise_free, through_sensor
from .rig import Rig, make_rig

# 1.1: calibration files in KITTI's 1-based pixel convention; 1.2: poses/XX.txt hold camera 0's poses (1.1 wrote
# camera 2's there); 1.3: the long odometry drives drive as a car does (path.long_drive_path: cruise speeds of
# 6-15 m/s, slowing for turns, stops of 2-5 s at standstill), where 1.2's moved ~1 m every frame, which a
# constant-velocity guess scored well on; and every long drive but the last is in the raw layout's train split, as
# KITTI's Eigen train split holds the odometry sequences' drives. The depth drives are unchanged. Also in 1.3: the
# number of long drives is WorldSpec.odometry_drives; a world.json without it (1.2, or 1.3 before the count was a
# parameter) has RECORDED_ODOMETRY_DRIVES = 2, as every world had then.
GENERATOR_VERSION = "1.3"
# Older versions whose depth drives (frames, calibration, and the splits of a world without long drives) are
# byte-identical to this version's, each with what else of theirs is stale: a world of one of them is upgraded in
# place, keeping its depth drives' frames ("poses": every poses/XX.txt is rewritten; "long drives": the long
# odometry drives are re-rendered and the splits rewritten). A world without long drives re-renders nothing.
UPGRADABLE_VERSIONS = {"1.1": ("poses", "long drives"), "1.2": ("long drives",)}
DATE = "2030_01_01"  # a date no real KITTI recording has
SPLIT_NAME = "synthetic"
WORLD_FILE = "world.json"
LOCK_FILE = ".superdepth-synth.lock"
# Long odometry drives of a world with odometry (WorldSpec.odometry_drives): three to train on and one held out.
# A pose net trained on one long drive memorised its appearance and did not generalise to the held-out one;
# three drives (three districts of the city) did (docs/odometry.md).
DEFAULT_ODOMETRY_DRIVES = 4
# What a recorded spec without that key (a world.json written before the count was a parameter) had.
RECORDED_ODOMETRY_DRIVES = 2

DEFAULT_DRIVES = 10
DEFAULT_FRAMES = 40
DEFAULT_WIDTH = 640
DEFAULT_HEIGHT = 192
# 155 s at 10 Hz: 1123, 1122, 1067 and 1019 m for seed 0 (drives 10-13; a mean of 6.6-7.5 m/s, stops included, on
# the city's 70 m blocks), so the 800 m segments of the odometry metric exist on every drive (at 1500 frames the
# held-out drive 13 is 994 m). 7-12 % of the frames stand still at stops and render almost for free.
DEFAULT_ODOMETRY_FRAMES = 1550


class WorldError(SuperDepthError, RuntimeError):
    """The target folder cannot hold (or does not hold) the requested world."""


@dataclass(frozen=True)
class WorldSpec:
    """Everything that determines the world's bytes. drives x frames: the depth drives (0 .. drives - 1, split
    into train / val / test); with odometry, odometry_drives long drives of odometry_frames frames after them
    (drives .. drives + odometry_drives - 1, path.long_drive_path): all but the last join the train split, the
    last is in no split (the held-out odometry test sequence). Every drive is also an odometry sequence.
    odometry_drives must be >= 2 (one to train on, one held out); like odometry_frames it is ignored, and left
    out of to_dict() (so of world.json), without odometry."""

    drives: int = DEFAULT_DRIVES
    frames: int = DEFAULT_FRAMES
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    seed: int = 0
    odometry: bool = False
    odometry_frames: int = DEFAULT_ODOMETRY_FRAMES
    odometry_drives: int = DEFAULT_ODOMETRY_DRIVES
    sensor: SensorModel = field(default_factory=SensorModel)
    generator_version: str = GENERATOR_VERSION

    def __post_init__(self) -> None:
        for name in ("drives", "frames", "width", "height", "seed", "odometry_frames", "odometry_drives"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
            object.__setattr__(self, name, int(value))  # numpy ints would not serialise to world.json
        if not isinstance(self.odometry, (bool, np.bool_)):
            raise TypeError(f"odometry must be a bool, got {type(self.odometry).__name__} {self.odometry!r}")
        object.__setattr__(self, "odometry", bool(self.odometry))
        if self.drives < 3:
            raise ValueError(f"drives must be >= 3 (disjoint train, val and test drives), got {self.drives}")
        if self.frames < 1:
            raise ValueError(f"frames must be >= 1, got {self.frames}")
        if self.width < 16 or self.height < 16:
            raise ValueError(f"width and height must be >= 16 pixels, got {self.width}x{self.height}")
        if self.width > 4096 or self.height > 4096:
            raise ValueError(f"width and height must be <= 4096 pixels, got {self.width}x{self.height}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.odometry_frames < 2:
            raise ValueError(f"odometry_frames must be >= 2, got {self.odometry_frames}")
        if self.odometry_drives < 2:
            raise ValueError(
                f"odometry_drives must be >= 2 (at least one long drive in the train split and one held "
                f"out as the odometry test sequence), got {self.odometry_drives}"
            )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["sensor"] = self.sensor.to_dict()
        if not self.odometry:  # so a world without long drives records what it did before they existed
            d.pop("odometry_frames")
            d.pop("odometry_drives")
        return d

    def drive_frames(self) -> list[int]:
        """Frames of every drive, depth drives first, then the long odometry drives."""
        return [self.frames] * self.drives + [self.odometry_frames] * len(self.long_drives())

    def long_drives(self) -> list[int]:
        """0-based indices (= odometry sequence numbers) of the long odometry drives, [] without odometry: all but
        the last are in the train split, the last is the held-out odometry test sequence."""
        return list(range(self.drives, self.drives + self.odometry_drives)) if self.odometry else []

    def split_drives(self) -> dict[str, list[int]]:
        """0-based drive indices of each split: of the depth drives, the last ~20 % test, ~10 % before them val,
        the rest train; with odometry, train also holds every long drive but the last (indices drives ..
        drives + odometry_drives - 2, the odometry sequences of the same numbers), as KITTI's Eigen train split
        holds odometry sequences' drives. The last long drive is in no split: the held-out odometry test
        sequence."""
        n_test = max(1, int(round(0.2 * self.drives)))
        n_val = max(1, int(round(0.1 * self.drives)))
        n_train = self.drives - n_test - n_val
        return {
            "train": list(range(n_train)) + self.long_drives()[:-1],
            "val": list(range(n_train, n_train + n_val)),
            "test": list(range(n_train + n_val, self.drives)),
        }

    def vehicle_poses(self, drive: int) -> np.ndarray:
        """Vehicle-to-world poses (frames, 4, 4) of 0-based drive `drive` of this world."""
        return vehicle_path(self.seed, drive, self.drive_frames()[drive], self.drives)


def drive_name(drive: int) -> str:
    """Raw folder name of 0-based drive index `drive`, e.g. 2030_01_01_drive_0001_sync."""
    return f"{DATE}_drive_{drive + 1:04d}_sync"


def camera_poses(
    seed: int, drive: int, frames: int, rig: Rig, camera: int = 2, *, drives: int = DEFAULT_DRIVES
) -> np.ndarray:
    """Rectified camera `camera` (0, 2 or 3) to world poses (frames, 4, 4), world = z-up city frame, of drive
    `drive` of a world of `drives` depth drives (WorldSpec.drives: drive >= drives is a long odometry drive,
    which drives differently). The renderer's images are camera 2's (image_02) and camera 3's (image_03)."""
    vehicle_from_camera = {0: rig.vehicle_from_cam0, 2: rig.vehicle_from_cam2, 3: rig.vehicle_from_cam3}
    if isinstance(camera, bool) or camera not in vehicle_from_camera:
        raise ValueError(f"camera must be 0, 2 or 3, got {camera!r}")
    return vehicle_path(seed, drive, frames, drives) @ vehicle_from_camera[camera]


def odometry_poses(seed: int, drive: int, frames: int, rig: Rig, *, drives: int = DEFAULT_DRIVES) -> np.ndarray:
    """KITTI odometry poses (frames, 4, 4), as poses/XX.txt holds them: rectified camera 0 to the first
    frame's camera 0 (`drives` as in camera_poses). Equals C @ P2_rel(t) @ C^-1 with P2_rel camera 2's poses
    relative to its first and C = inv(vehicle_from_cam0) @ vehicle_from_cam2 (camera 2 to camera 0, the offset
    P_rect_02 encodes), so a reader that appends the calibration's camera-2 offset gets camera 2's trajectory
    exactly."""
    poses = camera_poses(seed, drive, frames, rig, camera=0, drives=drives)
    return np.linalg.inv(poses[0]) @ poses


def _frame_files(drive_dir: Path, frame: int) -> list[Path]:
    name = f"{frame:010d}"
    return [
        drive_dir / "image_02" / "data" / f"{name}.png",
        drive_dir / "image_03" / "data" / f"{name}.png",
        drive_dir / "velodyne_points" / "data" / f"{name}.bin",
        drive_dir / "proj_depth" / "groundtruth" / "image_02" / f"{name}.png",
        drive_dir / "proj_depth" / "groundtruth" / "image_03" / f"{name}.png",
        drive_dir / "oxts" / "data" / f"{name}.txt",
    ]


def _read_world_file(root: Path) -> dict | None:
    path = root / WORLD_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise WorldError(
            f"{path} is not a readable world description ({error}); delete {root} and render again"
        ) from error


def _recorded_spec(recorded: dict) -> dict:
    """The spec a world.json records, completed with what an older world.json leaves implicit: a world with
    long drives written before odometry_drives was a parameter has RECORDED_ODOMETRY_DRIVES of them."""
    spec = dict(recorded.get("spec", {}))
    if spec.get("odometry") is True and "odometry_drives" not in spec:
        spec["odometry_drives"] = RECORDED_ODOMETRY_DRIVES
    return spec


def _check_same_world(root: Path, recorded: dict, spec: WorldSpec) -> None:
    wanted = spec.to_dict()
    have_spec = _recorded_spec(recorded)
    for key in sorted(set(wanted) | set(have_spec)):
        have = have_spec.get(key, "<missing>")
        if have != wanted.get(key, "<missing>"):
            raise WorldError(
                f"{root} holds a synthetic world with {key}={have!r}, but {key}={wanted.get(key, '<missing>')!r} was "
                f"requested; pass the recorded value, or choose another (empty) folder, or delete {root} to re-render"
            )


def _write_world_file(root: Path, spec: WorldSpec, complete: bool) -> None:
    rig = make_rig(spec.width, spec.height)
    info = {
        "generator": "superdepth.data.synthetic",
        "complete": complete,
        "spec": spec.to_dict(),
        "date": DATE,
        "baseline_m": float((rig.projection(2)[0, 3] - rig.projection(3)[0, 3]) / rig.fx),
        "focal_px": rig.fx,
        "principal_point_convention": "calibration files in KITTI's 1-based pixel coordinates (principal point "
        "+1 px): a lidar point projected with P_rect_02 lands on the rendered pixel round(u) - 1, round(v) - 1, as "
        "the standard tools assume; rendered images and depth use 0-based pixel centres",
        "odometry_poses": "odometry/poses/XX.txt: rectified camera 0 to the first frame's camera 0, as in KITTI; "
        "camera c's poses are pose @ [I | -t_c] with t_c = K^-1 P_c[:, 3] from the sequence's calib.txt",
        "lidar": {
            "beams": int(len(rig.lidar_elevation_deg)),
            "elevation_deg": [float(rig.lidar_elevation_deg[0]), float(rig.lidar_elevation_deg[-1])],
            "azimuth_step_deg": float(rig.lidar_azimuth_deg[0] - rig.lidar_azimuth_deg[1]),
            "sector_deg": float(len(rig.lidar_azimuth_deg) * (rig.lidar_azimuth_deg[0] - rig.lidar_azimuth_deg[1])),
            "max_range_m": float(rig.lidar_max_range),
        },
        "depth_png_max_m": MAX_DEPTH_M,
        "drives": [drive_name(d) for d in range(len(spec.drive_frames()))],
        "frames_per_drive": spec.drive_frames(),
        "splits": {k: [drive_name(d) for d in v] for k, v in spec.split_drives().items()},
        "odometry_sequences": {f"{d:02d}": drive_name(d) for d in range(len(spec.drive_frames()))},
    }
    kf.write_text_atomic(root / WORLD_FILE, json.dumps(info, indent=2, sort_keys=True) + "\n")


def _remove_partials(root: Path) -> None:
    for path in root.rglob("*" + kf.PARTIAL_SUFFIX):
        path.unlink()


def _write_calibration(date_dir: Path, rig: Rig) -> None:
    projections = [rig.projection(c) for c in range(4)]
    # T_0c: x_c = x_0 + T_0c in unrectified camera-0 axes, T_0c = -(centre of c), centre from P = K [I | -c].
    offsets = []
    for p in projections:
        centre_rect = np.array([-p[0, 3] / rig.fx, 0.0, 0.0])
        offsets.append(-(rig.rect_from_cam0.T @ centre_rect))
    kf.write_text_atomic(
        date_dir / "calib_cam_to_cam.txt",
        kf.cam_to_cam_text(rig.width, rig.height, rig.K, rig.rect_from_cam0, projections, offsets),
    )
    kf.write_text_atomic(date_dir / "calib_velo_to_cam.txt", kf.rigid_text(rig.cam0_from_lidar(), with_deltas=True))
    kf.write_text_atomic(date_dir / "calib_imu_to_velo.txt", kf.rigid_text(rig.lidar_from_imu(), with_deltas=False))


def _missing_frames(root: Path, drive: int, frames: int) -> list[int]:
    drive_dir = root / "raw" / DATE / drive_name(drive)
    return [k for k in range(frames) if not all(p.exists() for p in _frame_files(drive_dir, k))]


def _all_files_present(root: Path, spec: WorldSpec) -> bool:
    """Cheap check (stat calls only) that every frame, split and pose file of a world exists."""
    if any(_missing_frames(root, d, n) for d, n in enumerate(spec.drive_frames())):
        return False
    needed = [root / "splits" / SPLIT_NAME / f"{s}_files.txt" for s in ("train", "val", "test")]
    needed += [root / "odometry" / "poses" / f"{d:02d}.txt" for d in range(len(spec.drive_frames()))]
    return all(p.exists() for p in needed)


def _render_frames(root: Path, spec: WorldSpec, drive: int, frames: int, todo: list[int]) -> int:
    """Render and write frames `todo` of a drive of `frames` frames; returns how many were written.

    A pure function of (spec, drive, frame) per frame (noise generators are seeded per frame), so
    frames can be rendered in any order, by any process, and re-rendered after an interruption.
    Where the vehicle stands still (a long drive's stop: consecutive poses exactly equal) the scene is
    rendered once and only the sensor noise, drawn per frame, differs: the same bytes as rendering each
    frame anew, at almost no cost.
    """
    rig = make_rig(spec.width, spec.height)
    drive_dir = root / "raw" / DATE / drive_name(drive)
    vehicle_poses = vehicle_path(spec.seed, drive, frames, spec.drives)
    oxts = kf.oxts_lines(vehicle_poses @ rig.vehicle_from_imu, FRAME_RATE_HZ)
    scene = DriveScene.build(spec.seed, vehicle_poses)
    gain_rng = np.random.default_rng([spec.seed, 4 << 20, drive])
    right_gain = 1.0 + spec.sensor.exposure_spread * (2.0 * gain_rng.random() - 1.0)
    todo_set = set(todo)
    held = None  # (pose, noise-free render) while the vehicle stands still there
    for k in todo:
        noise_rng = np.random.default_rng([spec.seed, 5 << 20, drive, k])
        pose = vehicle_poses[k]
        if held is not None and np.array_equal(held[0], pose):
            frame = through_sensor(held[1], spec.sensor, noise_rng, right_gain)
        elif k + 1 in todo_set and np.array_equal(vehicle_poses[k + 1], pose):  # a stop begins (or the task does)
            held = (pose, render_noise_free(scene, rig, pose))
            frame = through_sensor(held[1], spec.sensor, noise_rng, right_gain)
        else:
            held = None
            frame = render_frame(scene, rig, pose, spec.sensor, noise_rng, right_gain)
        left, right, lidar, depth_l, depth_r, oxts_file = _frame_files(drive_dir, k)
        kf.write_bytes_atomic(left, kf.png_bytes(frame.left))
        kf.write_bytes_atomic(right, kf.png_bytes(frame.right))
        kf.write_bytes_atomic(lidar, kf.velodyne_bytes(frame.lidar))
        kf.write_bytes_atomic(depth_l, kf.depth_png_bytes(frame.depth_left))
        kf.write_bytes_atomic(depth_r, kf.depth_png_bytes(frame.depth_right))
        kf.write_text_atomic(oxts_file, oxts[k])
    return len(todo)


def _render_task(args: tuple) -> int:
    return _render_frames(*args)


def _write_drive_metadata(root: Path, drive: int, frames: int) -> None:
    drive_dir = root / "raw" / DATE / drive_name(drive)
    for sub in ("image_02", "image_03", "oxts"):
        kf.write_text_atomic(drive_dir / sub / "timestamps.txt", kf.timestamps_text(frames, FRAME_RATE_HZ))
    kf.write_text_atomic(drive_dir / "oxts" / "dataformat.txt", kf.OXTS_DATAFORMAT)
    velo = drive_dir / "velodyne_points"
    kf.write_text_atomic(velo / "timestamps.txt", kf.timestamps_text(frames, FRAME_RATE_HZ))
    kf.write_text_atomic(velo / "timestamps_start.txt", kf.timestamps_text(frames, FRAME_RATE_HZ, -0.05))
    kf.write_text_atomic(velo / "timestamps_end.txt", kf.timestamps_text(frames, FRAME_RATE_HZ, 0.05))


def _render_all(root: Path, spec: WorldSpec, workers: int, progress: bool) -> None:
    chunk = 16  # frames per task: amortises building a drive's scene, small enough to balance workers
    tasks = []
    for drive, frames in enumerate(spec.drive_frames()):
        todo = _missing_frames(root, drive, frames)
        tasks += [(root, spec, drive, frames, todo[i : i + chunk]) for i in range(0, len(todo), chunk)]
    total = sum(spec.drive_frames())
    with _Progress(total, enabled=progress, description=f"rendering synthetic world into {root}") as advance:
        advance(total - sum(len(t[-1]) for t in tasks))
        if workers == 1 or len(tasks) <= 1:
            for task in tasks:
                advance(_render_task(task))
        else:
            method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
            with multiprocessing.get_context(method).Pool(min(workers, len(tasks))) as pool:
                for done in pool.imap_unordered(_render_task, tasks):
                    advance(done)
    for drive, frames in enumerate(spec.drive_frames()):
        _write_drive_metadata(root, drive, frames)


def _write_odometry(root: Path, spec: WorldSpec, rig: Rig) -> None:
    projections = [rig.projection(c) for c in range(4)]
    calib = kf.odometry_calib_text(projections, rig.rectcam0_from_lidar())
    for drive, frames in enumerate(spec.drive_frames()):
        sequence = root / "odometry" / "sequences" / f"{drive:02d}"
        raw = root / "raw" / DATE / drive_name(drive)
        for k in range(frames):
            kf.link_or_copy(raw / "image_02" / "data" / f"{k:010d}.png", sequence / "image_2" / f"{k:06d}.png")
            kf.link_or_copy(raw / "image_03" / "data" / f"{k:010d}.png", sequence / "image_3" / f"{k:06d}.png")
            kf.link_or_copy(raw / "velodyne_points" / "data" / f"{k:010d}.bin", sequence / "velodyne" / f"{k:06d}.bin")
        kf.write_text_atomic(sequence / "calib.txt", calib)
        kf.write_text_atomic(sequence / "times.txt", kf.times_text(frames, FRAME_RATE_HZ))
        poses = odometry_poses(spec.seed, drive, frames, rig, drives=spec.drives)
        kf.write_text_atomic(root / "odometry" / "poses" / f"{drive:02d}.txt", kf.poses_text(poses))


def _split_frames(split: str, frames: int) -> range:
    """Frames of a drive of `frames` frames listed in `split`: train and val frames keep a neighbour on each side
    for the temporal (pose) loss."""
    return range(frames) if split == "test" or frames < 3 else range(1, frames - 1)


def _write_splits(root: Path, spec: WorldSpec) -> None:
    drive_frames = spec.drive_frames()
    for split, drives in spec.split_drives().items():
        lines = [f"{DATE}/{drive_name(d)} {k} l\n" for d in drives for k in _split_frames(split, drive_frames[d])]
        kf.write_text_atomic(root / "splits" / SPLIT_NAME / f"{split}_files.txt", "".join(lines))


def ensure_world(
    root: str | Path,
    *,
    drives: int = DEFAULT_DRIVES,
    frames: int = DEFAULT_FRAMES,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    seed: int = 0,
    progress: bool = True,
    odometry: bool = False,
    odometry_frames: int = DEFAULT_ODOMETRY_FRAMES,
    odometry_drives: int = DEFAULT_ODOMETRY_DRIVES,
    sensor_noise: bool = True,
    workers: int = 1,
) -> Path:
    """Make sure `root` holds the complete synthetic world of these parameters; return `root` as a Path.

    A missing or empty folder is rendered into; a folder holding a half-written world of the same
    parameters is completed (every file is written atomically and is a pure function of the
    parameters, so finished frames are kept and the rest rendered); a complete world of the same
    parameters is reused as is. Raises WorldError for a non-empty folder that is not a synthetic
    world, or one rendered with other parameters (naming the parameter), and ValueError / TypeError
    for bad parameters. `odometry` adds `odometry_drives` (>= 2) long drives of `odometry_frames` frames (0-1.5 m
    apart, with turns and stops: path.long_drive_path), drive indices and odometry sequences drives ..
    drives + odometry_drives - 1: every one but the last joins the raw train split, the last is in no raw split
    (the held-out odometry test sequence); world.json's splits and odometry_sequences list them.
    `sensor_noise` False renders noise-free images with equal exposure in both cameras (the default
    adds SensorModel's mild read noise and exposure difference). `workers` processes render in
    parallel; the bytes written do not depend on it. Concurrent calls on one root (e.g. one per
    training process) serialise on a lock file inside root. A complete world whose files were
    since deleted is completed again (a stat of every expected file, ~10 ms for the default world).
    """
    spec = WorldSpec(
        drives=drives,
        frames=frames,
        width=width,
        height=height,
        seed=seed,
        odometry=odometry,
        odometry_frames=odometry_frames,
        odometry_drives=odometry_drives,
        sensor=SensorModel() if sensor_noise else SensorModel(noise_std=0.0, exposure_spread=0.0),
    )
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise WorldError(f"{root} exists and is not a folder; choose a folder for the synthetic world")
    if root.exists() and _read_world_file(root) is None and any(p.name != LOCK_FILE for p in root.iterdir()):
        raise WorldError(
            f"refusing to write the synthetic world into {root}: the folder is not empty and has no {WORLD_FILE} "
            f"(it was not created by superdepth-synth); choose a new or empty folder"
        )
    root.mkdir(parents=True, exist_ok=True)
    with _exclusive(root / LOCK_FILE):
        return _ensure_locked(root, spec, workers, progress)


def _remove_rendered(root: Path) -> None:
    for name in ("raw", "odometry", "splits"):
        if (root / name).is_dir():
            shutil.rmtree(root / name)
    (root / WORLD_FILE).unlink(missing_ok=True)


def _drop_stale(root: Path, spec: WorldSpec, stale: tuple[str, ...]) -> None:
    """Delete what UPGRADABLE_VERSIONS names as stale in an older world of `spec`, before it is completed."""
    if "poses" in stale:
        shutil.rmtree(root / "odometry" / "poses", ignore_errors=True)
    if "long drives" in stale and spec.odometry:
        for drive in range(spec.drives, len(spec.drive_frames())):
            shutil.rmtree(root / "raw" / DATE / drive_name(drive), ignore_errors=True)
            shutil.rmtree(root / "odometry" / "sequences" / f"{drive:02d}", ignore_errors=True)
            (root / "odometry" / "poses" / f"{drive:02d}.txt").unlink(missing_ok=True)
        shutil.rmtree(root / "splits", ignore_errors=True)


def _ensure_locked(root: Path, spec: WorldSpec, workers: int, progress: bool) -> Path:
    recorded = _read_world_file(root)
    if recorded is None and any(p.name != LOCK_FILE for p in root.iterdir()):
        raise WorldError(f"{root} changed while waiting for its lock: it is not empty and has no {WORLD_FILE}")
    if recorded is not None:
        if recorded.get("generator") != "superdepth.data.synthetic":
            raise WorldError(f"{root / WORLD_FILE} was not written by superdepth.data.synthetic; choose another folder")
        recorded_spec = _recorded_spec(recorded)
        if recorded_spec.get("generator_version") != spec.generator_version:
            if recorded_spec.get("generator_version") in UPGRADABLE_VERSIONS:
                # A world of other parameters is refused (naming the parameter), as one of this version is.
                _check_same_world(root, {"spec": {**recorded_spec, "generator_version": spec.generator_version}}, spec)
                # Keep the depth drives' frames, drop what that version got wrong; the rest is rewritten below
                # (an incomplete world rewrites its calibration, odometry files and splits, and renders what is
                # missing).
                _drop_stale(root, spec, UPGRADABLE_VERSIONS[recorded_spec["generator_version"]])
                recorded = {**recorded, "spec": spec.to_dict(), "complete": False}
            else:
                # Our own world from another generator version: its files are stale derived data. Re-render them
                # rather than mixing versions (per-frame writes would otherwise keep the old frames).
                _remove_rendered(root)
                recorded = {"spec": spec.to_dict()}
        _check_same_world(root, recorded, spec)
        if recorded.get("complete") is True and _all_files_present(root, spec):
            return root
    _write_world_file(root, spec, complete=False)  # first, so an interrupted world is recognised as ours
    _remove_partials(root)
    rig = make_rig(spec.width, spec.height)
    _write_calibration(root / "raw" / DATE, rig)
    _render_all(root, spec, workers, progress)
    _write_odometry(root, spec, rig)
    _write_splits(root, spec)
    _write_world_file(root, spec, complete=True)
    return root


class _Progress:
    """A rich progress bar over frames when enabled; a no-op callable otherwise."""

    def __init__(self, total: int, enabled: bool, description: str) -> None:
        self.total, self.enabled, self.description = total, enabled, description

    def __enter__(self):
        if not self.enabled:
            return lambda n=1: None
        self.bar = Progress(
            "[progress.description]{task.description}",
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )
        self.bar.__enter__()
        task = self.bar.add_task(self.description, total=self.total)
        return lambda n=1: self.bar.advance(task, n)

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.bar.__exit__(*exc)


@contextlib.contextmanager
def _exclusive(lock_path: Path):
    """Hold an exclusive advisory lock on lock_path (a no-op where fcntl does not exist)."""
    try:
        import fcntl  # POSIX only (the except below)
    except ImportError:  # Windows: no advisory locks; concurrent calls are the caller's concern there
        yield
        return
    with open(lock_path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def read_world_info(root: str | Path) -> dict:
    """The parsed world.json of a synthetic world at `root` (raises WorldError if there is none)."""
    info = _read_world_file(Path(root))
    if info is None:
        raise WorldError(f"{Path(root) / WORLD_FILE} not found: {root} is not a synthetic world")
    return info


__all__ = [
    "WorldError",
    "WorldSpec",
    "ensure_world",
    "read_world_info",
    "drive_name",
    "camera_poses",
    "odometry_poses",
    "drive_path",
    "vehicle_path",
    "DATE",
    "SPLIT_NAME",
]
