"""What a training step keeps for its backward pass, per part of the network and the loss.

A training step's activation memory is what autograd saves between the forward and the backward pass. This counts
it where it is made: one forward + loss (no backward) under ``torch.autograd.graph.saved_tensors_hooks``, each
distinct storage counted once, in the part that saved it first. So a user choosing between the memory options
(``model.depth_net.checkpoint_encoder``, ``model.stereo_loss.recompute_photometric``) sees how much each part can
give back before paying for its recomputation. Under activation checkpointing (non-reentrant) the checkpointed
region's saves go to the checkpoint's own hooks and are dropped; what the checkpoint keeps (its inputs) is counted
in the part that called it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

import torch
from torch import nn

__all__ = ["BETWEEN_PARTS", "INPUTS", "LOSS", "PARAMETERS", "saved_bytes_by_part"]

# The parts that are not a child of the network.
LOSS = "loss"
INPUTS = "inputs"  # the step's input tensors themselves, saved by the first ops that read them
PARAMETERS = "parameters"  # the weights (not activations: they stay whether or not a backward follows)
BETWEEN_PARTS = "network, between its parts"  # the network's own ops outside its children (e.g. cat, ELU)


def _storage_key(tensor: torch.Tensor) -> tuple[int, int]:
    storage = tensor.untyped_storage()
    return storage.data_ptr(), storage.nbytes()


def saved_bytes_by_part(
    net: nn.Module,
    loss_fn: Callable[..., Any],
    inputs: tuple[torch.Tensor, ...],
    loss_inputs: tuple[torch.Tensor, ...] = (),
    autocast: contextlib.AbstractContextManager | None = None,
) -> dict[str, int]:
    """Bytes autograd saves for the backward pass in ``loss_fn(net(*inputs), *loss_inputs)``, by part.

    The parts are the names of ``net``'s direct children (the child running when a storage was first saved, with
    its own submodules), :data:`BETWEEN_PARTS` for ``net``'s own ops outside its children, :data:`LOSS` for
    ``loss_fn``, :data:`INPUTS` for the storages of ``inputs`` and ``loss_inputs``, and :data:`PARAMETERS` for
    ``net``'s parameters and buffers. Each storage counts once, with its whole size (a view saves its base).
    Sorted by bytes, largest first. ``autocast``: the step's autocast context (none: float32).

    The forward pass runs once with gradients on; nothing is back-propagated and the graph is freed on return.
    """
    inputs_keys = {_storage_key(t) for t in (*inputs, *loss_inputs)}
    weight_keys = {_storage_key(t) for t in (*net.parameters(), *net.buffers())}
    first_saver: dict[tuple[int, int], str] = {}
    running: list[str] = []  # the direct children of `net` whose forward is running, innermost last

    def pack(tensor: torch.Tensor) -> torch.Tensor:
        key = _storage_key(tensor)
        if key not in first_saver:
            if key in inputs_keys:
                first_saver[key] = INPUTS
            elif key in weight_keys:
                first_saver[key] = PARAMETERS
            else:
                first_saver[key] = running[-1] if running else BETWEEN_PARTS
        return tensor

    def enter(name: str) -> Callable[..., None]:
        def hook(module: nn.Module, args: Any) -> None:
            running.append(name)

        return hook

    def leave(module: nn.Module, args: Any, output: Any) -> None:
        running.pop()

    handles = []
    for name, child in net.named_children():
        # Every module under the child, so that a container's members (ModuleList) mark their part too.
        for module in child.modules():
            handles.append(module.register_forward_pre_hook(enter(name)))
            handles.append(module.register_forward_hook(leave))
    try:
        with torch.enable_grad(), torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            with autocast if autocast is not None else contextlib.nullcontext():
                outputs = net(*inputs)
                running.append(LOSS)
                loss = loss_fn(outputs, *loss_inputs)
                running.pop()
    finally:
        for handle in handles:
            handle.remove()
    del loss, outputs
    by_part: dict[str, int] = {}
    for (_, nbytes), part in first_saver.items():
        by_part[part] = by_part.get(part, 0) + nbytes
    return dict(sorted(by_part.items(), key=lambda item: -item[1]))
