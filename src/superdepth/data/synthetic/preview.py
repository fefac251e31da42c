"""Make docs/synthetic_world.png: one left image of the default world, its dense depth and its lidar
scan projected through the calibration, stacked.

    python -m superdepth.data.synthetic.preview [--out docs/synthetic_world.png] [--drive D] [--frame K]
                                                [--odometry-drives N] [--odometry-frames F]

Any drive of the default world with its long odometry drives (indices 10 .. 10 + N - 1) can be drawn; its poses
are the world's own (WorldSpec.vehicle_poses: path.long_drive_path for the long drives), so the frame shows the
place the world renders there. The sensor noise is drawn from a fixed generator, not the world's per frame one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .render import DriveScene, SensorModel, render_frame
from .rig import make_rig
from .world import DEFAULT_ODOMETRY_DRIVES, DEFAULT_ODOMETRY_FRAMES, WorldSpec


def lidar_depth_image(points: np.ndarray, projection: np.ndarray, width: int, height: int) -> np.ndarray:
    """Sparse (H, W) camera-z image of lidar points (N, >=3) under the 3x4 lidar-to-pixel `projection`,
    nearest point per pixel, 0 = none. Pixel centres at integer coordinates (this world's convention)."""
    xyz1 = np.concatenate([points[:, :3].astype(np.float64), np.ones((len(points), 1))], axis=1)
    uvz = xyz1 @ projection.T
    z = uvz[:, 2]
    ahead = z > 0.1
    u = np.round(uvz[ahead, 0] / z[ahead]).astype(int)
    v = np.round(uvz[ahead, 1] / z[ahead]).astype(int)
    z = z[ahead]
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    u, v, z = u[inside], v[inside], z[inside]
    image = np.zeros((height, width))
    order = np.argsort(-z)  # far first, so the nearest point is written last and wins
    image[v[order], u[order]] = z[order]
    return image


def preview_spec(
    seed: int = 0, odometry_drives: int = DEFAULT_ODOMETRY_DRIVES, odometry_frames: int = DEFAULT_ODOMETRY_FRAMES
) -> WorldSpec:
    """The world the preview draws from: the default world (its depth drives) with its long odometry drives."""
    return WorldSpec(seed=seed, odometry=True, odometry_drives=odometry_drives, odometry_frames=odometry_frames)


def check_drive_frame(spec: WorldSpec, drive: int, frame: int) -> None:
    """ValueError unless `spec`'s world has 0-based drive `drive` and its frame `frame`."""
    frames = spec.drive_frames()
    if isinstance(drive, bool) or not isinstance(drive, (int, np.integer)) or not 0 <= drive < len(frames):
        raise ValueError(
            f"drive must be 0 .. {len(frames) - 1} ({spec.drives} depth drives, then "
            f"{len(spec.long_drives())} long odometry drives), got {drive!r}"
        )
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or not 0 <= frame < frames[drive]:
        raise ValueError(f"frame must be 0 .. {frames[drive] - 1} for drive {drive}, got {frame!r}")


def preview_poses(spec: WorldSpec, drive: int, frame: int) -> np.ndarray:
    """Vehicle-to-world poses of 0-based drive `drive` of `spec`'s world, as the world renders it (ValueError for
    a drive or frame the world does not have)."""
    check_drive_frame(spec, drive, frame)
    return spec.vehicle_poses(drive)


def make_preview(
    out: Path,
    drive: int,
    frame: int,
    seed: int = 0,
    *,
    odometry_drives: int = DEFAULT_ODOMETRY_DRIVES,
    odometry_frames: int = DEFAULT_ODOMETRY_FRAMES,
) -> Path:
    # Here, not at the top: importing this module must not switch matplotlib's backend, and pyplot costs
    # ~0.4 s, which only the preview image needs.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after matplotlib.use("Agg")

    spec = preview_spec(seed, odometry_drives, odometry_frames)
    rig = make_rig(spec.width, spec.height)
    poses = preview_poses(spec, drive, frame)
    scene = DriveScene.build(seed, poses)
    rendered = render_frame(scene, rig, poses[frame], SensorModel(), np.random.default_rng(0))
    rect = np.eye(4)
    rect[:3, :3] = rig.rect_from_cam0
    projection = rig.projection(2) @ rect @ rig.cam0_from_lidar()  # the KITTI raw devkit (Geiger et al., IJRR 2013)
    sparse = lidar_depth_image(rendered.lidar, projection, rig.width, rig.height)

    fig, axes = plt.subplots(3, 1, figsize=(rig.width / 100, 3 * rig.height / 100 + 0.75), dpi=100)
    axes[0].imshow(rendered.left)
    axes[0].set_title("left image (image_02)", fontsize=8)
    depth = rendered.depth_left
    inverse = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-3), np.nan)
    axes[1].imshow(inverse, cmap="magma", vmin=0.0, vmax=np.nanpercentile(inverse, 98))
    axes[1].set_title("dense depth (proj_depth/groundtruth, inverse depth; sky = no ground truth, white)", fontsize=8)
    axes[2].imshow((rendered.left * 0.35).astype(np.uint8))
    vv, uu = np.nonzero(sparse)
    axes[2].scatter(
        uu, vv, c=1.0 / sparse[vv, uu], cmap="magma", s=0.6, vmin=0.0, vmax=np.nanpercentile(inverse, 98), linewidths=0
    )
    axes[2].set_title(f"lidar scan projected with the calibration files ({len(rendered.lidar)} returns)", fontsize=8)
    for ax in axes:
        ax.set_axis_off()
        ax.set_xlim(-0.5, rig.width - 0.5)
        ax.set_ylim(rig.height - 0.5, -0.5)
    fig.tight_layout(pad=0.3)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, metadata={"Software": None})
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/synthetic_world.png"))
    spec = WorldSpec()
    parser.add_argument(
        "--drive",
        type=int,
        default=spec.split_drives()["test"][0],
        help=f"0-based drive (default: the first test drive); {spec.drives} and up are the long odometry drives",
    )
    parser.add_argument("--frame", type=int, default=2)
    parser.add_argument(
        "--odometry-drives",
        type=int,
        default=DEFAULT_ODOMETRY_DRIVES,
        help="long drives of the world (as superdepth-synth --odometry-drives)",
    )
    parser.add_argument(
        "--odometry-frames",
        type=int,
        default=DEFAULT_ODOMETRY_FRAMES,
        help="frames per long drive (as superdepth-synth --odometry-frames)",
    )
    args = parser.parse_args(argv)
    try:
        check_drive_frame(preview_spec(0, args.odometry_drives, args.odometry_frames), args.drive, args.frame)
    except ValueError as error:
        parser.error(str(error))
    print(
        make_preview(
            args.out, args.drive, args.frame, odometry_drives=args.odometry_drives, odometry_frames=args.odometry_frames
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
