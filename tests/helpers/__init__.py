"""Helpers shared by the tests: KITTI-format trees written by hand, tiny training runs, the repository root."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
