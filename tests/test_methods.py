from adaptloc.methods import statistics_groups, statistics_options, training_options

TRAINING = {"batch_size": 10, "negatives": "both", "weighting": "gradient", "xfeat": {"lr": 1e-4, "steps": 300, "seed": 0}}
AUTO = {"corres": "auto", "vw_coral": "auto"}


def test_method_overrides_come_last_and_shots_take_the_split_seed():
    opts = training_options(TRAINING, "xfeat", {"losses": AUTO, "negatives": "target", "shots": 5}, split_seed=7)
    assert opts == {"batch_size": 10, "negatives": "target", "weighting": "gradient", "lr": 1e-4, "steps": 300, "seed": 0,
                    "shots": 5, "shots_seed": 7}


def test_statistics_are_shared_only_where_they_cannot_differ():
    methods = {
        "ours": {"losses": AUTO},
        "ours-seed1": {"losses": AUTO, "seed": 1},  # the statistics use the backbone's seed
        "ours+paper": {"losses": AUTO, "weighting": "paper", "steps": 600},  # neither changes them
        "paper": {"losses": AUTO, "negatives": "target"},  # the corres loss differs
        "ours-shots5": {"losses": AUTO, "shots": 5},  # other training images
    }
    assert statistics_groups(TRAINING, "xfeat", methods, 0) == {
        "ours": "ours", "ours-seed1": "ours", "ours+paper": "ours", "paper": "paper", "ours-shots5": "ours-shots5"}
    assert statistics_options(TRAINING, "xfeat", methods["ours-seed1"], 0)["seed"] == 0


def test_method_specs_resolve_weights_options_statistics_and_shots_once():
    from adaptloc.methods import MethodSpec, method_specs, statistics_specs

    methods = {"pretrained": {"losses": {}}, "finetune": {"losses": {"corres": 1.0}},
               "ours": {"losses": AUTO}, "ours-shots5": {"losses": AUTO, "shots": 5}}
    specs = method_specs(TRAINING, "xfeat", methods, split_seed=3)
    assert list(specs) == ["finetune", "ours", "ours-shots5"]  # the starting network trains nothing
    assert specs["finetune"].statistics is None and specs["ours"].statistics == "ours"
    assert specs["ours-shots5"].shots == 5 and specs["ours-shots5"].training["shots_seed"] == 3
    assert set(statistics_specs(TRAINING, "xfeat", methods, 3)) == {"ours", "ours-shots5"}
    # The rules pass a spec as a plain dict (Snakemake reruns on changed plain params only).
    assert MethodSpec.from_param(specs["ours"].param()) == specs["ours"]


def test_what_the_statistics_ignore_is_exactly_what_the_losses_do_not_read():
    import dataclasses

    from adaptloc.methods import NOT_IN_STATISTICS
    from adaptloc.training import LossOptions, TrainingOptions

    training_only = {f.name for f in dataclasses.fields(TrainingOptions)} - {f.name for f in dataclasses.fields(LossOptions)}
    # `seed` is read by the losses (batches) but the statistics use the backbone's own; `weighting` picks the weights.
    assert set(NOT_IN_STATISTICS) == training_only | {"seed", "weighting"}
