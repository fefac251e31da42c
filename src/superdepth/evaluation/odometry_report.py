"""What an odometry evaluation writes for people and for other tools: KITTI poses files, top-down trajectory
plots, and the Table 2 markdown with its note on the constant-velocity baseline."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from superdepth.evaluation.constant_velocity import CONSTANT_VELOCITY
from superdepth.evaluation.odometry_scores import AVERAGE_ROWS, ODOMETRY_METRIC_KEYS

__all__ = [
    "constant_velocity_note",
    "odometry_table_markdown",
    "plot_trajectory",
    "snippet_note",
    "write_kitti_poses",
]


def write_kitti_poses(path: str | Path, poses: np.ndarray) -> Path:
    """Write ``(N, 4, 4)`` or ``(N, 3, 4)`` poses as KITTI ``poses/XX.txt``: 12 numbers per line, row-major [R | t]."""
    array = np.asarray(poses, dtype=np.float64)
    if array.ndim != 3 or array.shape[1:] not in ((3, 4), (4, 4)):
        raise ValueError(f"poses must have shape (N, 3, 4) or (N, 4, 4), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"poses for {path} contain {int((~np.isfinite(array)).sum())} non-finite values")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # 17 significant digits: the file reads back to the same float64 values.
    path.write_text("".join(" ".join(f"{v:.17g}" for v in pose[:3].ravel()) + "\n" for pose in array))
    return path


def plot_trajectory(
    path: str | Path, gt: np.ndarray, pred: np.ndarray, title: str, baseline: np.ndarray | None = None
) -> Path:
    """Top-down view (x right, z forward, metres) of ``(N, 4, 4)`` ground-truth and predicted poses, and of the
    constant-velocity ``baseline`` when given (dashed), as a PNG."""
    # Here, not at the top: importing this module must not switch matplotlib's backend, and superdepth-eval
    # would pay ~0.45 s at start-up for pyplot, which only the plots need.
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt  # after matplotlib.use("Agg")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(figsize=(6, 6))
    axes.plot(gt[:, 0, 3], gt[:, 2, 3], color="black", linewidth=1.5, label="ground truth")
    axes.plot(pred[:, 0, 3], pred[:, 2, 3], color="tab:red", linewidth=1.2, label="prediction")
    if baseline is not None:
        axes.plot(
            baseline[:, 0, 3],
            baseline[:, 2, 3],
            color="tab:blue",
            linewidth=1.0,
            linestyle="--",
            label="constant velocity",
        )
    axes.plot([gt[0, 0, 3]], [gt[0, 2, 3]], marker="o", color="black", linestyle="none", label="start")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("z (m)")
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_title(title)
    axes.legend(loc="best")
    axes.grid(True, linewidth=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def odometry_table_markdown(result: Mapping[str, Any], name: str = "model") -> str:
    """Table 2 layout: one row per sequence, then the train / test / overall averages (rows without sequences
    are left out); the model's columns, then the constant-velocity baseline's (``const. vel.``) when it was
    scored, and a note on the baseline's motion or why it was skipped."""

    def cell(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    def cells(entry: Mapping[str, Any]) -> list[str]:
        return [cell(entry[key]) for key in ODOMETRY_METRIC_KEYS]

    baseline = (result.get("baselines") or {}).get(CONSTANT_VELOCITY)
    metrics = ("t_rel (%)", "r_rel (°/100 m)", "ATE (m)", "snippet ATE (m)")
    header = ["Seq", "split", *(f"{name} {m}" for m in metrics)]
    if baseline is not None:
        header += [f"const. vel. {m}" for m in metrics]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for sequence, entry in result["sequences"].items():
        row = [sequence, entry["role"], *cells(entry)]
        if baseline is not None:
            row += cells(baseline["sequences"][sequence])
        lines.append("| " + " | ".join(row) + " |")
    for key, label in AVERAGE_ROWS:
        average = result["averages"][key]
        if average["sequences"]:
            row = [f"**{label}**", "", *cells(average)]
            if baseline is not None:
                row += cells(baseline["averages"][key])
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n\n" + snippet_note(result) + "\n\n" + constant_velocity_note(result) + "\n"


def snippet_note(result: Mapping[str, Any]) -> str:
    """One sentence on how the snippet ATE column of an evaluation result was computed."""
    length = result["protocol"].get("snippet_length")
    if length is None:
        return "Snippet ATE: not computed (snippet_length=null)."
    return (
        f"Snippet ATE (SfMLearner's, Zhou et al. CVPR 2017): every window of {length} consecutive frames, "
        f"re-expressed relative to its first frame, its own least-squares scale; sqrt(sum of squared position "
        f"errors) / {length}, the mean over windows."
    )


def constant_velocity_note(result: Mapping[str, Any]) -> str:
    """One sentence on the constant-velocity baseline of an evaluation result: its motion, or why it is absent."""
    baseline = (result.get("baselines") or {}).get(CONSTANT_VELOCITY)
    if baseline is None:
        reason = (result.get("baselines_skipped") or {}).get(CONSTANT_VELOCITY, "not computed")
        return f"Constant-velocity baseline: skipped ({reason})."
    motion = baseline["motion"]
    return (
        f"Constant-velocity baseline (const. vel.): the mean ground-truth frame-to-frame motion of train "
        f"sequence(s) {', '.join(motion['train_sequences'])} ({motion['steps']} steps: "
        f"{motion['speed_m_per_frame']:.3f} m and {motion['rotation_angle_deg']:.3f}° per frame), applied at "
        f"every frame."
    )
