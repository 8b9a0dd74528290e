"""Training mechanics on a real image with the real XFeat: a day image paired with a darker
copy of itself (correspondences are the identity), so the answer is known."""
import dataclasses

import pandas as pd
import pytest
import torch

from adaptloc import training
from adaptloc.backbones.xfeat import XFeatBackbone
from adaptloc.training import (SCORE_WEIGHTS, LossStatistics, Pair, TrainingError, load_trainable,
                               matching_quality, resolve_weights, train, triplet_weights)

from .fixtures import tiny_training_setup, training_options


@pytest.fixture()
def setup():
    return tiny_training_setup()


def test_training_updates_only_the_trainable_part_and_logs_every_step(setup, tmp_path):
    backbone, cache, pair = setup
    frozen = {n: p.detach().clone() for n, p in backbone.net.named_parameters() if not n.startswith("block_fusion")}
    trained = {n: p.detach().clone() for n, p in backbone.net.block_fusion.named_parameters()}
    opts = training_options(lr=1e-3, steps=4, batch_size=1, val_every=2, max_correspondences=128, max_detections=256, select_by="loss")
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
    opts = training_options(lr=1e-3, steps=10, batch_size=1, val_every=2, max_correspondences=64, max_detections=128)
    with pytest.raises(TrainingError, match=r"non-finite loss corres, total at step 3; the checkpoint of step 0 is kept in .*last_good.pt"):
        train(backbone, [pair], [pair], cache, {"corres": 1.0}, opts, tmp_path / "model.pt", tmp_path / "log.csv")
    assert load_trainable(backbone, tmp_path / "last_good.pt")["step"] == 0  # the infinite validation at step 2 never won


def test_auto_weights_need_statistics():
    stats = {"corres": LossStatistics(0.5, 0.1, 0.2), "vw_coral": LossStatistics(2.0, 0.0, 1.0)}
    assert resolve_weights({"corres": "auto"}, stats) == {"corres": pytest.approx(1 / (4 * 0.8))}
    with pytest.raises(ValueError, match="no loss statistics"):
        resolve_weights({"corres": "auto"}, None)
    with pytest.raises(ValueError, match="unknown loss"):
        resolve_weights({"coral": 1.0}, None)


def test_gradient_weighting_equalises_the_starting_gradient_norms():
    stats = {"corres": LossStatistics(0.5, 0.1, 0.2), "vw_coral": LossStatistics(2.0, 0.0, 1.0)}
    paper = resolve_weights({"corres": "auto", "vw_coral": "auto"}, stats, "paper")
    grad = resolve_weights({"corres": "auto", "vw_coral": "auto", "softmatch": 0.3}, stats, "gradient")
    assert grad["softmatch"] == 0.3  # a number stays a number
    assert grad["corres"] * 0.2 == pytest.approx(grad["vw_coral"] * 1.0)
    assert grad["corres"] * 0.2 + grad["vw_coral"] * 1.0 == pytest.approx(paper["corres"] * 0.2 + paper["vw_coral"] * 1.0)


def test_only_the_paper_rule_lets_the_target_score_take_a_gradient():
    s, t = torch.rand(5), torch.rand(5, requires_grad=True)
    for rule in SCORE_WEIGHTS:
        ws, wt = triplet_weights(s, t, rule)
        assert wt.requires_grad == (rule == "paper")
    assert torch.equal(triplet_weights(s, t, "reference")[1], torch.ones(5))
    assert torch.equal(triplet_weights(s, t, "uniform")[0], torch.ones(5))


def test_matching_quality_counts_only_matches_at_the_true_position(setup):
    backbone, cache, pair = setup
    right = matching_quality(backbone, [pair], cache, 256)
    assert right["matches"] > 100 and right["precision"] > 0.9 and right["accuracy"] > 0.9
    # The same features with the true positions moved 20 px: no match is correct any more.
    moved = dataclasses.replace(pair, tgt_xy=pair.tgt_xy + 20)
    wrong = matching_quality(backbone, [moved], cache, 256)
    assert wrong["matches"] == 0 and wrong["precision"] == 0
    assert 0 < right["cosine"] < 1


def test_checkpoint_by_matches_with_patience_and_written_only_at_the_end(setup, tmp_path, monkeypatch):
    backbone, cache, pair = setup
    scores = iter([10.0, 12.0, 11.0, 9.0, 8.0, 7.0])  # best at the first validation after step 0

    def fake_quality(*args, **kwargs):
        return dict(matches=next(scores), precision=0.5, accuracy=0.5, cosine=0.5)

    monkeypatch.setattr(training, "matching_quality", fake_quality)
    real_train_step, seen = training.batch_losses, []

    def watch(*args, **kwargs):
        seen.append((tmp_path / "model.pt").exists())
        return real_train_step(*args, **kwargs)

    monkeypatch.setattr(training, "batch_losses", watch)
    opts = training_options(lr=1e-3, steps=20, batch_size=1, val_every=2, max_correspondences=64, patience=2)
    train(backbone, [pair], [pair], cache, {"corres": 1.0}, opts, tmp_path / "model.pt", tmp_path / "log.csv")
    log = pd.read_csv(tmp_path / "log.csv")
    assert log[log.split == "val"].step.tolist() == [0, 2, 4, 6]  # 2 validations without a better one
    assert load_trainable(backbone, tmp_path / "model.pt")["step"] == 2
    assert not any(seen)  # nothing at the output path while training ran


def test_no_validation_pairs_is_an_error(setup, tmp_path):
    backbone, cache, pair = setup
    with pytest.raises(TrainingError, match="no validation pairs"):
        train(backbone, [pair], [], cache, {"corres": 1.0}, training_options(steps=1), tmp_path / "m.pt", tmp_path / "l.csv")


def test_batch_targets_run_in_batch_order(setup, monkeypatch):
    # Gradients of a batch are summed in the order its targets ran: that order must be the
    # batch's, not a set's (string hashes differ per process: the same seed would train a
    # different network in each run).
    backbone, cache, pair = setup
    names = [f"t{k}.jpg" for k in range(6)]
    for name in names:
        cache.trunks[name], cache.scales[name] = dict(cache.trunks["night.jpg"]), cache.scales["night.jpg"]
    batch = [Pair(n, *[getattr(pair, f) for f in ("src_desc", "src_scores", "src_xy", "tgt_xy", "words", "ref_desc", "ref_xy", "src_index")]) for n in names[::-1]]
    order, head = [], backbone.head
    monkeypatch.setattr(backbone, "head", lambda trunk: order.append(next(n for n in names if cache.trunks[n] is trunk)) or head(trunk))
    training.batch_losses(backbone, batch, cache, training_options(max_correspondences=16), {"corres"})
    assert order == names[::-1]


def test_a_checkpoint_of_another_trainable_part_names_the_file(setup, tmp_path):
    backbone, _, _ = setup
    training.save_trainable(tmp_path / "model.pt", "xfeat", training.trainable_state(backbone), {"step": 0})
    other = XFeatBackbone(trainable="block_fusion.2", device="cpu")
    with pytest.raises(training.CheckpointFileError, match=r"model.pt: its weights do not fit the xfeat part being adapted"):
        load_trainable(other, tmp_path / "model.pt")
    meta = load_trainable(backbone, tmp_path / "model.pt")
    assert set(meta.pop("made_with")) >= {"cpu_isa", "device", "commit"}  # how it was made (adaptloc.provenance)
    assert meta == {"backbone": "xfeat", "step": 0}


def test_finetune_twice_on_one_thread_gives_the_same_network(setup, tmp_path):
    """The rules train on one thread (workflow/rules/adaptation.smk): there the same inputs
    give the same checkpoint, bit for bit."""
    backbone, cache, pair = setup
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        start = training.trainable_state(backbone)
        states = []
        for run in range(2):
            backbone.trainable_module().load_state_dict(start)
            opts = training_options(lr=1e-3, steps=3, batch_size=1, val_every=3, max_correspondences=128, score_weights="detached")
            train(backbone, [pair], [pair], cache, {"corres": 1.0}, opts, tmp_path / f"m{run}.pt", tmp_path / f"l{run}.csv")
            states.append(training.trainable_state(backbone))
    finally:
        torch.set_num_threads(threads)
    assert any(not torch.equal(states[0][k], start[k]) for k in start)  # it trained
    assert all(torch.equal(states[0][k], states[1][k]) for k in start)
