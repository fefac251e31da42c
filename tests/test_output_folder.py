"""Output folders of predict / evaluate / export: checked before anything is created, the log copied in."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from superdepth.errors import ConfigError
from superdepth.output_folder import check_output_dir, create_output_dir, log_file

log = logging.getLogger("superdepth.tests.output_folder")


@pytest.fixture(autouse=True)
def _info_level():
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.INFO)
    yield
    root.setLevel(level)


def test_check_output_dir_accepts_new_and_existing_folders_and_creates_nothing(tmp_path):
    assert check_output_dir(tmp_path) == tmp_path
    assert check_output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    assert create_output_dir(tmp_path / "a" / "b").is_dir()


def test_check_output_dir_names_the_key_for_a_file_or_a_path_under_a_file(tmp_path):
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    with pytest.raises(ConfigError, match=r"^output_dir=.*file.txt: exists and is not a folder$"):
        check_output_dir(afile)
    with pytest.raises(ConfigError, match=r"^out=.*: cannot be created, .*file.txt is not a folder$"):
        check_output_dir(afile / "sub", key="out")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_check_output_dir_refuses_an_unwritable_parent(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    with pytest.raises(ConfigError, match="is not writable"):
        check_output_dir(locked / "out")


def test_log_file_holds_records_until_its_folder_exists(tmp_path):
    folder = tmp_path / "out"
    with log_file(folder / "job.log", wait_for_folder=True):
        log.info("before the folder")
        assert not folder.exists()
        folder.mkdir()
        log.info("after the folder")
    lines = (folder / "job.log").read_text().splitlines()
    assert [line.rsplit(" - ", 1)[1] for line in lines] == ["before the folder", "after the folder"]
    assert lines[0].startswith("[") and "][superdepth.tests.output_folder][INFO] - " in lines[0]


def test_log_file_writes_held_records_when_the_folder_appears_after_the_last_one(tmp_path):
    folder = tmp_path / "out"
    with log_file(folder / "job.log", wait_for_folder=True):
        log.info("only record")
        folder.mkdir()
    assert (folder / "job.log").read_text().endswith("only record\n")


def test_log_file_leaves_nothing_when_the_folder_never_appears(tmp_path):
    handlers = list(logging.getLogger().handlers)
    with log_file(tmp_path / "never" / "job.log", wait_for_folder=True):
        log.info("dropped")
        assert len(logging.getLogger().handlers) == len(handlers) + 1
    assert not (tmp_path / "never").exists()
    assert logging.getLogger().handlers == handlers


def _cli(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=dict(os.environ),
        timeout=300,
    )


@pytest.mark.parametrize("module", ["superdepth.evaluate", "superdepth.export"])
def test_an_output_dir_that_is_a_file_is_one_error_line(module, tmp_path):
    afile = tmp_path / "taken"
    afile.write_text("x")
    result = _cli(module, f"checkpoint={tmp_path / 'missing.ckpt'}", f"output_dir={afile}", cwd=tmp_path)
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    assert f"output_dir={afile}: exists and is not a folder" in result.stderr
    assert afile.read_text() == "x"


@pytest.mark.parametrize("module", ["superdepth.evaluate", "superdepth.export"])
def test_a_failed_check_leaves_no_output_folder_and_no_log(module, tmp_path):
    result = _cli(module, f"checkpoint={tmp_path / 'missing.ckpt'}", f"output_dir={tmp_path / 'out'}", cwd=tmp_path)
    assert result.returncode == 2, result.stderr[-2000:]
    assert "missing.ckpt" in result.stderr
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []
