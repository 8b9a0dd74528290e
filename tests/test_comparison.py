"""Paired comparisons of methods over the same queries (adaptloc.comparison)."""
import math

import numpy as np
import pandas as pd
import pytest

from adaptloc.comparison import compare, comparison_markdown, default_pairs, paired, sign_test


def outcomes(both_right, gained, lost, both_wrong):
    """(method, baseline) correctness with the given counts of each kind of query."""
    a = [True] * both_right + [True] * gained + [False] * lost + [False] * both_wrong
    b = [True] * both_right + [False] * gained + [True] * lost + [False] * both_wrong
    return np.array(a), np.array(b)


def test_the_demo_case_10_gained_8_lost_is_no_difference():
    a, b = outcomes(130, 10, 8, 52)
    r = paired(a, b)
    assert (r.gained, r.lost) == (10, 8)
    assert r.difference == pytest.approx(1.0)
    assert r.recall == pytest.approx(70.0) and r.recall_baseline == pytest.approx(69.0)
    assert r.ci_low < 0 < r.ci_high
    # McNemar's exact test: two-sided binomial tail of 8 of 18 at p = 1/2.
    tail = sum(math.comb(18, k) for k in range(0, 9)) / 2**18
    assert r.p_value == pytest.approx(min(1.0, 2 * tail))


def test_a_clear_gain_excludes_zero_and_the_interval_matches_the_normal_approximation():
    a, b = outcomes(100, 30, 5, 65)
    r = paired(a, b)
    assert r.difference == pytest.approx(12.5)
    d = a.astype(float) - b.astype(float)
    half = 1.96 * 100 * d.std() / math.sqrt(len(d))
    assert r.ci_low == pytest.approx(12.5 - half, abs=0.8) and r.ci_high == pytest.approx(12.5 + half, abs=0.8)
    assert r.ci_low > 0
    assert r.p_value < 1e-4


def test_sign_test_of_nothing_is_one():
    assert sign_test(0, 0) == 1.0
    assert sign_test(5, 5) == pytest.approx(1.0)


def test_seeds_are_paired_by_query_and_resampled_together():
    # 20 queries: 4 gained in every one of 3 seeds, the rest equal.
    a = np.zeros((20, 3), bool)
    b = np.zeros((20, 3), bool)
    a[:4] = True
    r = paired(a, b)
    assert (r.gained, r.lost) == (4, 0)  # queries, the sign test's units (not 12 query-seed pairs)
    assert r.difference == pytest.approx(20.0)
    assert r.p_value == pytest.approx(sign_test(4, 0))
    # One seed gained, another lost on the same query cancels in that query's mean.
    a2, b2 = np.array([[True, False]]), np.array([[False, True]])
    r2 = paired(a2, b2)
    assert (r2.gained, r2.lost, r2.difference, r2.p_value) == (0, 0, 0.0, 1.0)


def test_the_interval_resamples_the_seeds_too():
    """Every query gains in seed 0 and none in seeds 1, 2: resampling queries alone gives a
    point interval at +33 (each query's mean is 1/3); resampling the seeds as well shows
    that the gain hangs on which networks were trained (0 to +100)."""
    a = np.zeros((50, 3), bool)
    a[:, 0] = True
    r = paired(a, np.zeros((50, 3), bool))
    assert r.difference == pytest.approx(100 / 3)
    assert r.ci_low == pytest.approx(0.0) and r.ci_high == pytest.approx(100.0)
    one = paired(a[:, :1], np.zeros((50, 1), bool))  # one seed: queries only, as before
    assert (one.ci_low, one.ci_high) == (100.0, 100.0)


def test_shapes_must_agree():
    with pytest.raises(ValueError, match="shape"):
        paired(np.ones((3, 2), bool), np.ones((3, 1), bool))


def errors_frame(method, ok, condition="night"):
    names = [f"q{i}.png" for i in range(len(ok))]
    err = np.where(ok, 0.1, 10.0)
    return pd.DataFrame(dict(method=method, condition=condition, name=names, position_error_m=err,
                             rotation_error_deg=np.where(ok, 0.5, 20.0), localized=True))


def test_compare_pairs_each_seed_with_an_untrained_baseline():
    base = errors_frame("pretrained", [True, False, False, True])
    seeds = [errors_frame("ours", [True, True, False, True]), errors_frame("ours", [True, True, True, True])]
    table = compare({"ours": seeds, "pretrained": [base]}, [("ours", "pretrained")], [(0.25, 2.0), (5.0, 10.0)])
    assert len(table) == 2 and set(table.n_seeds) == {2}
    row = table.iloc[0]
    assert (row.gained, row.lost) == (2, 0)  # queries q1 (both seeds) and q2 (one seed)
    assert row.difference == pytest.approx(100 * 3 / 8)


def test_compare_names_a_query_one_method_lacks():
    a = errors_frame("ours", [True, False])
    b = errors_frame("pretrained", [True])
    with pytest.raises(ValueError, match="not evaluated on the same queries"):
        compare({"ours": [a], "pretrained": [b]}, [("ours", "pretrained")], [(0.25, 2.0)])


def test_conditions_without_ground_truth_give_no_row():
    a = errors_frame("ours", [True, False]).assign(position_error_m=np.nan, rotation_error_deg=np.nan)
    table = compare({"ours": [a], "pretrained": [a]}, [("ours", "pretrained")], [(0.25, 2.0)])
    assert table.empty
    assert "No paired comparison" in comparison_markdown(table)


def test_default_pairs_and_markdown():
    assert default_pairs(["pretrained", "finetune", "ours"]) == [("finetune", "pretrained"), ("ours", "pretrained"),
                                                                 ("ours", "finetune")]
    assert default_pairs(["ours"]) == []
    a = errors_frame("ours", [True, True, False])
    b = errors_frame("pretrained", [True, False, False])
    md = comparison_markdown(compare({"ours": [a], "pretrained": [b]}, [("ours", "pretrained")], [(0.25, 2.0)]))
    assert "| ours | pretrained | night (3) | +33.3 [" in md and "1 gained, 0 lost" in md


def test_paired_script_compares_runs_from_their_errors_files(tmp_path):
    """benchmarks/paired.py: each run's recall and the pair's paired difference, from errors.csv."""
    import subprocess
    import sys
    from pathlib import Path

    names = [f"query/night/q{i:03d}.jpg" for i in range(20)]

    def errors(right: int, path: Path) -> str:
        pd.DataFrame(dict(method="m", condition="night", name=names, position_error_m=[0.1] * right + [9.0] * (20 - right),
                          rotation_error_deg=1.0, localized=True)).to_csv(path, index=False)
        return str(path)

    out = tmp_path / "paired.md"
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "paired.py"
    r = subprocess.run([sys.executable, str(script), "--run", f"a={errors(15, tmp_path / 'a.csv')}", "--run",
                        f"b={errors(10, tmp_path / 'b.csv')}", "--pair", "a:b", "--title", "t", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert "| a | 1 | night (20) | 75.0 | 75.0 | 75.0 |" in text and "| b | 1 | night (20) | 50.0 | 50.0 | 50.0 |" in text
    assert "| a | b | night (20) | +25.0 [" in text and "(5 gained, 0 lost" in text
    # a run that scored another condition too compares on the one named
    other = pd.read_csv(tmp_path / "a.csv").assign(condition="dusk", name=lambda f: f.name.str.replace("night", "dusk"))
    pd.concat([pd.read_csv(tmp_path / "a.csv"), other]).to_csv(tmp_path / "both.csv", index=False)
    argv = ["--run", f"a={tmp_path / 'both.csv'}", "--run", f"b={tmp_path / 'b.csv'}", "--pair", "a:b", "--title", "t",
            "--out", str(out)]
    r = subprocess.run([sys.executable, str(script), *argv], capture_output=True, text=True)
    assert r.returncode != 0 and "no error row" in r.stderr
    r = subprocess.run([sys.executable, str(script), *argv, "--condition", "night"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "| a | b | night (20) | +25.0 [" in out.read_text() and "dusk" not in out.read_text().split("`")[-1]
