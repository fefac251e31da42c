"""Nothing is lost on failure: checkpoints survive SIGKILL at any moment (also with $TMPDIR on another
filesystem), SIGTERM writes last.ckpt and exits non-zero, a damaged last.ckpt falls back to the one before,
and a run folder has one owner."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from superdepth.checkpoint import CheckpointError, load_checkpoint
from superdepth.checkpoint_io import (
    LAST_NAME,
    PARTIAL_SUFFIX,
    PREVIOUS_NAME,
    AtomicCheckpointIO,
    choose_resume_checkpoint,
    remove_stale_partials,
    write_atomic,
)
from superdepth.config import CONF_DIR
from superdepth.errors import RunFolderError
from superdepth.run_folder import LOCK_NAME, hold_run_folder

from helpers.runs import tiny_world_overrides

MAX_STEPS = 8
# 4 drives of 8 frames: 24 training triplets at batch 2, so 12 steps per epoch; a checkpoint at every step.
TRAIN = [
    "resolution=128x64",
    "data.batch_size=2",
    "trainer.max_epochs=-1",
    f"trainer.max_steps={MAX_STEPS}",
    "progress_bar=false",
    "report_baseline=false",
    "model.depth_net.width_multiplier=0.25",
    "checkpoint_every_n_steps=1",
    "trainer.check_val_every_n_epoch=100",
    "model.log_images_every_n_steps=0",
]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    from superdepth.data.synthetic import ensure_world

    root = tmp_path_factory.mktemp("durable") / "world"
    ensure_world(root, drives=4, frames=8, width=160, height=48, progress=False)
    return root


def _overrides(world: Path, run_dir: Path, *extra: str) -> list[str]:
    return [*tiny_world_overrides(world, drives=4, frames=8), *TRAIN, f"hydra.run.dir={run_dir}", *extra]


def _other_filesystem_tmpdir(tmp_path: Path) -> Path:
    """A temp folder on another filesystem than tmp_path where there is one (/dev/shm is a tmpfs on Linux)."""
    shm = Path("/dev/shm")
    if shm.is_dir() and os.access(shm, os.W_OK) and os.stat(shm).st_dev != os.stat(tmp_path).st_dev:
        folder = shm / f"superdepth-test-{os.getpid()}-{tmp_path.name}"
        folder.mkdir()
        return folder
    folder = tmp_path / "tmpdir"
    folder.mkdir()
    return folder


def _train_process(world: Path, run_dir: Path, tmpdir: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, TMPDIR=str(tmpdir), OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "superdepth.train", *_overrides(world, run_dir, *extra)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _partials(ckpt_dir: Path) -> list[Path]:
    return sorted(ckpt_dir.glob(f".*{PARTIAL_SUFFIX}")) if ckpt_dir.is_dir() else []


def _kill_when(process: subprocess.Popen, condition, timeout: float = 240.0) -> bool:
    """SIGKILL ``process`` as soon as ``condition()`` holds (polled every ~0.5 ms); False if it ended first."""
    deadline = time.monotonic() + timeout
    while process.poll() is None and time.monotonic() < deadline:
        if condition():
            process.kill()
            process.wait()
            return True
        time.sleep(0.0005)
    process.wait()
    return False


def test_sigkill_at_any_moment_loses_nothing_and_leaves_no_temp_file(world, tmp_path):
    run_dir, ckpt_dir = tmp_path / "run", tmp_path / "run" / "checkpoints"
    tmpdir = _other_filesystem_tmpdir(tmp_path)
    last = ckpt_dir / LAST_NAME
    kills = []

    def writing(process):  # in the middle of replacing last.ckpt: this process's own partial file exists
        return lambda: (
            last.is_file() and any(p.name.endswith(f".{process.pid}{PARTIAL_SUFFIX}") for p in _partials(ckpt_dir))
        )

    def after_writes(count):  # last.ckpt has been replaced `count` times since the process started
        seen = set()

        def condition():
            try:
                seen.add(last.stat().st_ino)
            except FileNotFoundError:
                pass
            return len(seen) > count

        return lambda process: condition

    # 1: in the middle of replacing last.ckpt; 2: between writes, a few steps on; 3: in the middle of the first
    # write after a resume. Each later run resumes the folder with ckpt_path=last.
    moments = [writing, after_writes(2), writing]
    for attempt, moment in enumerate(moments):
        process = _train_process(world, run_dir, tmpdir, *(["ckpt_path=last"] if attempt else []))
        kills.append(_kill_when(process, moment(process)))
    assert all(kills), f"the training ended before it could be killed ({kills})"
    assert not (run_dir / "metrics.json").exists()
    process = _train_process(world, run_dir, tmpdir, "ckpt_path=last")
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr[-3000:]
    assert json.loads((run_dir / "metrics.json").read_text())["global_step"] == MAX_STEPS
    assert load_checkpoint(last)["global_step"] == MAX_STEPS
    assert _partials(ckpt_dir) == []
    assert list(tmpdir.iterdir()) == [], "a checkpoint write went through $TMPDIR"
    tmpdir.rmdir()


def test_sigterm_writes_last_ckpt_and_exits_non_zero(world, tmp_path):
    run_dir = tmp_path / "run"
    last = run_dir / "checkpoints" / LAST_NAME
    process = _train_process(world, run_dir, tmp_path, "checkpoint_every_n_steps=3")
    # Once training runs (the periodic last.ckpt of step 3 exists), SIGTERM: Lightning stops after the running
    # batch, LastCheckpoint writes the step reached, and the process exits 128 + 15 like a killed one.
    deadline = time.monotonic() + 240
    while process.poll() is None and time.monotonic() < deadline and not last.is_file():
        time.sleep(0.01)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGTERM, stderr[-3000:]
    log = (run_dir / "train.log").read_text()
    assert "SIGTERM at step" in log and "ckpt_path=last" in log
    step = load_checkpoint(last)["global_step"]
    assert 3 <= step < MAX_STEPS
    assert not (run_dir / "metrics.json").exists()


# --- the pieces --------------------------------------------------------------------------------------------

_SLOW_WRITER = """
import sys, time
from superdepth.checkpoint_io import write_atomic
def write(file):
    file.write(b"new" * 1000)
    file.flush()
    print("writing", flush=True)
    time.sleep(60)
write_atomic(sys.argv[1], write)
"""


def test_a_killed_write_leaves_the_old_file_whole_and_a_partial_that_is_cleared(tmp_path):
    target = tmp_path / "checkpoints" / "last.ckpt"
    target.parent.mkdir()
    target.write_bytes(b"old")
    process = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, str(target)], stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "writing"
    process.kill()
    process.wait()
    assert target.read_bytes() == b"old"
    assert len(_partials(target.parent)) == 1
    assert remove_stale_partials(target.parent) and _partials(target.parent) == []


def test_a_failed_write_removes_its_partial_and_keeps_the_old_file(tmp_path):
    target = tmp_path / "last.ckpt"
    target.write_bytes(b"old")

    def fail(file):
        file.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomic(target, fail)
    assert target.read_bytes() == b"old" and _partials(tmp_path) == []


def test_replacing_last_ckpt_keeps_the_one_before(tmp_path):
    io = AtomicCheckpointIO()
    io.save_checkpoint({"global_step": 1}, tmp_path / LAST_NAME)
    io.save_checkpoint({"global_step": 2}, tmp_path / LAST_NAME)
    assert torch.load(tmp_path / LAST_NAME, weights_only=True)["global_step"] == 2
    assert torch.load(tmp_path / PREVIOUS_NAME, weights_only=True)["global_step"] == 1
    io.save_checkpoint({"global_step": 3}, tmp_path / "best.ckpt")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["best.ckpt", LAST_NAME, PREVIOUS_NAME])


def test_resume_falls_back_to_the_previous_checkpoint_naming_both(tmp_path):
    def readable(path: Path):
        return None if path.read_bytes() == b"whole" else "truncated"

    (tmp_path / PREVIOUS_NAME).write_bytes(b"whole")
    (tmp_path / LAST_NAME).write_bytes(b"trunc")
    path, note = choose_resume_checkpoint(tmp_path, readable)
    assert path == tmp_path / PREVIOUS_NAME and str(tmp_path / LAST_NAME) in note and PREVIOUS_NAME in note
    (tmp_path / LAST_NAME).write_bytes(b"whole")
    assert choose_resume_checkpoint(tmp_path, readable) == (tmp_path / LAST_NAME, None)
    (tmp_path / LAST_NAME).unlink()
    assert choose_resume_checkpoint(tmp_path, readable)[0] == tmp_path / PREVIOUS_NAME
    (tmp_path / PREVIOUS_NAME).write_bytes(b"trunc")
    with pytest.raises(ValueError, match=f"{LAST_NAME}: missing; .*{PREVIOUS_NAME}: truncated"):
        choose_resume_checkpoint(tmp_path, readable)


def _compose(world: Path, run_dir: Path, *extra: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        overrides = [o for o in _overrides(world, run_dir, *extra) if not o.startswith("hydra.")]
        return compose("train", overrides=overrides)


@pytest.fixture(scope="module")
def finished_run(world, tmp_path_factory) -> Path:
    from superdepth.train import run

    run_dir = tmp_path_factory.mktemp("finished") / "run"
    run(_compose(world, run_dir, "trainer.max_steps=2"), run_dir=run_dir)
    return run_dir


def test_ckpt_path_last_resumes_from_the_previous_checkpoint_when_last_is_damaged(world, finished_run, tmp_path):
    from superdepth.train import _resolve_ckpt_path

    ckpt_dir = finished_run / "checkpoints"
    whole = (ckpt_dir / LAST_NAME).read_bytes()
    (ckpt_dir / LAST_NAME).write_bytes(whole[: len(whole) // 3])
    try:
        assert _resolve_ckpt_path("last", ckpt_dir) == str(ckpt_dir / PREVIOUS_NAME)
        (ckpt_dir / PREVIOUS_NAME).rename(tmp_path / "kept")
        with pytest.raises(CheckpointError, match=r"ckpt_path=last: no whole checkpoint .*truncated.*missing"):
            _resolve_ckpt_path("last", ckpt_dir)
    finally:
        if (tmp_path / "kept").exists():
            (tmp_path / "kept").rename(ckpt_dir / PREVIOUS_NAME)
        (ckpt_dir / LAST_NAME).write_bytes(whole)


def test_a_new_run_into_a_folder_holding_a_run_is_refused_unless_overwrite(world, finished_run, tmp_path):
    from superdepth.train import run

    before = (finished_run / "metrics.json").read_bytes()
    with pytest.raises(RunFolderError, match=r"already holds a run .*ckpt_path=last.*overwrite=true"):
        run(_compose(world, finished_run, "trainer.max_steps=1"), run_dir=finished_run)
    assert (finished_run / "metrics.json").read_bytes() == before
    assert load_checkpoint(finished_run / "checkpoints" / LAST_NAME)["global_step"] == 2

    copy = tmp_path / "copy"
    subprocess.run(["cp", "-a", str(finished_run), str(copy)], check=True)
    result = run(_compose(world, copy, "trainer.max_steps=1", "overwrite=true"), run_dir=copy)
    assert result["global_step"] == 1
    assert load_checkpoint(copy / "checkpoints" / LAST_NAME)["global_step"] == 1
    # The old run's files went with it (one write of last.ckpt per step: a 1-step run has no previous one).
    assert not (copy / "checkpoints" / PREVIOUS_NAME).exists()
    assert (copy / "metrics.json").read_bytes() != before


@pytest.mark.parametrize("overwrite", [False, True])
def test_a_requeued_slurm_job_resumes_its_folder_instead_of_being_refused(
    world, finished_run, tmp_path, monkeypatch, caplog, overwrite
):
    from superdepth.train import run

    copy = tmp_path / "copy"
    subprocess.run(["cp", "-a", str(finished_run), str(copy)], check=True)
    extra = ("trainer.max_steps=3",) + (("overwrite=true",) if overwrite else ())
    monkeypatch.setenv("SLURM_RESTART_COUNT", "1")  # what SLURM sets in a requeued job
    with caplog.at_level(logging.WARNING, logger="superdepth.run_folder"):
        result = run(_compose(world, copy, *extra), run_dir=copy)
    # Resumed at step 2 (the finished run's last.ckpt) and went on to 3; overwrite=true did not wipe it.
    assert "requeued SLURM job (SLURM_RESTART_COUNT=1): resuming" in caplog.text
    assert result["global_step"] == 3 and load_checkpoint(copy / "checkpoints" / LAST_NAME)["global_step"] == 3
    assert load_checkpoint(copy / "checkpoints" / PREVIOUS_NAME)["global_step"] == 2
    # Not requeued (no SLURM_RESTART_COUNT, or 0): a new run into that folder is refused as before.
    monkeypatch.setenv("SLURM_RESTART_COUNT", "0")
    with pytest.raises(RunFolderError, match="already holds a run"):
        run(_compose(world, copy, "trainer.max_steps=4"), run_dir=copy)


def test_a_second_training_in_a_held_run_folder_is_refused_naming_the_holder(world, tmp_path):
    from superdepth.train import run

    run_dir = tmp_path / "run"
    with hold_run_folder(run_dir):
        assert f"pid {os.getpid()}" in (run_dir / LOCK_NAME).read_text()
        with pytest.raises(RunFolderError, match=rf"in use by pid {os.getpid()} "):
            run(_compose(world, run_dir, "trainer.max_steps=1"), run_dir=run_dir)
    assert not (run_dir / "checkpoints").exists()
    with hold_run_folder(run_dir):  # released: it can be taken again
        pass


def test_the_run_clock_carries_a_checkpoints_time_and_refuses_values_no_clock_writes():
    from superdepth.callbacks import RunClock

    clock = RunClock(started=time.perf_counter() - 2.0)
    assert 2.0 <= clock.state_dict()["elapsed_s"] < 60
    resumed = RunClock(started=time.perf_counter())
    resumed.load_state_dict({"elapsed_s": 100.0})
    assert resumed.carried_s == 100.0 and 100.0 <= resumed.elapsed_s() < 160
    # What the resumed run saves again carries on from there.
    assert resumed.state_dict()["elapsed_s"] >= 100.0
    # A test or validation restoring a checkpoint does not set the clock back.
    tested = RunClock()
    tested.setup(None, None, "test")
    tested.load_state_dict({"elapsed_s": 100.0})
    assert tested.carried_s == 0.0
    for bad in (float("nan"), float("inf"), -1.0, True, "12", None):
        with pytest.raises(ValueError, match=r"RunClock.elapsed_s must be a finite number >= 0"):
            RunClock().load_state_dict({"elapsed_s": bad})
