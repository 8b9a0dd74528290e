"""A config's key order changes nothing: dict params reach Snakemake in one canonical
form, and what the stages do with a dict does not follow its key order (the real DAG's
check: tests/test_end_to_end.py, test_a_config_with_its_keys_reversed_reruns_nothing)."""
from adaptloc.config import canonical
from adaptloc.losses import LOSSES
from adaptloc.sweeps import losses_label
from adaptloc.training import LossStatistics, resolve_weights


def test_canonical_sorts_every_mapping_and_keeps_every_list():
    a = {"b": {"y": 1, "x": [{"q": 1, "p": 2}, 3]}, "a": (2, 1), 1: None}
    b = {1: None, "a": (2, 1), "b": {"x": [{"p": 2, "q": 1}, 3], "y": 1}}
    assert canonical(a) == a and repr(canonical(a)) == repr(canonical(b))  # Snakemake compares the repr
    assert list(canonical(a)) == [1, "a", "b"] and list(canonical(a)["b"]["x"][0]) == ["p", "q"]
    assert canonical(a)["a"] == (2, 1) and canonical({"l": [3, 1, 2]})["l"] == [3, 1, 2]


def test_loss_weights_are_summed_and_labelled_in_one_order():
    stats = {n: LossStatistics(1.0 + i, 0.5, 2.0 + i) for i, n in enumerate(LOSSES)}
    forward = {n: "auto" for n in LOSSES}
    backward = dict(reversed(forward.items()))
    for weighting in ("paper", "gradient"):
        assert list(resolve_weights(backward, stats, weighting)) == list(LOSSES)
        assert resolve_weights(backward, stats, weighting) == resolve_weights(forward, stats, weighting)
    assert losses_label({"losses": backward}) == losses_label({"losses": forward}) == "+".join(LOSSES)
