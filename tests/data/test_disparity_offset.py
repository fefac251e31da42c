"""A stereo pair whose principal points differ (Middlebury's ``doffs``): depth is ``fx B / ((d + o) W)``.

The network learns the shift it sees between the views, ``x_left - x_right = fx B / Z - doffs``; ground truth
given as disparity converts with ``doffs`` added. Every conversion of a predicted disparity (evaluation, the pose
stage's depth, prediction) has to add it too, or a perfect prediction scores as wrong; and the flip, which makes
the right view the target, has to give that view its own principal point.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from omegaconf import OmegaConf
from PIL import Image

from superdepth.data.datamodule import collate_samples
from superdepth.data.stereo_folder.dataset import StereoFolderDataset
from superdepth.inference import DepthPredictor
from superdepth.losses.objectives import StereoLoss
from superdepth.metrics.depth import DepthMetrics
from superdepth.networks.dispnet import DispNet
from superdepth.system import SuperDepthModule
from superdepth.tables.pose_probe import stereo_depth

WIDTH, HEIGHT = 128, 64
FX, CX, BASELINE, DOFFS = 100.0, 63.0, 0.2, 6.0


def _folder(root: Path) -> Path:
    sequence = root / "rig"
    for view in ("left", "right", "gt"):
        (sequence / view).mkdir(parents=True)
    rng = np.random.default_rng(0)
    for name in ("0", "1"):
        for view in ("left", "right"):
            pixels = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
            Image.fromarray(pixels).save(sequence / view / f"{name}.png")
        # Observed shifts of 2-20 px: depths fx B / (d + doffs) of 0.6-2 m; a few pixels without a measurement.
        disparity = rng.uniform(2.0, 20.0, (HEIGHT, WIDTH)).astype(np.float32)
        disparity[:3, :5] = np.nan
        np.save(sequence / "gt" / f"{name}.npy", disparity)
    calib = {"fx": FX, "fy": FX, "cx": CX, "cy": 31.5, "baseline": BASELINE, "doffs": DOFFS, "gt": "disparity",
             "width": WIDTH, "height": HEIGHT}  # fmt: skip
    (sequence / "calib.yaml").write_text(yaml.safe_dump(calib))
    return root


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return _folder(tmp_path_factory.mktemp("doffs"))


def _dataset(root: Path, **options) -> StereoFolderDataset:
    options = {"height": HEIGHT // 2, "width": WIDTH // 2, "check_rectification": False, **options}
    return StereoFolderDataset(root, ["rig"], **options)


def test_samples_carry_the_offset_and_the_flip_gives_the_right_view_its_principal_point(root):
    plain = _dataset(root)[0]
    assert float(plain["disparity_offset"]) == pytest.approx(DOFFS / WIDTH)
    width = WIDTH // 2
    cx_left = (CX + 0.5) / 2 - 0.5  # pixel centres at integers, as the loaders resize
    cx_right = (CX + DOFFS + 0.5) / 2 - 0.5
    assert float(plain["K"][0, 2]) == pytest.approx(cx_left)
    flipped = _dataset(root, flip_probability=1.0)[0]
    assert bool(flipped["mirrored"]) and int(flipped["camera"]) == 3
    # The target is now the mirrored right view: cx -> W - 1 - cx of the right camera, not of the left one.
    assert float(flipped["K"][0, 2]) == pytest.approx(width - 1 - cx_right)
    assert float(flipped["disparity_offset"]) == pytest.approx(DOFFS / WIDTH)  # the same for the swapped pair


class _Oracle:
    """Stands in for the module: predicts the ground truth's own observed shift (fraction of width)."""

    def __init__(self, disparity: torch.Tensor) -> None:
        self.disparity = disparity

    def predict_disparity(self, image: torch.Tensor) -> torch.Tensor:
        return self.disparity


def test_a_prediction_of_the_true_shift_scores_zero_error(root):
    sample = _dataset(root, gt="folder")[0]
    batch = collate_samples([sample])
    shift = np.nan_to_num(np.load(root / "rig" / "gt" / "0.npy"), nan=0.0) / WIDTH  # at the GT's own size
    oracle = _Oracle(torch.from_numpy(shift)[None, None])
    metric = DepthMetrics(crop=None, max_depth=80.0)
    SuperDepthModule.update_depth_metrics(oracle, metric, batch)
    scores = metric.compute()
    # Without the offset every depth came out fx B / (d W) instead of fx B / ((d + doffs) W): abs_rel 0.3-3.
    assert float(scores["abs_rel"]) < 1e-5 and float(scores["rmse"]) < 1e-4


def test_the_pose_stage_depth_and_the_predictor_add_the_offset(root):
    batch = collate_samples([_dataset(root)[0]])
    disparity = torch.full((1, 1, HEIGHT // 2, WIDTH // 2), 0.1)
    depth = stereo_depth(_Oracle(disparity), batch["image"], batch["K"], batch["baseline"], batch["disparity_offset"])
    fx = float(batch["K"][0, 0, 0])
    torch.testing.assert_close(depth, torch.full_like(depth, fx * BASELINE / ((0.1 + DOFFS / WIDTH) * (WIDTH // 2))))


def _module() -> SuperDepthModule:
    return SuperDepthModule(
        depth_net=DispNet(num_scales=1, width_multiplier=0.125),
        stereo_loss=StereoLoss(),
        optimizer=functools.partial(torch.optim.Adam, lr=1e-4),
    )


def test_training_records_the_offset_and_the_left_cameras_intrinsics_even_from_a_flipped_batch(root):
    module = _module()
    batch = collate_samples([_dataset(root, flip_probability=1.0)[0]])
    assert bool(batch["mirrored"][0])
    with pytest.warns(UserWarning, match="self.log"):  # no Trainer here: Lightning says it does not log
        module.training_step(batch, 0)
    assert float(module.disparity_offset) == pytest.approx(DOFFS / WIDTH)
    cx_left = (CX + 0.5) / 2 - 0.5
    assert float(module.intrinsics[2]) == pytest.approx(cx_left / (WIDTH // 2))


def test_the_recorded_offset_survives_a_checkpoint_and_enters_predicted_depth():
    module = _module()
    state = module.state_dict()
    assert float(state["disparity_offset"]) == 0.0
    # Weights saved before the offset was recorded load with it 0.
    del state["disparity_offset"]
    module.disparity_offset.fill_(0.5)
    module.load_state_dict(state)
    assert float(module.disparity_offset) == 0.0
    module.calibration.copy_(torch.tensor([FX / WIDTH, BASELINE]))
    module.disparity_offset.fill_(DOFFS / WIDTH)
    predictor = DepthPredictor(module, OmegaConf.create({"resolution": {"height": 64, "width": 128}}))
    assert predictor.disparity_offset == pytest.approx(DOFFS / WIDTH)
    image = torch.rand(1, 3, 64, 128)
    disparity = predictor.disparity(image)
    expected = (FX / WIDTH * 128) * BASELINE / ((disparity + DOFFS / WIDTH) * 128)
    torch.testing.assert_close(predictor.depth(image), expected)


def test_predict_says_when_a_calibrations_doffs_is_not_the_training_pairs(root, caplog):
    from superdepth.data.stereo_folder.layout import read_stereo_calibration
    from superdepth.predict import _warn_offset_unlike_training

    calibration = read_stereo_calibration(root / "rig" / "calib.yaml")
    predictor = DepthPredictor(_module(), OmegaConf.create({"resolution": {"height": 64, "width": 128}}))
    with caplog.at_level("WARNING", logger="superdepth.predict"):
        assert _warn_offset_unlike_training(calibration, predictor, WIDTH)
    assert "doffs=6 px" in caplog.text and "training pair's offset" in caplog.text
    caplog.clear()
    predictor.disparity_offset = DOFFS / WIDTH  # a model trained on this rig: nothing to say
    with caplog.at_level("WARNING", logger="superdepth.predict"):
        _warn_offset_unlike_training(calibration, predictor, WIDTH)
    assert caplog.text == ""
