"""Where a training step's time goes: ``python -m superdepth.bench profile [--resolution 512x192 ...]``.

Runs ``torch.profiler`` (``record_shapes``, ``profile_memory``, ``with_stack``) on a few training steps of one
benchmark setting (the step of :func:`superdepth.bench.build_step`, so the same network, loss and optimiser as
``make bench``) and writes ``profile.md`` and ``profile.json`` into the output folder (``runs/bench`` unless
``--out``): the time per op class (:func:`op_class`) split into forward, backward and optimiser, the bytes the
ops allocated and the elements they read, and the top ops. On CUDA the times are the kernels' device time
(each kernel counted once, on the op that launched it); on the CPU the ops' own (self) time.

The times are under the profiler, whose Python tracing slows the step's Python part; the unprofiled step time
is ``make bench``'s.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from superdepth.bench import build_step

__all__ = ["OP_CLASSES", "PHASES", "main", "op_class", "profile_step", "summarize", "summary_markdown"]

OP_CLASSES = (
    "convolution",
    "matmul",
    "elementwise/activation",
    "pooling/SSIM",
    "grid_sample/warp",
    "resize/pixel_shuffle",
    "layout copies",
    "optimizer",
    "python",
    "other",
)
PHASES = ("forward", "backward", "optimizer", "other")

# By op name (lower case, without "aten::", the in-place "_" and "_backward"; autograd nodes "MulBackward0" as
# "mul"), first match wins.
_BY_NAME = (
    ("optimizer", re.compile(r"adam|sgd|_foreach_|^optimizer\.|zero_grad")),
    ("convolution", re.compile(r"conv")),
    ("matmul", re.compile(r"^(mm|addmm|bmm|baddbmm|addbmm|matmul|linear|addmv|mv|dot|_scaled_mm)$|gemm")),
    ("grid_sample/warp", re.compile(r"grid_?sample|affine_?grid")),
    ("pooling/SSIM", re.compile(r"pool")),
    ("resize/pixel_shuffle", re.compile(r"upsample|interpolate|pixel_?(un)?shuffle")),
    (
        "layout copies",
        re.compile(
            r"^(copy|_copy_from|_copy_from_and_resize|contiguous|clone|to|_to_copy|cat|stack|pad|constant_pad_nd"
            r"|reflection_?pad\dd|replication_?pad\dd|flip|roll|index|index_select|gather|scatter|repeat|slice"
            r"|select|narrow|unfold|permute|transpose|t|expand|view|reshape|as_strided|unsqueeze|squeeze|alias"
            r"|detach|unbind|split|chunk|_reshape_alias|_unsafe_view|split_with_sizes)$"
        ),
    ),
    (
        "elementwise/activation",
        re.compile(
            r"^(add|sub|rsub|mul|div|neg|abs|sgn|sign|exp|exp2|expm1|log|log1p|log2|pow|sqrt|rsqrt|reciprocal"
            r"|square|elu|relu|leaky_relu|sigmoid|tanh|softplus|threshold|gelu|silu|hardtanh|clamp|clamp_min"
            r"|clamp_max|clip|where|lerp|addcmul|addcdiv|mean|sum|prod|min|max|amax|amin|minimum|maximum|norm"
            r"|linalg_vector_norm|var|std|fill|zero|zeros|ones|zeros_like|ones_like|full|full_like|lt|gt|le|ge"
            r"|eq|ne|logical_and|logical_or|logical_not|isfinite|isnan|nan_to_num|masked_fill|erf|sin|cos|floor"
            r"|ceil|round|trunc|frac|remainder|fmod|softmax|_softmax|log_softmax|any|all|cumsum|arange"
            r"|scalar_tensor)$"
        ),
    ),
)
# Generic ops (elementwise, layout, unknown) take the class of the code that called them: SSIM's box means
# are shifted slices added up, and the warp builds its sampling grid from elementwise ops.
_BY_CALLER = (
    ("pooling/SSIM", re.compile(r"photometric\.py\(\d+\): (ssim|_local_mean|_box_mean_forward|_box_mean_backward)$")),
    ("grid_sample/warp", re.compile(r"warp\.py\(\d+\): ")),
    ("optimizer", re.compile(r"torch/optim/|^Optimizer\.")),
)
_GENERIC = ("elementwise/activation", "layout copies", "other")
_PYTHON_FRAME = re.compile(r"^(<built-in .*>|.*\.py\(\d+\): .*|<frozen .*>.*|nn\.Module: .*|<stdin>.*)$")
_AUTOGRAD_NODE = re.compile(r"^([a-z0-9_]+?)backward\d*$")


def _base_name(name: str) -> str:
    base = name.lower().removeprefix("aten::").removeprefix("torch::autograd::")
    node = _AUTOGRAD_NODE.match(base)
    if node:
        base = node.group(1)
    return base.rstrip("_").removesuffix("_backward")


def op_class(name: str, callers: Sequence[str] = ()) -> str:
    """The class of profiler event ``name`` (one of :data:`OP_CLASSES`), by its name, or for generic ops
    (elementwise, layout, unknown) by ``callers``, the names of the events around it (its Python frames,
    innermost first): ``aten::add`` inside ``photometric.py(34): ssim`` is SSIM's. Python frames themselves
    (``file.py(line): function``, ``<built-in ...>``, ``nn.Module: ...``) are ``"python"``; the autograd
    engine's bookkeeping and the benchmark's own markers are ``"other"``."""
    if _PYTHON_FRAME.match(name):
        return "python"
    if name.startswith(("autograd::engine::", "bench::", "ProfilerStep")):
        return "other"
    base = _base_name(name)
    found = next((cls for cls, pattern in _BY_NAME if pattern.search(base)), "other")
    if found in _GENERIC:
        for caller in callers:
            by_caller = next((cls for cls, pattern in _BY_CALLER if pattern.search(caller)), None)
            if by_caller is not None:
                return by_caller
    return found


def _phase(names: Iterable[str]) -> str:
    """forward / backward / optimizer / other from the names of an event and its ancestors (innermost first)."""
    for name in names:
        if name.startswith("autograd::engine::evaluate_function") or name == "bench::backward":
            return "backward"
        if name == "bench::optimizer" or name.startswith("Optimizer."):
            return "optimizer"
        if name == "bench::forward":
            return "forward"
    return "other"


def _elements(shapes: Any) -> int:
    """Elements of the tensors in a ``record_shapes`` input list (scalars are ``[]``, tensor lists nested)."""
    total = 0
    for shape in shapes or ():
        if isinstance(shape, (list, tuple)) and shape and all(isinstance(v, int) for v in shape):
            total += math.prod(shape)
        elif isinstance(shape, (list, tuple)) and shape:
            total += _elements(shape)
    return total


def records_from_events(events: Sequence[Any], device: str) -> list[dict[str, Any]]:
    """One record per host-side profiler event that starts within a ``bench::step`` marker: ``name``, ``op_class``,
    ``phase``, ``self_us`` (on CUDA the device time of the kernels it launched itself, else its own CPU time),
    ``cpu_self_us``; for the outermost aten op of a call only (nested ops would count twice)
    ``allocated_bytes`` (what the call allocated less what it freed, 0 when negative) and ``input_elements``."""
    ancestors: dict[int, list[Any]] = {}

    def chain(event: Any) -> list[Any]:
        key = id(event)
        if key not in ancestors:
            parent = event.cpu_parent
            ancestors[key] = [] if parent is None else [parent, *chain(parent)]
        return ancestors[key]

    # Host-side events only (a kernel's device time is its launching op's self_device_time_total), those that
    # start within a step: by time, not by parent, because on CUDA the autograd engine runs the backward ops
    # on a thread of its own, outside the step's marker.
    host = [e for e in events if str(getattr(e, "device_type", "CPU")).endswith("CPU")]
    steps = [(e.time_range.start, e.time_range.end) for e in host if e.name == "bench::step"]
    inside = [
        (e, chain(e))
        for e in host
        if e.name != "bench::step" and any(start <= e.time_range.start <= end for start, end in steps)
    ]
    # A backward op takes the callers of the forward op that made its autograd node (same sequence number).
    forward_callers: dict[int, list[str]] = {}
    for event, up in inside:
        sequence = getattr(event, "sequence_nr", -1)
        if sequence >= 0 and not event.name.startswith("autograd::") and _phase(a.name for a in up) == "forward":
            forward_callers.setdefault(sequence, [a.name for a in up])
    records = []
    for event, up in inside:
        names = [a.name for a in up]
        callers = list(names)
        node = next((a for a in [event, *up] if a.name.startswith("autograd::engine::evaluate_function")), None)
        if node is not None:
            callers += forward_callers.get(getattr(node, "sequence_nr", -1), [])
        outermost_aten = event.name.startswith("aten::") and not any(n.startswith("aten::") for n in names)
        # With its children: the outputs are allocated by a nested aten::empty, which has no class of its own.
        memory = event.device_memory_usage if device == "cuda" else event.cpu_memory_usage
        cpu_us = float(event.self_cpu_time_total)
        records.append(
            {
                "name": event.name,
                "op_class": op_class(event.name, callers),
                "phase": _phase([event.name, *names]),
                "self_us": float(event.self_device_time_total) if device == "cuda" else cpu_us,
                "cpu_self_us": cpu_us,
                "allocated_bytes": max(int(memory or 0), 0) if outermost_aten else 0,
                "input_elements": _elements(getattr(event, "input_shapes", None)) if outermost_aten else 0,
            }
        )
    return records


def summarize(records: Sequence[Mapping[str, Any]], steps: int, top: int = 20) -> dict[str, Any]:
    """Per-step totals of ``records`` (:func:`records_from_events`): ``by_class`` (ms per phase, total, share,
    MB allocated, M input elements), ``by_phase`` (ms, share), ``top`` (the ``top`` ops by own time)."""
    steps = max(int(steps), 1)
    total_us = sum(r["self_us"] for r in records) or 1.0
    by_class: dict[str, dict[str, float]] = {}
    for cls in OP_CLASSES:
        rows = [r for r in records if r["op_class"] == cls]
        if not rows:
            continue
        us = sum(r["self_us"] for r in rows)
        by_class[cls] = {
            **{
                f"{phase}_ms": sum(r["self_us"] for r in rows if r["phase"] == phase) / 1000 / steps for phase in PHASES
            },
            "total_ms": us / 1000 / steps,
            "share": us / total_us,
            "allocated_mb": sum(r["allocated_bytes"] for r in rows) / 2**20 / steps,
            "input_m_elements": sum(r["input_elements"] for r in rows) / 1e6 / steps,
        }
    by_phase = {}
    for phase in PHASES:
        us = sum(r["self_us"] for r in records if r["phase"] == phase)
        by_phase[phase] = {"ms": us / 1000 / steps, "share": us / total_us}
    by_name: dict[str, dict[str, Any]] = defaultdict(lambda: {"calls": 0, "self_us": 0.0, "allocated_bytes": 0})
    for r in records:
        entry = by_name[r["name"]]
        entry["calls"] += 1
        entry["self_us"] += r["self_us"]
        entry["allocated_bytes"] += r["allocated_bytes"]
        entry.setdefault("classes", set()).add(r["op_class"])
    ranked = sorted(by_name.items(), key=lambda item: -item[1]["self_us"])[:top]
    top_ops = [
        {
            "name": name,
            "op_class": "+".join(sorted(entry["classes"])),
            "calls_per_step": entry["calls"] / steps,
            "ms_per_step": entry["self_us"] / 1000 / steps,
            "share": entry["self_us"] / total_us,
            "allocated_mb_per_step": entry["allocated_bytes"] / 2**20 / steps,
        }
        for name, entry in ranked
    ]
    return {
        "steps": steps,
        "total_ms_per_step": total_us / 1000 / steps,
        "by_class": by_class,
        "by_phase": by_phase,
        "top": top_ops,
    }


def summary_markdown(summary: Mapping[str, Any], title: str) -> str:
    """The summary of :func:`summarize` (with ``setting``, ``device``, ``time_kind``, ``step_ms`` added) as
    markdown tables."""
    kind = summary.get("time_kind", "self time")
    lines = [
        f"## Profile: {title}",
        "",
        f"{summary['steps']} profiled step(s) after warm-up on {summary.get('device', '?')}; ms per step of {kind}, "
        f"summed over the ops ({summary['total_ms_per_step']:.1f} ms per step; the profiled step took "
        f"{summary.get('step_ms', float('nan')):.1f} ms of wall time under the profiler).",
        "",
        "### By op class",
        "",
        "| class | forward (ms) | backward (ms) | optimizer (ms) | other (ms) | total (ms) | share | allocated (MB) "
        "| inputs (M elements) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for cls, row in sorted(summary["by_class"].items(), key=lambda item: -item[1]["total_ms"]):
        lines.append(
            f"| {cls} | {row['forward_ms']:.2f} | {row['backward_ms']:.2f} | {row['optimizer_ms']:.2f} "
            f"| {row['other_ms']:.2f} | {row['total_ms']:.2f} | {100 * row['share']:.1f} % | {row['allocated_mb']:.1f} "
            f"| {row['input_m_elements']:.2f} |"
        )
    lines += ["", "### By phase", "", "| phase | ms | share |", "|---|---:|---:|"]
    for phase, row in summary["by_phase"].items():
        lines.append(f"| {phase} | {row['ms']:.2f} | {100 * row['share']:.1f} % |")
    lines += [
        "",
        f"### Top {len(summary['top'])} ops by {kind}",
        "",
        "| op | class | calls | ms | share | allocated (MB) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for row in summary["top"]:
        lines.append(
            f"| `{row['name']}` | {row['op_class']} | {row['calls_per_step']:g} | {row['ms_per_step']:.2f} "
            f"| {100 * row['share']:.1f} % | {row['allocated_mb_per_step']:.1f} |"
        )
    saved = summary.get("saved_for_backward_mb")
    if saved:
        activations = sum(mb for part, mb in saved.items() if part != "parameters")
        lines += [
            "",
            "### Kept for the backward pass",
            "",
            f"{activations:.1f} MiB of activations (one forward + loss; each storage once, in the part that saved it "
            "first; parameters apart):",
            "",
            "| part | MiB | share of the activations |",
            "|---|---:|---:|",
        ]
        for part, mb in saved.items():
            share = "" if part == "parameters" else f"{100 * mb / max(activations, 1e-12):.1f} %"
            lines.append(f"| {part} | {mb:.1f} | {share} |")
    lines += [
        "",
        "Classes: by op name, and elementwise / layout ops by the code that called them (SSIM's box means, the "
        "warp's grid; backward ops by their forward op's caller). Allocated: the bytes the ops allocated "
        "(profile_memory; about the bytes their new outputs wrote, in-place ops count 0). Inputs: the elements "
        "of the tensors each op was called with (record_shapes; outermost aten op of a call only), which it read "
        "at least once. Python: the interpreter's own time in the traced frames.",
    ]
    return "\n".join(lines) + "\n"


def profile_step(
    upsampler: str,
    width: int,
    height: int,
    batch: int,
    precision: str,
    channels_last: bool,
    device: str,
    steps: int = 3,
    warmup: int = 1,
    top: int = 20,
    with_stack: bool = True,
    width_multiplier: float = 1.0,
    trace: str | Path | None = None,
    checkpoint_encoder: bool = False,
    recompute_photometric: bool = False,
    checkpoint_disparity_branches: bool = False,
) -> dict[str, Any]:
    """Profile ``steps`` training steps of one setting after ``warmup``; the :func:`summarize` summary with the
    setting, the device, the profiled wall time per step (``step_ms``) and the bytes the step keeps for its
    backward pass per part (``saved_for_backward_mb``, :func:`superdepth.saved_activations.saved_bytes_by_part`).
    ``trace``: a Chrome trace file."""
    # torch costs ~1.2 s at start-up; `bench profile --help` and argument errors need none of it
    import torch
    from torch.profiler import ProfilerActivity, record_function  # part of torch: same reason

    from superdepth.saved_activations import saved_bytes_by_part  # imports torch: same reason

    step = build_step(
        upsampler,
        width,
        height,
        batch,
        precision,
        channels_last,
        device,
        width_multiplier,
        checkpoint_encoder=checkpoint_encoder,
        recompute_photometric=recompute_photometric,
        checkpoint_disparity_branches=checkpoint_disparity_branches,
    )
    step.net.train()
    for _ in range(warmup):
        step.step()
    if device == "cuda":
        torch.cuda.synchronize()
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if device == "cuda" else [])
    # The profiler's own warm-up step: its first traced step pays the tracer's start-up, and is not recorded.
    schedule = torch.profiler.schedule(wait=0, warmup=1, active=steps, repeat=1)
    with torch.profiler.profile(
        activities=activities, schedule=schedule, record_shapes=True, profile_memory=True, with_stack=with_stack
    ) as profiler:
        for _ in range(steps + 1):
            with record_function("bench::step"):
                step.step(annotate=True)
                if device == "cuda":
                    torch.cuda.synchronize()  # inside the marker: its duration covers the device's work
            profiler.step()
    events = profiler.events()
    if trace is not None:
        profiler.export_chrome_trace(str(trace))
    summary = summarize(records_from_events(events, device), steps, top)
    saved = saved_bytes_by_part(step.net, step.loss_fn, (step.images,), (step.images, step.source), step.autocast)
    step_us = [e.cpu_time_total for e in events if e.name == "bench::step"]
    summary.update(
        setting={
            "upsampler": upsampler,
            "resolution": f"{width}x{height}",
            "batch": batch,
            "precision": precision,
            "channels_last": channels_last,
            "width_multiplier": width_multiplier,
            "checkpoint_encoder": checkpoint_encoder,
            "recompute_photometric": recompute_photometric,
            "checkpoint_disparity_branches": checkpoint_disparity_branches,
        },
        saved_for_backward_mb={part: nbytes / 2**20 for part, nbytes in saved.items()},
        device=device,
        time_kind="CUDA kernel time" if device == "cuda" else "CPU self time",
        step_ms=sum(step_us) / 1000 / max(len(step_us), 1),
        with_stack=with_stack,
    )
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="superdepth-bench profile",
        description="torch.profiler on a few training steps of one benchmark setting: time per op class, forward vs "
        "backward, bytes allocated, top ops -> <out>/profile.{md,json}.",
    )
    parser.add_argument("--resolution", default="512x192", help="WIDTHxHEIGHT (default 512x192)")
    parser.add_argument("--upsampler", default="subpixel", choices=("resize_conv", "deconv", "subpixel", "bilinear"))
    parser.add_argument("--precision", default="bf16-mixed", choices=["32-true", "bf16-mixed"])
    parser.add_argument("--channels-last", default="on", choices=["off", "on"])
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument(
        "--checkpoint-encoder", default="off", choices=["off", "on"], help="the encoder's activation checkpointing"
    )
    parser.add_argument(
        "--checkpoint-disparity-branches",
        default="off",
        choices=["off", "on"],
        help="the disparity branches' activation checkpointing",
    )
    parser.add_argument(
        "--recompute-photometric", default="off", choices=["off", "on"], help="the loss's recomputation"
    )
    parser.add_argument("--steps", type=int, default=3, help="profiled steps (default 3)")
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--top", type=int, default=20, help="rows of the top-ops table (default 20)")
    parser.add_argument("--width-multiplier", type=float, default=1.0, help="DispNet's channel scale (1: the paper's)")
    parser.add_argument("--no-stack", action="store_true", help="no Python tracing: faster, classes by op name only")
    parser.add_argument("--trace", action="store_true", help="also write <out>/profile_trace.json (chrome://tracing)")
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when available)")
    parser.add_argument("--out", default="runs/bench", help="output folder (default runs/bench)")
    args = parser.parse_args(argv)
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        parser.error(f"--resolution: {args.resolution!r} is not WIDTHxHEIGHT")
    if args.steps < 1 or args.warmup < 0:
        parser.error("--steps must be >= 1 and --warmup >= 0")

    import torch  # after parse_args: --help and argument errors do not wait for torch (~1.2 s)

    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = profile_step(
        args.upsampler,
        width,
        height,
        args.batch,
        args.precision,
        args.channels_last == "on",
        device,
        steps=args.steps,
        warmup=args.warmup,
        top=args.top,
        with_stack=not args.no_stack,
        width_multiplier=args.width_multiplier,
        trace=out / "profile_trace.json" if args.trace else None,
        checkpoint_encoder=args.checkpoint_encoder == "on",
        recompute_photometric=args.recompute_photometric == "on",
        checkpoint_disparity_branches=args.checkpoint_disparity_branches == "on",
    )
    setting = summary["setting"]
    title = (
        f"{setting['upsampler']} {setting['resolution']} batch {setting['batch']} {setting['precision']} "
        f"channels_last {setting['channels_last']}"
        + (f" width x{setting['width_multiplier']:g}" if setting["width_multiplier"] != 1 else "")
        + (" encoder checkpointing" if setting["checkpoint_encoder"] else "")
        + (" branch checkpointing" if setting["checkpoint_disparity_branches"] else "")
        + (" recompute_photometric" if setting["recompute_photometric"] else "")
    )
    table = summary_markdown(summary, title)
    (out / "profile.md").write_text(table)
    (out / "profile.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
