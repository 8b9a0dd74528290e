"""Experiment sweeps: the methods they derive, the points of each table, the few-shot
subsets, and the tables themselves."""
import pandas as pd
import pytest

from adaptloc.adaptation import few_shot_pairs
from adaptloc.correspondences import PairCorrespondences
from adaptloc.sweeps import shot_subset, sweep_markdown, sweep_methods, sweep_points, sweep_table

METHODS = {
    "pretrained": {"losses": {}},
    "finetune": {"losses": {"corres": 1.0}},
    "ours": {"losses": {"corres": "auto", "vw_coral": "auto"}, "seed": 1},
}
SWEEPS = {"seeds": [0, 1, 2], "ablation": {"corres+cd_sos": {"losses": {"corres": "auto", "cd_sos": "auto"}}},
          "shots": [5, 10, 20], "shots_method": "ours"}


def test_sweep_methods_derive_seeds_ablations_and_shots():
    derived = sweep_methods(METHODS, SWEEPS)
    assert set(derived) == {"finetune-seed0", "finetune-seed1", "finetune-seed2", "ours-seed0", "ours-seed1", "ours-seed2",
                            "corres+cd_sos", "ours-shots5", "ours-shots10", "ours-shots20"}
    assert derived["finetune-seed2"] == {"losses": {"corres": 1.0}, "seed": 2}
    assert derived["ours-shots5"] == {**METHODS["ours"], "shots": 5}


def test_sweep_methods_reject_clashes_and_unknown_shots_method():
    with pytest.raises(ValueError, match="clash"):
        sweep_methods(METHODS, {**SWEEPS, "ablation": {"finetune": {"losses": {"corres": 2.0}}}})
    with pytest.raises(ValueError, match="shots_method 'nope'"):
        sweep_methods(METHODS, {**SWEEPS, "shots_method": "nope"})


def test_points_reuse_the_main_run_where_they_equal_it():
    seeds = sweep_points("seeds", METHODS, SWEEPS, base_seed=0, n_train=20)
    assert seeds[0] == ("pretrained", {"seed": None})
    # finetune trains with the backbone's seed 0, ours with its own seed 1: those are the main runs.
    assert [m for m, _ in seeds[1:]] == ["finetune", "finetune-seed1", "finetune-seed2", "ours-seed0", "ours", "ours-seed2"]
    assert all(c["method"] in ("finetune", "ours") for _, c in seeds[1:])
    shots = sweep_points("shots", METHODS, SWEEPS, base_seed=0, n_train=20)
    assert shots == [("pretrained", {"method": "pretrained", "shots": 0}), ("ours-shots5", {"method": "ours", "shots": 5}),
                     ("ours-shots10", {"method": "ours", "shots": 10}), ("ours", {"method": "ours", "shots": 20})]
    ablation = sweep_points("ablation", METHODS, SWEEPS, base_seed=0, n_train=20)
    assert [c["losses"] for _, c in ablation] == ["none", "corres", "corres+vw_coral", "corres+cd_sos"]


def test_shot_subsets_are_nested_and_fixed():
    names = [f"night/{i:03d}.png" for i in range(20)]
    five, ten = shot_subset(names, 5, seed=0), shot_subset(names, 10, seed=0)
    assert len(set(five)) == 5 and set(five) < set(ten)
    assert shot_subset(list(reversed(names)), 5, seed=0) == five  # independent of the split's row order
    assert shot_subset(names, 5, seed=1) != five


def _pair(target, split):
    return PairCorrespondences(reference="db/0.png", target=target, split=split, **{
        k: None for k in PairCorrespondences.__dataclass_fields__ if k not in ("reference", "target", "split")})


def test_few_shot_pairs_keep_only_the_chosen_training_images_and_all_validation(tmp_path):
    train = [f"night/{i:03d}.png" for i in range(10)]
    split = pd.DataFrame({"name": train + ["night/v.png", "night/t.png"], "condition": "night",
                          "split": ["train"] * 10 + ["val", "test"]})
    split.to_csv(tmp_path / "splits.csv", index=False)
    pairs = [_pair(n, "train") for n in train] + [_pair("night/v.png", "val")]
    kept = few_shot_pairs(pairs, tmp_path / "splits.csv", shots=3, seed=0)
    assert {p.target for p in kept if p.split == "train"} == set(shot_subset(train, 3, 0))
    assert [p.target for p in kept if p.split == "val"] == ["night/v.png"]


def _recall(tmp_path, name, values):
    rows = [dict(method=name, condition="night", threshold_m=t, threshold_deg=d, recall=r, n_queries=50)
            for (t, d), r in zip([(0.25, 2.0), (0.5, 5.0), (5.0, 10.0)], values)]
    path = tmp_path / f"{name}.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_seed_table_renames_and_summarises_with_the_spread(tmp_path):
    table = sweep_table([(_recall(tmp_path, "pretrained", [10, 20, 30]), {"seed": None}),
                         (_recall(tmp_path, "ours", [20, 30, 40]), {"method": "ours", "seed": 0}),
                         (_recall(tmp_path, "ours-seed1", [22, 34, 40]), {"method": "ours", "seed": 1})])
    assert list(table.columns) == ["method", "seed", "condition", "threshold_m", "threshold_deg", "recall", "n_queries"]
    assert set(table.method) == {"pretrained", "ours"}
    md = sweep_markdown(table, ["method"])
    assert "| pretrained | 10.0 / 20.0 / 30.0 |" in md
    assert "| ours | 21.0 ± 1.4 / 32.0 ± 2.8 / 40.0 ± 0.0 (2 runs) |" in md
