"""Training mechanics on a real image with the real XFeat: a day image paired with a darker
copy of itself (correspondences are the identity), so the answer is known."""
import numpy as np
import pandas as pd
import pytest
import skimage.data
import torch

from adaptloc import training
from adaptloc.backbones.xfeat import XFeatBackbone
from adaptloc.training import Pair, TargetCache, TrainingError, TrainingOptions, load_trainable, resolve_weights, train


class ImageCache(TargetCache):
    """TargetCache over in-memory images instead of files."""

    def __init__(self, backbone, images):
        self.trunks, self.scales = {}, {}
        for name, image in images.items():
            x, scale = backbone.preprocess(image)
            with torch.no_grad():
                self.trunks[name] = backbone.trunk(x)
            self.scales[name] = scale


@pytest.fixture()
def setup():
    torch.manual_seed(0)
    backbone = XFeatBackbone(device="cpu")
    day = np.ascontiguousarray(skimage.data.astronaut()[:256, :256])
    night = (day.astype(np.float32) * 0.25).astype(np.uint8)
    source = backbone.extract(day, 256)
    cache = ImageCache(backbone, {"night.jpg": night})
    xy = torch.from_numpy(source.keypoints)
    desc = torch.from_numpy(source.descriptors)
    pair = Pair("night.jpg", desc, torch.from_numpy(source.scores), xy, xy.clone(),
                torch.zeros(len(xy), dtype=torch.long), desc, xy)
    return backbone, cache, pair


def test_training_updates_only_the_trainable_part_and_logs_every_step(setup, tmp_path):
    backbone, cache, pair = setup
    frozen = {n: p.detach().clone() for n, p in backbone.net.named_parameters() if not n.startswith("block_fusion")}
    trained = {n: p.detach().clone() for n, p in backbone.net.block_fusion.named_parameters()}
    opts = TrainingOptions(lr=1e-3, steps=4, batch_size=1, val_every=2, max_correspondences=128, max_detections=256)
    weights = resolve_weights({"corres": 1.0, "softmatch": 0.5}, None)
    train(backbone, [pair], [pair], cache, weights, opts, tmp_path / "model.pt", tmp_path / "log.csv")
    assert all(torch.equal(p, frozen[n]) for n, p in backbone.net.named_parameters() if n in frozen)
    assert any(not torch.equal(p, trained[n]) for n, p in backbone.net.block_fusion.named_parameters())
    log = pd.read_csv(tmp_path / "log.csv")
    assert log[log.split == "train"].step.tolist() == [1, 2, 3, 4]
    assert log[log.split == "val"].step.tolist() == [0, 2, 4]
    val = log[log.split == "val"].set_index("step").total
    meta = load_trainable(backbone, tmp_path / "model.pt")
    assert meta["step"] == int(val.idxmin()) and meta["val_loss"] == pytest.approx(val.min(), rel=1e-4)


def test_non_finite_loss_stops_with_the_step_and_keeps_the_last_good_checkpoint(setup, tmp_path, monkeypatch):
    backbone, cache, pair = setup
    real, calls = training.batch_losses, []

    def diverging(*args, **kwargs):  # real losses for validation 0 and steps 1-2, then infinite
        losses = real(*args, **kwargs)
        calls.append(1)
        return {n: v * float("inf") for n, v in losses.items()} if len(calls) > 3 else losses

    monkeypatch.setattr(training, "batch_losses", diverging)
    opts = TrainingOptions(lr=1e-3, steps=10, batch_size=1, val_every=2, max_correspondences=64, max_detections=128)
    with pytest.raises(TrainingError, match=r"non-finite loss corres, total at step 3; the checkpoint of step 0 is kept in .*last_good.pt"):
        train(backbone, [pair], [pair], cache, {"corres": 1.0}, opts, tmp_path / "model.pt", tmp_path / "log.csv")
    assert load_trainable(backbone, tmp_path / "last_good.pt")["step"] == 0  # the infinite validation at step 2 never won


def test_auto_weights_need_statistics():
    assert resolve_weights({"corres": "auto"}, {"corres": (0.5, 0.1)}) == {"corres": pytest.approx(1 / (4 * 0.8))}
    with pytest.raises(ValueError, match="no loss statistics"):
        resolve_weights({"corres": "auto"}, None)
    with pytest.raises(ValueError, match="unknown loss"):
        resolve_weights({"coral": 1.0}, None)


def test_batch_targets_run_in_batch_order(setup, monkeypatch):
    # Gradients of a batch are summed in the order its targets ran: that order must be the
    # batch's, not a set's (string hashes differ per process: the same seed would train a
    # different network in each run).
    backbone, cache, pair = setup
    names = [f"t{k}.jpg" for k in range(6)]
    for name in names:
        cache.trunks[name], cache.scales[name] = dict(cache.trunks["night.jpg"]), cache.scales["night.jpg"]
    batch = [Pair(n, *[getattr(pair, f) for f in ("src_desc", "src_scores", "src_xy", "tgt_xy", "words", "ref_desc", "ref_xy")]) for n in names[::-1]]
    order, head = [], backbone.head
    monkeypatch.setattr(backbone, "head", lambda trunk: order.append(next(n for n in names if cache.trunks[n] is trunk)) or head(trunk))
    training.batch_losses(backbone, batch, cache, TrainingOptions(max_correspondences=16), {"corres"})
    assert order == names[::-1]
