"""Make docs/synthetic_world.png: one left image of the default world, its dense depth and its lidar
scan projected through the calibration, stacked.

    python -m superdepth.data.synthetic.preview [--out docs/synthetic_world.png] [--drive D] [--frame K]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .render import DriveScene, SensorModel, render_frame
from .rig import make_rig
from .world import DEFAULT_HEIGHT, DEFAULT_WIDTH, WorldSpec, drive_path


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


def make_preview(out: Path, drive: int, frame: int, seed: int = 0) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = WorldSpec(seed=seed)
    rig = make_rig(DEFAULT_WIDTH, DEFAULT_HEIGHT)
    poses = drive_path(seed, drive, max(spec.frames, frame + 1))
    scene = DriveScene.build(seed, poses)
    rendered = render_frame(scene, rig, poses[frame], SensorModel(), np.random.default_rng(0))
    rect = np.eye(4)
    rect[:3, :3] = rig.rect_from_cam0
    projection = rig.projection(2) @ rect @ rig.cam0_from_lidar()  # REFERENCE.md section 2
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
    axes[2].scatter(uu, vv, c=1.0 / sparse[vv, uu], cmap="magma", s=0.6, vmin=0.0, vmax=np.nanpercentile(inverse, 98),
                    linewidths=0)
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
    parser.add_argument("--drive", type=int, default=spec.split_drives()["test"][0],
                        help="0-based drive (default: the first test drive)")
    parser.add_argument("--frame", type=int, default=2)
    args = parser.parse_args(argv)
    if args.drive < 0 or args.frame < 0:
        parser.error(f"--drive and --frame must be >= 0, got {args.drive}, {args.frame}")
    print(make_preview(args.out, args.drive, args.frame))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
