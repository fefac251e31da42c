"""glibc malloc tuning (superdepth.host_malloc, host_malloc of conf/train.yaml): large tensors stop costing fresh,
kernel-zeroed pages every time they are allocated again."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
from omegaconf import OmegaConf

from superdepth import bench, host_malloc, train
from superdepth.errors import ConfigError
from superdepth.host_malloc import tune_from_config, tune_glibc_malloc

from helpers import REPO_ROOT
from helpers.runs import compose_train

_FAULTS = textwrap.dedent(
    """
    import json, resource, sys
    from superdepth.host_malloc import tune_glibc_malloc
    took = tune_glibc_malloc() if sys.argv[1] == "tuned" else None
    from superdepth.bench import build_step
    from superdepth.precision import auto_cpu_precision
    # A slim DispNet's training step at 512x192, batch 2: image-sized tensors of 0.8 to 6 MiB, made and freed. In
    # the precision training picks on this CPU: bf16 autocast on a CPU without bf16 hardware also allocates 54 and
    # 108 MiB buffers per step, above glibc's 32 MiB ceiling, which no setting keeps in the heap.
    step = build_step("subpixel", 512, 192, 2, auto_cpu_precision()[0], True, "cpu", width_multiplier=0.25)
    step.net.train()
    for _ in range(3):  # the heap grows to the step's size first
        step.step()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(2):
        step.step()
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 2
    print(json.dumps({"took": took, "faults_per_step": faults}))
    """
)


def _faults(mode: str) -> dict:
    result = subprocess.run(
        [sys.executable, "-c", _FAULTS, mode], capture_output=True, text=True, cwd=REPO_ROOT, check=True
    )
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_tuned_malloc_stops_the_page_faults_of_a_training_step():
    default, tuned = _faults("default"), _faults("tuned")
    assert tuned["took"] is True
    # Measured: 13 000 to 25 000 faults per step with glibc's defaults (its freed blocks go back to the kernel),
    # 1 to 2 000 once tuned (the ratio varied from 6x to 10 000x between runs) in bf16 on AVX-512/AMX machines;
    # 22 500 -> 3 100 (1 thread) and 26 900 -> 4 000 (2 threads) in float32 on a 2-core AVX2 EPYC (2026-12-22).
    assert default["faults_per_step"] > 2000, default
    assert tuned["faults_per_step"] < default["faults_per_step"] / 3, (default, tuned)


@pytest.mark.parametrize("bad", [{"mmap_threshold_mb": -1}, {"trim_threshold_mb": 4096}, {"top_pad_mb": 1.5}])
def test_values_outside_what_mallopt_takes_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        tune_glibc_malloc(**bad)


def test_the_training_config_is_checked_and_null_leaves_the_allocator_alone(monkeypatch):
    calls = []
    monkeypatch.setattr(host_malloc, "tune_glibc_malloc", lambda **kwargs: calls.append(kwargs) or True)
    assert tune_from_config(None) is None and calls == []
    conf = OmegaConf.load(REPO_ROOT / "conf" / "train.yaml")
    assert tune_from_config(conf.host_malloc) is True
    assert calls == [{"mmap_threshold_mb": 32, "trim_threshold_mb": 2047, "top_pad_mb": 64}]
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['arena_max'\]"):
        tune_from_config(OmegaConf.create({"arena_max": 2}))
    with pytest.raises(ConfigError, match=r"host_malloc=16: must be null or a mapping"):
        tune_from_config(16)
    monkeypatch.undo()
    with pytest.raises(ConfigError, match="conf/train.yaml: host_malloc: trim_threshold_mb"):
        tune_from_config({"trim_threshold_mb": 9999}, key="conf/train.yaml: host_malloc")


def test_training_and_the_bench_both_apply_the_configs_host_malloc(monkeypatch, tmp_path):
    """Both readers of conf/train.yaml's host_malloc go through the one checked path, before anything is written."""
    seen = []
    monkeypatch.setattr(host_malloc, "tune_glibc_malloc", lambda **kwargs: seen.append(kwargs) or True)
    bench._tune_host_malloc_as_training()
    assert seen == [{"mmap_threshold_mb": 32, "trim_threshold_mb": 2047, "top_pad_mb": 64}]
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['arena_max'\]"):
        train.run(compose_train(["+host_malloc.arena_max=2"]), run_dir=tmp_path / "run")
    assert not (tmp_path / "run").exists()
