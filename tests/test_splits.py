import pytest

from adaptloc.datasets import DatasetError, load_dataset
from adaptloc.splits import make_split, read_split, write_split

from .fixtures import write_aachen_layout


def test_split_sizes_seeded_and_per_condition(tmp_path):
    write_aachen_layout(tmp_path, n_night=10, n_day=3)
    ds = load_dataset("a", "aachen", tmp_path, ["night"])
    split = make_split(ds, n_train=4, n_val=3, seed=7)
    night = split[split.condition == "night"]
    assert night.split.value_counts().to_dict() == {"train": 4, "val": 3, "test": 3}
    assert (split[split.condition == "day"].split == "test").all()
    assert split.equals(make_split(ds, 4, 3, 7))
    assert not split.equals(make_split(ds, 4, 3, 8))
    path = write_split(split, tmp_path / "out" / "splits.csv")
    assert read_split(path).equals(split)


def test_split_too_large_says_what_to_lower(tmp_path):
    write_aachen_layout(tmp_path, n_night=5)
    ds = load_dataset("a", "aachen", tmp_path, ["night"])
    with pytest.raises(DatasetError, match="5 images cannot give 4 train \\+ 1 val \\+ at least 1 test"):
        make_split(ds, 4, 1, 0)



def test_split_is_a_function_of_the_names(tmp_path):
    """A dataset without its last night query (image, intrinsics, ground truth): no other
    image changes role, whereas a permutation of the list order would reshuffle them."""
    write_aachen_layout(tmp_path / "full", n_night=12)
    write_aachen_layout(tmp_path / "less", n_night=11)
    full = make_split(load_dataset("a", "aachen", tmp_path / "full", ["night"]), 4, 3, 0)
    less = make_split(load_dataset("a", "aachen", tmp_path / "less", ["night"]), 4, 3, 0)
    gone = sorted(set(full.name) - set(less.name))
    assert gone == ["query/night/nexus5x/IMG_011.jpg"] and full.set_index("name").split[gone[0]] == "test"
    assert less.set_index("name").split.to_dict() == full[full.name != gone[0]].set_index("name").split.to_dict()


def test_a_list_file_names_the_few_shot_images(tmp_path):
    write_aachen_layout(tmp_path, n_night=6, n_day=2)
    ds = load_dataset("a", "aachen", tmp_path, ["night"])
    listed = tmp_path / "few_shot.txt"
    listed.write_text("# my picks\nquery/night/nexus5x/IMG_003.jpg train\nquery/night/nexus5x/IMG_005.jpg val  # a dusk shot\n\n"
                      "query/night/nexus5x/IMG_000.jpg\ttrain\n")
    split = make_split(ds, n_train=20, n_val=16, seed=0, file=listed).set_index("name").split
    assert split["query/night/nexus5x/IMG_003.jpg"] == split["query/night/nexus5x/IMG_000.jpg"] == "train"
    assert split["query/night/nexus5x/IMG_005.jpg"] == "val"
    assert split.value_counts().to_dict() == {"test": 5, "train": 2, "val": 1}  # 3 other night + 2 day queries


@pytest.mark.parametrize("content, message", [
    ("query/night/nexus5x/IMG_000.jpg training\n", "few_shot.txt:1: expected 'name train\\|val'"),
    ("# a role without a name\ntrain\n", "few_shot.txt:2: expected 'name train\\|val'"),
    ("query/night/nexus5x/IMG_000.jpg train\nquery/night/nexus5x/IMG_000.jpg val\n", "both train and val"),
    ("query/night/nexus5x/IMG_000.jpg train\nnight/IMG_9.jpg val\n", "1 listed images are no image of a target condition .*night/IMG_9.jpg"),
    ("query/day/milestone/day_000.jpg train\n", "1 listed images are no image of a target condition"),
    ("# nothing\n", "names no image"),
])
def test_a_bad_list_file_is_named_with_the_fix(tmp_path, content, message):
    write_aachen_layout(tmp_path, n_night=3, n_day=1)
    ds = load_dataset("a", "aachen", tmp_path, ["night"])
    (tmp_path / "few_shot.txt").write_text(content)
    with pytest.raises(DatasetError, match=message):
        make_split(ds, 4, 3, 0, file=tmp_path / "few_shot.txt")
    with pytest.raises(DatasetError, match="split list file not found"):
        make_split(ds, 4, 3, 0, file=tmp_path / "missing.txt")
