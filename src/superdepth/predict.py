"""Run a trained model on your own images: ``python -m superdepth.predict checkpoint=PATH input=IMAGES``.

Console script ``superdepth-predict``; configuration ``conf/predict.yaml``. ``input`` is an image file, a
folder (its images, sorted), or a glob pattern (``'photos/*.jpg'``). For each image ``<name>`` it writes into
``output_dir``:

- ``<name>_disp.png``: the disparity, colour-mapped (magma; per-image range, or ``disp_range=[lo,hi]`` as a
  fraction of width for comparable colours), at the input image's size;
- ``<name>_depth.npy``: depth in metres, float32 (H, W), when a focal length and baseline are known: the
  checkpoint's training calibration (recorded during training), or ``focal_px=`` (at the input width) and
  ``baseline_m=``; since disparity is a fraction of width, depth = (f / W) B / d at any size;
- ``<name>.ply`` with ``point_cloud=true``: the coloured point cloud (principal point at the image centre).

Images are resized to the checkpoint's training resolution and processed in batches (``batch_size``), on the
GPU when available (``device=``). An unreadable input is reported with its path and skipped; the others are
still written, and the exit status is non-zero if any input failed. Checkpoints are read as data only.
"""

from __future__ import annotations

import glob
import logging
import sys
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
import torch.nn.functional as F
from omegaconf import DictConfig
from PIL import Image

from superdepth.config import CONF_DIR, quiet_known_warnings

__all__ = ["collect_inputs", "main", "predict", "write_ply"]

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm"}


def collect_inputs(spec: str) -> list[Path]:
    """The image files that ``spec`` (a file, a folder, or a glob pattern) names, sorted."""
    path = Path(spec).expanduser()
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    elif path.is_file():
        files = [path]
    else:
        files = sorted(Path(p) for p in glob.glob(str(path)) if Path(p).is_file())
    if not files:
        raise FileNotFoundError(f"input={spec}: no image file, folder with images, or glob match")
    return files


def write_ply(path: Path, depth: np.ndarray, colours: np.ndarray, focal_px: float) -> None:
    """Back-project a depth map (H, W) with a pinhole of focal ``focal_px`` centred on the image; binary PLY."""
    height, width = depth.shape
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    z = depth[valid]
    x = (u[valid] - (width - 1) / 2) * z / focal_px
    y = (v[valid] - (height - 1) / 2) * z / focal_px
    vertices = np.zeros(z.size, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                       ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    vertices["x"], vertices["y"], vertices["z"] = x, y, z
    rgb = colours[valid]
    vertices["red"], vertices["green"], vertices["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {z.size}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(vertices.tobytes())


def predict(cfg: DictConfig) -> dict[str, Any]:
    """Predict every input; returns ``{"written": [...], "failed": {path: reason}}``."""
    from rich.progress import track

    from superdepth import viz
    from superdepth.checkpoint import load_module
    from superdepth.data.kitti.frames import read_rgb_image

    device = torch.device(cfg.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    module, run_cfg = load_module(cfg.checkpoint, map_location=device)
    module.eval_post_process = bool(cfg.post_process)
    height, width = int(run_cfg.resolution.height), int(run_cfg.resolution.width)
    calibration = module.calibration.detach().cpu().tolist()
    if cfg.baseline_m is not None:
        calibration[1] = float(cfg.baseline_m)
    focal_given = cfg.focal_px is not None
    files = collect_inputs(str(cfg.input))
    output_dir = Path(cfg.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    written: list[str] = []
    failed: dict[str, str] = {}
    batch_size = int(cfg.batch_size)
    for start in track(range(0, len(files), batch_size), description="predicting", disable=not cfg.progress_bar):
        images, tensors = [], []
        for path in files[start : start + batch_size]:
            try:
                rgb = np.asarray(read_rgb_image(path), dtype=np.uint8)
            except OSError as err:  # read_rgb_image raises OSError, naming the file, for anything undecodable
                failed[str(path)] = f"unreadable image ({err})"
                log.error("%s: unreadable image, skipped (%s)", path, err)
                continue
            images.append((path, rgb))
            tensor = torch.from_numpy(rgb).permute(2, 0, 1).float().div(255.0)[None]
            tensors.append(F.interpolate(tensor, size=(height, width), mode="bilinear", align_corners=False))
        if not images:
            continue
        with torch.no_grad():
            disparity = module.predict_disparity(torch.cat(tensors).to(device)).float().cpu()
        for (path, rgb), disp in zip(images, disparity):
            h, w = rgb.shape[:2]
            disp_full = F.interpolate(disp[None], size=(h, w), mode="bilinear", align_corners=False)[0, 0].numpy()
            stem = output_dir / path.stem
            vmin, vmax = (None, None) if cfg.disp_range is None else (float(cfg.disp_range[0]), float(cfg.disp_range[1]))
            Image.fromarray(viz.colorize(disp_full, cmap=cfg.colormap, vmin=vmin, vmax=vmax)).save(f"{stem}_disp.png")
            written.append(f"{stem}_disp.png")
            focal_over_width = float(cfg.focal_px) / w if focal_given else calibration[0]
            if focal_over_width > 0 and calibration[1] > 0:
                depth = (focal_over_width * calibration[1] / np.maximum(disp_full, 1e-6)).astype(np.float32)
                np.save(f"{stem}_depth.npy", depth)
                written.append(f"{stem}_depth.npy")
                if cfg.point_cloud:
                    write_ply(Path(f"{stem}.ply"), depth, rgb, focal_over_width * w)
                    written.append(f"{stem}.ply")
    if not any(p.endswith("_depth.npy") for p in written) and images:
        log.warning("no depth written: the checkpoint has no training calibration; give focal_px= and baseline_m=")
    return {"written": written, "failed": failed}


@hydra.main(config_path=str(CONF_DIR), config_name="predict", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> None:
    quiet_known_warnings()
    result = predict(cfg)
    print(f"wrote {len(result['written'])} files into {cfg.output_dir}")
    for path, reason in result["failed"].items():
        print(f"skipped {path}: {reason}", file=sys.stderr)
    if result["failed"]:
        # Hydra drops a task's return value; SystemExit passes through it as the exit status.
        sys.exit(1)


def main() -> None:
    """Console script ``superdepth-predict``; exit status 1 when an input could not be read."""
    _hydra_main()


if __name__ == "__main__":
    main()
