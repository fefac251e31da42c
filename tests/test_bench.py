"""The benchmark's pieces: FLOP counts, the peak measurements' bookkeeping, the op classes of the profile summary,
the table and files of `superdepth-bench`. No test asserts a time: every measured number here is only checked to
be there, positive, or consistent with the counts it was derived from."""

from __future__ import annotations

import json
import mmap
import subprocess

import pytest
import torch

from superdepth import bench, host_malloc, profiling
from superdepth.cli import bench as bench_cli

from helpers import REPO_ROOT

TINY = dict(upsampler="subpixel", width=64, height=64, batch=1, precision="32-true", channels_last=False)


# FLOPs.
@pytest.mark.parametrize("stride", [1, 2])
def test_the_flop_count_of_one_convolution_is_2_cin_cout_k2_hw_b_per_pass(stride):
    conv = torch.nn.Conv2d(8, 16, 3, stride=stride, padding=1)
    x = torch.rand(2, 8, 10, 12)
    height, width = conv(x).shape[-2:]
    forward = 2 * 8 * 16 * 3 * 3 * height * width * 2
    assert bench.conv_flops(2, 8, 16, 3, height, width) == forward
    counted = bench.count_flops(lambda: conv(x))
    assert counted["total"] == counted["convolution"] == forward
    # Backward: the weight's gradient costs one forward; the input's another, only when it needs one.
    assert bench.count_flops(lambda: conv(x).sum().backward())["total"] == 2 * forward
    x.requires_grad_(True)
    both = bench.count_flops(lambda: conv(x).sum().backward())
    assert both["total"] == 3 * forward and set(both["by_op"]) == {"aten.convolution", "aten.convolution_backward"}


def test_matrix_products_count_in_the_total_but_not_as_convolutions():
    a, b = torch.rand(4, 5), torch.rand(5, 6)
    counted = bench.count_flops(lambda: a @ b)
    assert counted == {"total": 2 * 4 * 5 * 6, "convolution": 0, "by_op": {"aten.mm": 240}}


def test_peak_reports_the_flops_of_each_kernel_and_their_rate():
    peaks = bench.peak("cpu", matmul_size=32, conv_shape=(1, 4, 8, 8), reps=1, warmup=0)
    assert set(peaks) == {"matmul_bf16", "matmul_fp32", "conv_bf16_channels_last"}
    assert peaks["matmul_bf16"]["gflop"] == peaks["matmul_fp32"]["gflop"] == 2 * 32**3 / 1e9
    assert peaks["conv_bf16_channels_last"]["gflop"] == bench.conv_flops(1, 4, 4, 3, 8, 8) / 1e9
    assert "bf16 32x32 matmul" in peaks["matmul_bf16"]["what"] and "fp32" in peaks["matmul_fp32"]["what"]
    for p in peaks.values():
        assert p["seconds"] > 0 and p["gflop_per_s"] == pytest.approx(p["gflop"] / p["seconds"])


def test_measure_counts_the_step_it_times():
    row = bench.measure(**TINY, steps=1, warmup=0, device="cpu", width_multiplier=0.25)
    step = bench.build_step(**TINY, device="cpu", width_multiplier=0.25)
    again = bench.count_flops(step.step)
    assert (
        row["train_step_gflop"] == again["total"] / 1e9 and row["train_step_conv_gflop"] == again["convolution"] / 1e9
    )
    assert row["train_step_conv_gflop"] > 0
    assert row["train_gflop_per_s"] == pytest.approx(row["train_step_gflop"] / row["train_step_s"])
    assert row["train_images_per_s"] == pytest.approx(1 / row["train_step_s"])
    assert row["onnx_ms_per_image"] is None and row["checkpoint_encoder"] is False  # neither asked for


def test_the_fraction_of_peak_is_the_achieved_rate_over_the_bf16_convolution_peak():
    peaks = {"conv_bf16_channels_last": {"gflop_per_s": 200.0}}
    assert bench.peak_fraction({"train_gflop_per_s": 50.0}, peaks) == 0.25
    assert bench.peak_fraction({"train_gflop_per_s": 50.0}, None) is None
    assert bench.peak_fraction({}, peaks) is None


# The command line, with the measuring subprocesses replaced by canned answers.
PEAKS = {
    "matmul_bf16": {"what": "bf16 8x8 matmul", "gflop": 1e-6, "seconds": 1e-3, "gflop_per_s": 1e-3},
    "matmul_fp32": {"what": "fp32 8x8 matmul", "gflop": 1e-6, "seconds": 2e-3, "gflop_per_s": 5e-4},
    "conv_bf16_channels_last": {"what": "bf16 conv", "gflop": 4.0, "seconds": 0.1, "gflop_per_s": 40.0},
}


def _row(setting):
    return {
        "upsampler": setting["upsampler"],
        "resolution": f"{setting['width']}x{setting['height']}",
        "batch": setting["batch"],
        "precision": setting["precision"],
        "channels_last": setting["channels_last"],
        "device": setting["device"],
        "width_multiplier": setting["width_multiplier"],
        "train_images_per_s": 2.0,
        "train_step_s": 0.5,
        "infer_ms_per_image": 10.0,
        "peak_memory_gb": 1.0,
        "train_step_gflop": 6.0,
        "train_step_conv_gflop": 5.5,
        "train_gflop_per_s": 12.0,
    }


# One setting of the command line: the sub-pixel net at 128x64, bf16, channels_last.
SUBPIXEL_128X64 = [
    "--resolutions",
    "128x64",
    "--upsamplers",
    "subpixel",
    "--precisions",
    "bf16-mixed",
    "--channels-last",
    "on",
]


def _no_peak(out):
    return ["--no-peak", "--out", str(out)]


@pytest.fixture
def canned(monkeypatch):
    calls = []

    def run_one(flag, payload):
        calls.append((flag, payload))
        return (PEAKS, "") if flag == "--peak" else (_row(payload), "")

    monkeypatch.setattr(bench_cli, "_run_one", run_one)
    return calls


def test_the_table_and_json_carry_the_peak_and_each_rows_fraction_of_it(canned, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bench_cli.main([*SUBPIXEL_128X64, "--peak-matmul-size", "8", "--peak-conv-shape", "1x4x8x8"]) == 0
    assert canned[0] == (
        "--peak",
        {"device": canned[0][1]["device"], "matmul_size": 8, "conv_shape": [1, 4, 8, 8], "reps": 5, "warmup": 2},
    )
    assert [flag for flag, _ in canned] == ["--peak", "--one"]
    assert not (tmp_path / "results").exists()  # a smoke run: runs/bench
    record = json.loads((tmp_path / "runs" / "bench" / "bench.json").read_text())
    assert record["peak"] == PEAKS and record["rows"][0]["bf16_conv_peak_fraction"] == pytest.approx(12.0 / 40.0)
    table = (tmp_path / "runs" / "bench" / "bench.md").read_text()
    assert "- bf16 conv: 40.0 GFLOP/s (100.00 ms)" in table
    assert "| train GFLOP (conv / total) | train GFLOP/s | % of bf16 conv peak |" in table
    assert table.rstrip().splitlines()[-1].endswith("| 1.00 | 5.5 / 6.0 | 12.0 | 30.0 |")


def test_without_the_peak_the_fraction_is_a_dash_and_a_failed_peak_fails_the_run(canned, tmp_path, monkeypatch):
    argv = ["--resolutions", "128x64", "--upsamplers", "deconv", "--precisions", "32-true", "--channels-last", "off"]
    assert bench_cli.main([*argv, "--no-peak", "--out", str(tmp_path / "a")]) == 0
    assert [flag for flag, _ in canned] == ["--one"]
    assert (tmp_path / "a" / "bench.md").read_text().rstrip().endswith("| 12.0 | - |")
    monkeypatch.setattr(
        bench_cli, "_run_one", lambda flag, payload: (None, "boom") if flag == "--peak" else (_row(payload), "")
    )
    assert bench_cli.main([*argv, "--out", str(tmp_path / "b")]) == 1
    assert json.loads((tmp_path / "b" / "bench.json").read_text())["peak"] is None


def test_a_malformed_conv_shape_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench_cli.main(["--peak-conv-shape", "4x128x96"])
    assert exit_info.value.code == 2 and "not BxCxHxW" in capsys.readouterr().err


def test_the_internal_one_setting_answer_is_measures_row(capsys, monkeypatch):
    monkeypatch.setattr(bench_cli, "measure", lambda **setting: {"measured": setting})
    setting = {**TINY, "steps": 1, "warmup": 0, "device": "cpu", "width_multiplier": 0.25}
    assert bench_cli.main(["--one", json.dumps(setting)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == {"measured": setting}


# The profile: op classes, the summary's arithmetic, one real profiled step.
@pytest.mark.parametrize(
    "name, callers, expected",
    [
        ("aten::mkldnn_convolution", (), "convolution"),
        ("aten::convolution_backward", (), "convolution"),
        ("aten::cudnn_convolution", (), "convolution"),
        ("ConvolutionBackward0", (), "convolution"),
        ("aten::addmm", (), "matmul"),
        ("aten::mm", (), "matmul"),
        ("aten::add_", (), "elementwise/activation"),
        ("aten::elu_backward", (), "elementwise/activation"),
        ("aten::sigmoid", (), "elementwise/activation"),
        ("aten::avg_pool2d_backward", (), "pooling/SSIM"),
        ("aten::grid_sampler_2d_backward", (), "grid_sample/warp"),
        ("aten::upsample_nearest2d", (), "resize/pixel_shuffle"),
        ("aten::pixel_shuffle", (), "resize/pixel_shuffle"),
        ("aten::copy_", (), "layout copies"),
        ("aten::contiguous", (), "layout copies"),
        ("aten::cat", (), "layout copies"),
        ("aten::_fused_adam_", (), "optimizer"),
        ("aten::_foreach_add_", (), "optimizer"),
        ("Optimizer.step#Adam.step", (), "optimizer"),
        ("aten::empty_strided", (), "other"),
        ("autograd::engine::evaluate_function: MulBackward0", (), "other"),
        ("superdepth/losses/photometric.py(34): ssim", (), "python"),
        ("<built-in method conv2d of type object at 0x7f>", (), "python"),
        # Generic ops take their caller's class; specific ones keep their own.
        ("aten::add", ("superdepth/losses/photometric.py(21): _local_mean", "x.py(1): f"), "pooling/SSIM"),
        ("aten::reflection_pad2d", ("superdepth/losses/photometric.py(34): ssim",), "pooling/SSIM"),
        ("aten::mul", ("superdepth/geometry/warp.py(52): stereo_warp",), "grid_sample/warp"),
        ("aten::copy_", ("torch/optim/adam.py(214): step",), "optimizer"),
        ("aten::mkldnn_convolution", ("superdepth/losses/photometric.py(34): ssim",), "convolution"),
        ("aten::add", ("superdepth/losses/photometric.py(63): photometric_error",), "elementwise/activation"),
    ],
)
def test_op_classes(name, callers, expected):
    assert profiling.op_class(name, callers) == expected
    assert expected in profiling.OP_CLASSES


def test_the_summary_sums_per_step_and_shares_add_up():
    def record(name, cls, phase, us, alloc=0, elements=0):
        return dict(
            name=name,
            op_class=cls,
            phase=phase,
            self_us=us,
            cpu_self_us=us,
            allocated_bytes=alloc,
            input_elements=elements,
        )

    records = [
        record("aten::mkldnn_convolution", "convolution", "forward", 3000, alloc=2**21, elements=10**6),
        record("aten::convolution_backward", "convolution", "backward", 5000),
        record("aten::add", "elementwise/activation", "forward", 1000),
        record("aten::_fused_adam_", "optimizer", "optimizer", 1000),
    ]
    summary = profiling.summarize(records, steps=2, top=2)
    assert summary["total_ms_per_step"] == 5.0
    conv = summary["by_class"]["convolution"]
    assert (conv["forward_ms"], conv["backward_ms"], conv["total_ms"], conv["share"]) == (1.5, 2.5, 4.0, 0.8)
    assert conv["allocated_mb"] == 1.0 and conv["input_m_elements"] == 0.5
    assert summary["by_phase"]["optimizer"] == {"ms": 0.5, "share": 0.1}
    assert [row["name"] for row in summary["top"]] == ["aten::convolution_backward", "aten::mkldnn_convolution"]
    assert "matmul" not in summary["by_class"]
    table = profiling.summary_markdown(summary, "test")
    assert "| convolution | 1.50 | 2.50 | 0.00 | 0.00 | 4.00 | 80.0 % | 1.0 | 0.50 |" in table


def test_a_profiled_step_splits_forward_backward_and_optimizer(tmp_path):
    assert (
        bench_cli.main(
            [
                "profile",
                "--resolution",
                "64x64",
                "--precision",
                "32-true",
                "--batch",
                "1",
                "--steps",
                "1",
                "--warmup",
                "0",
            ]
            + ["--width-multiplier", "0.25", "--out", str(tmp_path)]
        )
        == 0
    )
    summary = json.loads((tmp_path / "profile.json").read_text())
    conv = summary["by_class"]["convolution"]
    assert conv["forward_ms"] > 0 and conv["backward_ms"] > 0 and conv["optimizer_ms"] == 0
    assert summary["by_class"]["optimizer"]["optimizer_ms"] > 0
    assert summary["by_class"]["pooling/SSIM"]["forward_ms"] > 0  # by the callers: with_stack is on by default
    assert summary["by_class"]["grid_sample/warp"]["backward_ms"] > 0
    assert sum(row["total_ms"] for row in summary["by_class"].values()) == pytest.approx(summary["total_ms_per_step"])
    assert conv["input_m_elements"] > 0 and summary["setting"]["channels_last"] is True  # the default: on
    assert (tmp_path / "profile.md").read_text().startswith("## Profile: subpixel 64x64 batch 1 32-true")
    # What the step keeps for its backward pass, by part of DispNet and the loss.
    saved = summary["saved_for_backward_mb"]
    assert {"encoder", "decoder_convs", "disp_branches", "loss", "parameters"} <= set(saved)
    assert all(mb > 0 for mb in saved.values())
    assert "### Kept for the backward pass" in (tmp_path / "profile.md").read_text()


def test_the_makefile_targets_run_the_sub_commands():
    for target, command in (
        ("time-to-accuracy", "superdepth.bench time-to-accuracy"),
        ("bench-profile", "superdepth.bench profile"),
    ):
        printed = subprocess.run(
            ["make", "-n", "-C", str(REPO_ROOT), target, "ARGS=--x 1"], capture_output=True, text=True, check=True
        ).stdout
        assert any(command in line and line.rstrip().endswith("--x 1") for line in printed.splitlines()), printed


def test_a_compiled_setting_without_a_compiler_is_refused_not_timed_eager(monkeypatch):
    from superdepth.bench import build_step

    monkeypatch.setenv("CXX", "no-such-compiler-xyz")
    with pytest.raises(RuntimeError, match="--compile on: no C\\+\\+ compiler.*no-such-compiler-xyz"):
        build_step("subpixel", 64, 32, 1, "bf16-mixed", True, "cpu", width_multiplier=0.25, compile=True)


# Memory and deployment columns: encoder checkpointing, the ONNX latency.
def test_a_setting_with_encoder_checkpointing_and_onnx_reports_both():
    row = bench.measure(
        **TINY, steps=1, warmup=0, device="cpu", width_multiplier=0.25, checkpoint_encoder=True, onnx=True
    )
    assert row["checkpoint_encoder"] is True and row["onnx_ms_per_image"] > 0
    # The step counted is the checkpointed one: recomputing the encoder adds its forward FLOPs to the step's.
    plain = bench.count_flops(bench.build_step(**TINY, device="cpu", width_multiplier=0.25).step)
    assert row["train_step_conv_gflop"] > plain["convolution"] / 1e9


def test_the_onnx_graph_timed_is_checked_against_the_network(monkeypatch):
    step = bench.build_step(**TINY, device="cpu", width_multiplier=0.25)
    step.net.eval()
    assert bench.onnx_latency(step.net, step.images, steps=1, warmup=0) > 0
    import onnxruntime

    class WrongSession:  # a graph that answers something else than the network
        def __init__(self, *args, **kwargs):
            pass

        def run(self, outputs, feed):
            return [feed["image"][:, :1] * 0 + 0.5]

    monkeypatch.setattr(onnxruntime, "InferenceSession", WrongSession)
    with pytest.raises(RuntimeError, match="bench ONNX graph"):
        bench.onnx_latency(step.net, step.images, steps=1, warmup=0)


def test_a_setting_with_branch_checkpointing_counts_the_replayed_branches():
    row = bench.measure(
        **TINY, steps=1, warmup=0, device="cpu", width_multiplier=0.25, checkpoint_disparity_branches=True
    )
    assert row["checkpoint_disparity_branches"] is True
    plain = bench.count_flops(bench.build_step(**TINY, device="cpu", width_multiplier=0.25).step)
    assert row["train_step_conv_gflop"] > plain["convolution"] / 1e9
    assert "branch checkpointing" in bench.markdown([row], "test machine")


def test_the_command_line_crosses_encoder_checkpointing_and_passes_onnx(canned, tmp_path):
    assert bench_cli.main([*SUBPIXEL_128X64, "--checkpoint-encoder", "off", "on", "--onnx", *_no_peak(tmp_path)]) == 0
    settings = [payload for flag, payload in canned if flag == "--one"]
    assert [s["checkpoint_encoder"] for s in settings] == [False, True] and all(s["onnx"] for s in settings)
    assert "| onnxruntime ms/img |" in (tmp_path / "bench.md").read_text()


def _touched_mapping(mib: int) -> mmap.mmap:
    """``mib`` MiB of fresh anonymous memory, every page written: resident memory the process did not have
    before, whatever its allocator keeps (a tensor of this size may reuse freed heap pages that are resident
    already, and then raises no high-water mark)."""
    mapping = mmap.mmap(-1, mib * 2**20)
    for offset in range(0, len(mapping), mmap.PAGESIZE):
        mapping[offset] = 1
    return mapping


def test_the_peak_memory_window_forgets_what_came_before_it():
    # Freed heap memory that glibc keeps resident, as it does after any training in this process (host_malloc
    # keeps up to 2 GiB): the allocation below must not depend on it (it made this test fail in CI with tensors).
    assert host_malloc.tune_glibc_malloc()
    warm = [torch.ones(2**22) for _ in range(24)]  # 24 x 16 MiB, below the 32 MiB mmap threshold: heap
    del warm
    big = _touched_mapping(512)
    big.close()  # unmapped: gone from the resident set at once
    before = bench.peak_memory_gb("cpu")
    assert bench.reset_peak_memory("cpu")
    window = bench.peak_memory_gb("cpu")
    assert window < before - 0.4  # the freed 512 MiB was in the old window only
    kept = _touched_mapping(256)  # inside the new window
    assert bench.peak_memory_gb("cpu") > window + 0.2
    kept.close()


def test_the_loss_recomputation_is_a_setting_of_the_step_and_of_the_command_line(canned, tmp_path):
    assert bench.build_step(**TINY, device="cpu", recompute_photometric=True).loss_fn.recompute_photometric
    assert not bench.build_step(**TINY, device="cpu").loss_fn.recompute_photometric
    assert bench_cli.main([*SUBPIXEL_128X64, "--recompute-photometric", "off", "on", *_no_peak(tmp_path)]) == 0
    settings = [payload for flag, payload in canned if flag == "--one"]
    assert [s["recompute_photometric"] for s in settings] == [False, True]
    assert all(s["host_malloc"] for s in settings)  # by default as training sets glibc's malloc
