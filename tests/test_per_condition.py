"""The paper's per-condition table (adaptloc.per_condition) and the condition that
registers too few: it keeps the starting network, saying so, and the others go on."""
from __future__ import annotations

import pandas as pd
import pytest

from adaptloc.per_condition import conditions_figure, conditions_markdown, conditions_table

THRESHOLDS = [(0.25, 2.0), (0.5, 5.0), (5.0, 10.0)]
TRAINED = {"finetune", "ours"}


def seeds_rows():
    rows = []
    for condition, base in (("night", 60.0), ("snow", 80.0)):
        for method, gain, seeds in (("pretrained", 0.0, [None]), ("finetune", 2.0, [0, 1, 2]), ("ours", 4.0, [0, 1, 2])):
            for seed in seeds:
                for i, (t, r) in enumerate(THRESHOLDS):
                    rows.append(dict(method=method, seed=seed, condition=condition, threshold_m=t, threshold_deg=r,
                                     recall=base + 5 * i + gain + (seed or 0), n_queries=200))
    return pd.DataFrame(rows)


def comparisons_rows():
    rows = []
    for condition in ("night", "snow"):
        for method, baseline, d in (("finetune", "pretrained", 3.0), ("ours", "pretrained", 5.0), ("ours", "finetune", 2.0)):
            for t, r in THRESHOLDS:
                rows.append(dict(method=method, baseline=baseline, condition=condition, threshold_m=t, threshold_deg=r,
                                 difference=d, ci_low=d - 2, ci_high=d + 2))
    return pd.DataFrame(rows)


def test_a_row_per_condition_method_and_threshold_with_its_paired_differences():
    table = conditions_table(seeds_rows(), comparisons_rows(), ["night", "snow"], TRAINED, {})
    assert len(table) == 2 * 3 * 3
    ours = table[(table.condition == "night") & (table.method == "ours") & (table.threshold_m == 0.5)].iloc[0]
    assert ours.recall == pytest.approx(65.0 + 4.0 + 1.0) and ours.recall_std == pytest.approx(1.0) and ours.runs == 3
    assert (ours.vs_pretrained, ours.vs_pretrained_low, ours.vs_pretrained_high, ours.vs_finetune) == (5.0, 3.0, 7.0, 2.0)
    base = table[(table.method == "pretrained")].iloc[0]
    assert base.adapted == "" and pd.isna(base.vs_pretrained) and base.runs == 1
    text = conditions_markdown(table)
    assert "| night (200) | 60.0 / 65.0 / 70.0 | 63.0 / 68.0 / 73.0 | 65.0 / 70.0 / 75.0 | +3.0 [+1.0, +5.0] |" in text
    assert "ours − finetune" in text and "(0.5 m, 5°)" in text and "Not adapted" not in text


def test_a_method_that_trains_nothing_is_not_called_adapted():
    seeds = seeds_rows()
    seeds.loc[seeds.method == "finetune", "method"] = "sift-only"  # an untrained method of config.methods
    table = conditions_table(seeds, comparisons_rows(), ["night"], {"ours"}, {})
    assert set(table[table.method == "sift-only"].adapted) == {""} and set(table[table.method == "ours"].adapted) == {"yes"}


def test_conditions_without_ground_truth_say_so_in_the_table_and_the_figure(tmp_path):
    seeds = seeds_rows().assign(recall=float("nan"))
    table = conditions_table(seeds, comparisons_rows().iloc[:0], ["night", "snow"], TRAINED, {})
    assert conditions_markdown(table) == "No target condition has ground truth: nothing to tabulate.\n"
    conditions_figure(table, tmp_path / "conditions.png")
    assert (tmp_path / "conditions.png").stat().st_size > 500


def test_a_condition_that_registered_too_few_says_so(tmp_path):
    why = "registration/snow.h5: of 20 training images 3 passed"
    table = conditions_table(seeds_rows(), comparisons_rows(), ["night", "snow"], TRAINED, {("ours", "snow"): why})
    assert set(table[(table.condition == "snow") & (table.method == "ours")].adapted) == {why}
    assert set(table[(table.condition == "night") & (table.method == "ours")].adapted) == {"yes"}
    text = conditions_markdown(table)
    assert "(not adapted)" in text and f"Not adapted: ours on snow is the starting network: {why}." in text
    conditions_figure(table, tmp_path / "conditions.png")
    assert (tmp_path / "conditions.png").stat().st_size > 1000


def test_a_condition_without_registered_images_keeps_the_starting_network(tmp_path):
    """The correspondences of a condition that registered too few hold no pair and say
    why; its training saves the starting network with that reason instead of failing the
    other conditions' jobs."""
    from adaptloc.adaptation import train_method
    from adaptloc.correspondences import not_adapted_reason, write_correspondences
    from adaptloc.methods import MethodSpec
    from adaptloc.training import load_trainable, trainable_state
    from adaptloc.backbones import build_backbone

    from .fixtures import pipeline_options

    why = "of 20 training images 3 passed the inlier filter"
    path = write_correspondences([], [], tmp_path / "snow.h5", attrs=dict(condition="snow", not_adapted=why))
    assert not_adapted_reason(path) == why
    options = pipeline_options("backbones")["xfeat"]
    method = MethodSpec(name="ours", weights={"corres": 1.0}, training=dict(seed=0), statistics=None)
    train_method(dataset={}, backbone="xfeat", backbone_options=options, method=method, device="cpu", correspondences=path,
                 features=tmp_path / "none.h5", statistics=None, split=None, model=tmp_path / "model.pt", log=tmp_path / "log.csv")
    net = build_backbone("xfeat", options, "cpu")
    start = trainable_state(net)
    meta = load_trainable(net, tmp_path / "model.pt")
    assert meta["trained"] is False and meta["reason"] == why
    assert all((trainable_state(net)[k] == v).all() for k, v in start.items())
