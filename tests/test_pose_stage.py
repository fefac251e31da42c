"""The pose stage learns metric motion: with the true depth and model.freeze_depth, PoseNet alone is trained
through the real SuperDepthModule and Trainer and must recover the true per-frame translation."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import lightning.pytorch as pl
import pytest
import torch
from torch import nn

from superdepth.data.datamodule import KittiDataModule
from superdepth.data.kitti.raw import KittiRawDataset
from superdepth.data.synthetic import ensure_world
from superdepth.losses.objectives import MultiViewLoss, StereoLoss
from superdepth.networks.posenet import PoseNet
from superdepth.system import SuperDepthModule

WIDTH, HEIGHT = 160, 48  # the world's own size: its dense depth needs no resampling
SKY_DEPTH_M = 1000.0

pytestmark = pytest.mark.filterwarnings("ignore:.*does not have many workers.*")


def _key(image: torch.Tensor) -> str:
    return hashlib.sha1(image.detach().float().contiguous().cpu().numpy().tobytes()).hexdigest()


class TrueDisparity(nn.Module):
    """A stand-in depth net: the true disparity (fraction of width) of every image it has a table entry for,
    found by the image's bytes; one pyramid level, at the image size."""

    def __init__(self, table: dict[str, torch.Tensor]) -> None:
        super().__init__()
        self.table = table
        self.enabled = False  # FlipAugmentation reads it

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        return [torch.stack([self.table[_key(frame)] for frame in image])]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    # 3 depth drives (0: train) and 2 long drives: drive 3, in the train split, moves at 0.6-1.5 m per frame.
    return ensure_world(
        tmp_path_factory.mktemp("pose") / "world",
        drives=3,
        frames=4,
        width=WIDTH,
        height=HEIGHT,
        odometry=True,
        odometry_drives=2,
        odometry_frames=40,
        progress=False,
    )


def _disparity_table(world: Path) -> dict[str, torch.Tensor]:
    split = world / "splits" / "synthetic" / "train_files.txt"
    dataset = KittiRawDataset(world / "raw", split, height=HEIGHT, width=WIDTH, gt="dense_png")
    table = {}
    for sample in dataset:
        depth = sample["gt_depth"]
        depth = torch.where(depth > 0, depth, torch.full_like(depth, SKY_DEPTH_M))
        table[_key(sample["image"])] = sample["K"][0, 0] * sample["baseline"] / (depth * WIDTH)
    return table


def _datamodule(world: Path) -> KittiDataModule:
    return KittiDataModule(
        layout="raw",
        root=world / "raw",
        split_dir=world / "splits" / "synthetic",
        train_split="train_files.txt",
        val_split=None,
        test_split=None,
        height=HEIGHT,
        width=WIDTH,
        batch_size=4,
        num_workers=0,
        context_offsets=[-1, 1],
        gt=None,
        augment={"flip_probability": 0.0, "colour": None},
    )


def test_frozen_true_depth_drives_the_pose_net_to_the_true_translation(world):
    torch.manual_seed(0)
    module = SuperDepthModule(
        depth_net=TrueDisparity(_disparity_table(world)),
        stereo_loss=StereoLoss(),
        optimizer=functools.partial(torch.optim.Adam, lr=5e-4, fused=True),
        # 10 steps per epoch (40 triplets, batch 4), 60 epochs: the learning rate falls along a cosine to 5 %.
        # Measured without the Trainer (seeds 0-2): 4-9 % error after 400 steps, about 4 % after 600.
        scheduler=functools.partial(torch.optim.lr_scheduler.CosineAnnealingLR, T_max=60, eta_min=2.5e-5),
        pose_net=PoseNet(num_context=2),
        multiview_loss=MultiViewLoss(alpha=0.05),
        stage="pose",
        freeze_depth=True,
    )
    assert not any(p.requires_grad for p in module.depth_net.parameters())
    trainer = pl.Trainer(
        max_steps=600,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
    )
    trainer.fit(module, datamodule=_datamodule(world))
    assert trainer.global_step == 600

    # Every training triplet of the long drive: the predicted motion to the next frame against the truth.
    module.eval()
    datamodule = _datamodule(world)
    datamodule.setup("fit")
    errors, lengths = [], []
    with torch.no_grad():
        for batch in datamodule.train_dataloader():
            long_drive = torch.tensor(["drive_0004" in d for d in batch["drive"]])
            if not long_drive.any():
                continue
            predicted = module.pose_net(batch["image"], batch["context"]).transforms[long_drive, :, :3, 3]
            true = batch["context_pose"][long_drive, :, :3, 3]
            errors.append((predicted - true).norm(dim=-1).flatten())
            lengths.append(true.norm(dim=-1).flatten())
    error, length = torch.cat(errors).mean().item(), torch.cat(lengths).mean().item()
    assert length > 0.5  # the long drive moves 0.6-1.5 m per frame
    assert error < 0.1 * length, f"mean translation error {error:.3f} m for a mean motion of {length:.3f} m"


def test_freeze_depth_needs_the_pose_stage():
    with pytest.raises(ValueError, match="freeze_depth"):
        SuperDepthModule(
            depth_net=TrueDisparity({}),
            stereo_loss=StereoLoss(),
            optimizer=functools.partial(torch.optim.Adam, lr=1e-4),
            freeze_depth=True,
        )


class SmoothDisparity(nn.Module):
    """A stand-in depth net: a smooth disparity ramp (fraction of width) the size of the image."""

    enabled = False  # FlipAugmentation reads it

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        rows = torch.linspace(0.01, 0.08, image.shape[-2], dtype=image.dtype).view(1, 1, -1, 1)
        return [rows.expand(image.shape[0], 1, image.shape[-2], image.shape[-1])]


def test_pose_branch_runs_in_float32_under_a_bfloat16_autocast():
    # bfloat16 rounds PoseNet's metric translations and the photometric residuals to 8 significant bits: under a
    # bf16-mixed trainer the pose net and Eq. 8 must compute exactly what they compute in float32.
    torch.manual_seed(0)
    module = SuperDepthModule(
        depth_net=SmoothDisparity(),
        stereo_loss=StereoLoss(),
        optimizer=functools.partial(torch.optim.Adam, lr=1e-4),
        pose_net=PoseNet(num_context=2),
        multiview_loss=MultiViewLoss(alpha=0.05),
        stage="pose",
        freeze_depth=True,
    )
    image = torch.rand(2, 3, 64, 128)
    batch = {
        "image": image,
        "stereo": torch.rand_like(image),
        "context": torch.rand(2, 2, 3, 64, 128),
        "K": torch.tensor([[60.0, 0, 64], [0, 60, 32], [0, 0, 1]]).expand(2, 3, 3),
        "baseline": torch.full((2,), 0.5),
    }
    disparity = module(image)[0]
    reference, _ = module._pose_loss(batch, disparity)
    reference.backward()
    reference_grads = [p.grad.clone() for p in module.pose_net.parameters()]
    module.zero_grad()
    with torch.autocast(device_type="cpu", dtype=torch.bfloat16):
        loss, _ = module._pose_loss(batch, disparity)
    assert loss.dtype == torch.float32
    loss.backward()
    torch.testing.assert_close(loss, reference, rtol=1e-6, atol=0)
    for grad, reference_grad in zip((p.grad for p in module.pose_net.parameters()), reference_grads):
        torch.testing.assert_close(grad, reference_grad, rtol=1e-5, atol=1e-9)


class CountingDisparity(SmoothDisparity):
    """SmoothDisparity plus a count of its forward passes, scaled by the image's mean so inputs differ."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        self.calls += 1
        return [super().forward(image)[0] * (1.0 + image.mean(dim=(1, 2, 3)).view(-1, 1, 1, 1))]


def _frozen_module(depth_net: nn.Module, cache_mb: float) -> SuperDepthModule:
    return SuperDepthModule(
        depth_net=depth_net,
        stereo_loss=StereoLoss(),
        optimizer=functools.partial(torch.optim.Adam, lr=1e-4),
        pose_net=PoseNet(num_context=2),
        multiview_loss=MultiViewLoss(alpha=0.05),
        stage="pose",
        freeze_depth=True,
        frozen_disparity_cache_mb=cache_mb,
    )


def _indexed_batch(index: list[int], mirrored: list[bool], seed: int) -> dict[str, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    image = torch.rand(len(index), 3, 32, 64, generator=generator)
    return {
        "image": image,
        "stereo": torch.rand(image.shape, generator=generator),
        "context": torch.rand(len(index), 2, 3, 32, 64, generator=generator),
        "K": torch.tensor([[40.0, 0, 32], [0, 40, 16], [0, 0, 1]]).expand(len(index), 3, 3),
        "baseline": torch.full((len(index),), 0.5),
        "index": torch.tensor(index),
        "mirrored": torch.tensor(mirrored),
    }


def test_frozen_disparity_is_computed_once_per_training_sample_and_reused_exactly():
    torch.manual_seed(0)
    depth_net = CountingDisparity()
    module = _frozen_module(depth_net, cache_mb=1)
    module.train()
    first = _indexed_batch([3, 7], [False, True], seed=0)
    loss, _, (disparity,) = module.objective(first)
    assert depth_net.calls == 1 and len(module.frozen_disparity_cache) == 2
    # The same samples again (other colours, as a new colour draw would give): served from the cache, the
    # disparity and so the loss of the first draw's images exactly.
    again = dict(first, image=first["image"] * 0.9)
    _, _, (cached,) = module.objective(again)
    assert depth_net.calls == 1
    torch.testing.assert_close(cached, disparity, rtol=0, atol=0)
    loss_again, _, _ = module.objective(dict(again, image=first["image"]))
    torch.testing.assert_close(loss_again, loss, rtol=0, atol=0)
    # Another mirror state of a cached index is another sample: only that one is computed (then cached), and
    # the batch is what the net gives for all of it.
    mixed = _indexed_batch([3, 7], [True, True], seed=1)
    _, _, (disparity,) = module.objective(mixed)
    assert depth_net.calls == 2 and len(module.frozen_disparity_cache) == 3
    torch.testing.assert_close(disparity[0], CountingDisparity()(mixed["image"])[0][0], rtol=1e-6, atol=0)
    torch.testing.assert_close(disparity[1], cached[1], rtol=0, atol=0)
    # Validation samples are another dataset's indices: never served from nor added to the cache.
    module.eval()
    module.objective(first)
    assert depth_net.calls == 3 and len(module.frozen_disparity_cache) == 3


def test_frozen_disparity_cache_respects_its_budget_and_can_be_off():
    depth_net = CountingDisparity()
    module = _frozen_module(depth_net, cache_mb=0)
    module.train()
    batch = _indexed_batch([0, 1], [False, False], seed=0)
    module.objective(batch)
    module.objective(batch)
    assert depth_net.calls == 2 and len(module.frozen_disparity_cache) == 0
    # 32x64 float32 disparities are 8 KiB each: a 20 KiB budget holds two, the third is recomputed every time.
    depth_net = CountingDisparity()
    module = _frozen_module(depth_net, cache_mb=20 / 1024)
    module.train()
    module.objective(_indexed_batch([0, 1, 2], [False] * 3, seed=0))
    assert len(module.frozen_disparity_cache) == 2 and module.frozen_disparity_cache.used_bytes == 2 * 8192
    module.objective(_indexed_batch([0, 1, 2], [False] * 3, seed=0))
    assert depth_net.calls == 2
    with pytest.raises(ValueError, match="model.frozen_disparity_cache_mb"):
        _frozen_module(CountingDisparity(), cache_mb=-1)
