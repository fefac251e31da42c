"""Scoring one predicted trajectory and averaging over sequences, as the paper's Table 2 does.

A sequence is named by two digits (``"09"``) and has a role: ``train``, ``test`` or ``other`` (neither list).
t_rel / r_rel are the KITTI odometry devkit's segment errors (Geiger et al., CVPR 2012;
:func:`superdepth.metrics.odometry.kitti_odometry_errors`), ATE the absolute trajectory error after alignment,
snippet ATE SfMLearner's error of short windows, each with its own scale (Zhou et al., CVPR 2017;
:func:`superdepth.metrics.odometry.trajectory_snippet_ate`).
The averages are unweighted means over sequences: the paper's Train / Test / Avg rows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from superdepth.errors import ConfigError

__all__ = [
    "AVERAGE_ROWS",
    "ODOMETRY_METRIC_KEYS",
    "ROLES",
    "averages",
    "sequence_name",
    "sequence_roles",
    "trajectory_scores",
]

ROLES = ("train", "test", "other")
# Per sequence and in every average, in table order.
ODOMETRY_METRIC_KEYS = ("t_rel", "r_rel", "ate", "snippet_ate")
AVERAGE_ROWS = (("train", "Train avg"), ("test", "Test avg"), ("overall", "Overall avg"))


def sequence_name(sequence: str | int) -> str:
    text = str(sequence)
    if not (text.isascii() and text.isdigit()):  # isdigit alone takes '²' and '٣'; int() refuses or misreads them
        raise ConfigError(f"an odometry sequence is a number such as '09', got {sequence!r}")
    return f"{int(text):02d}"


def sequence_roles(
    sequences: Sequence[str | int] | None,
    train_sequences: Sequence[str | int] | None,
    test_sequences: Sequence[str | int] | None,
) -> dict[str, str]:
    """Sequence name (``"09"``) -> ``"train"`` / ``"test"`` / ``"other"``; ``sequences=None``: train then test ones."""
    train = [sequence_name(s) for s in (train_sequences or [])]
    test = [sequence_name(s) for s in (test_sequences or [])]
    chosen = [sequence_name(s) for s in sequences] if sequences is not None else train + test
    if not chosen:
        raise ConfigError("sequences: none given and the data config has no train_sequences / test_sequences")
    roles: dict[str, str] = {}
    for name in chosen:
        roles[name] = "test" if name in test else "train" if name in train else "other"
    return roles


def _mean(values: list[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return float(np.mean(present)) if present else None


def averages(sequences: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Unweighted means over sequences, as the paper's Train / Test / Avg rows."""
    groups = {
        "train": [s for s, e in sequences.items() if e["role"] == "train"],
        "test": [s for s, e in sequences.items() if e["role"] == "test"],
        "overall": list(sequences),
    }
    return {
        key: {
            **{metric: _mean([sequences[s][metric] for s in names]) for metric in ODOMETRY_METRIC_KEYS},
            "sequences": names,
        }
        for key, names in groups.items()
    }


def trajectory_scores(
    gt: np.ndarray,
    pred: np.ndarray,
    lengths: Sequence[float],
    step: int,
    align: str,
    segments: bool,
    snippet_length: int | None,
) -> dict[str, Any]:
    """t_rel / r_rel (``None`` unless ``segments``), segment counts, ATE and snippet ATE (``None`` when
    ``snippet_length`` is ``None`` or longer than the sequence) of one ``(N, 4, 4)`` prediction."""
    # superdepth.metrics pulls in torchmetrics (~1.4 s): kept off the start-up of superdepth-eval
    from superdepth.metrics.odometry import absolute_trajectory_error, kitti_odometry_errors, trajectory_snippet_ate

    if segments:
        errors = kitti_odometry_errors(gt, pred, lengths=lengths, step=step)
    else:
        errors = {"t_rel": None, "r_rel": None, "num_segments": 0, "per_length": {}}
    ate = absolute_trajectory_error(gt, pred, alignment=align)
    snippets = None
    if snippet_length is not None and len(gt) >= snippet_length:
        snippets = trajectory_snippet_ate(gt, pred, snippet_length)
    return {
        "t_rel": errors["t_rel"],
        "r_rel": errors["r_rel"],
        "num_segments": errors["num_segments"],
        "per_length": {str(k): v for k, v in errors["per_length"].items()},
        "ate": ate["rmse"],
        "ate_stats": ate,
        "snippet_ate": None if snippets is None else snippets["mean"],
        "snippet_ate_stats": snippets,
    }
