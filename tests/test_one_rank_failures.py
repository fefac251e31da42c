"""A failure on one of several processes must stop them all, not leave them waiting on each other.

Measured before the fix (2 gloo processes on the CPU, a NaN loss on rank 1 at step 1): no output and no exit
after minutes, rank 0 in the gradient all-reduce, rank 1 in the barrier of the exception-time checkpoint save.
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import pytest
import torch
from lightning.pytorch.utilities.exceptions import SIGTERMException

from superdepth.callbacks import LastCheckpoint
from superdepth.losses.objectives import StereoLoss
from superdepth.networks.dispnet import DispNet
from superdepth.system import NonFiniteLossError, SuperDepthModule


class _Trainer(SimpleNamespace):
    def save_checkpoint(self, path, weights_only=False):
        self.saved.append(path)


@pytest.mark.parametrize(
    "world_size, exception, saves",
    [
        (1, RuntimeError("out of memory"), True),  # one process: whatever ended the run, last.ckpt holds it
        (2, RuntimeError("out of memory"), False),  # one rank's own error: a collective save would wait for ever
        (2, SIGTERMException(), True),  # Lightning raises a SIGTERM on every rank together
    ],
)
def test_an_exception_rewrites_last_ckpt_only_where_every_process_takes_part(tmp_path, world_size, exception, saves):
    callback = LastCheckpoint(tmp_path)
    trainer = _Trainer(world_size=world_size, global_step=5, saved=[])
    callback.on_exception(trainer, None, exception)
    assert trainer.saved == ([tmp_path / "last.ckpt"] if saves else [])


def test_a_non_finite_loss_on_another_process_stops_this_one_too():
    module = SuperDepthModule(
        depth_net=DispNet(num_scales=1, width_multiplier=0.125),
        stereo_loss=StereoLoss(),
        optimizer=functools.partial(torch.optim.Adam, lr=1e-4),
    )
    decisions = []

    def reduce_boolean_decision(decision, all=True):
        decisions.append((decision, all))
        return False  # another rank's loss was NaN

    strategy = SimpleNamespace(reduce_boolean_decision=reduce_boolean_decision)
    module._trainer = SimpleNamespace(world_size=2, strategy=strategy, global_step=3, current_epoch=0)
    generator = torch.Generator().manual_seed(0)
    batch = {
        "image": torch.rand(1, 3, 32, 64, generator=generator),
        "stereo": torch.rand(1, 3, 32, 64, generator=generator),
        "K": torch.tensor([[[40.0, 0, 32], [0, 40, 16], [0, 0, 1]]]),
        "baseline": torch.tensor([0.5]),
    }
    with pytest.raises(NonFiniteLossError, match="on another process"):
        module.training_step(batch, 0)
    assert decisions == [(True, True)]  # this rank's own loss was finite, and all ranks had to agree
