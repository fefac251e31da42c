"""Which code made a result: ``git describe`` of this checkout, and nothing for a package outside it."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

import superdepth
from superdepth import provenance

REPO = Path(provenance.__file__).resolve().parents[2]


def test_a_checkout_names_its_commit():
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    described = subprocess.run(
        ["git", "-C", str(REPO), "describe", "--always", "--dirty", "--abbrev=12"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    assert provenance.code_identity() == {"version": superdepth.__version__, "commit": described}


def test_a_package_inside_another_repository_names_no_commit(tmp_path, monkeypatch):
    # An installed copy in a venv that lives in a user's own repository: that repository's commit is not ours.
    if shutil.which("git") is None:
        pytest.skip("no git")
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    package = tmp_path / ".venv" / "lib" / "site-packages" / "superdepth"
    package.mkdir(parents=True)
    monkeypatch.setattr(provenance, "_PACKAGE_DIR", package.resolve())
    assert provenance.code_identity()["commit"] is None


def test_the_timestamp_is_utc_to_the_second():
    stamp = provenance.utc_timestamp()
    assert len(stamp) == 20 and stamp.endswith("Z") and stamp[10] == "T"
