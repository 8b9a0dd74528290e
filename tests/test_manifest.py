"""Dataset manifests: the parts hold every file the adapters read, the fingerprint follows
a file's size, mtime (or content), and through Snakemake a repaired, replaced or added
image reruns the side of the DAG that reads it, and only that side."""
import os
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from adaptloc.datasets import DatasetError, load_dataset
from adaptloc.datasets.aachen import MODEL_V1_1
from adaptloc.datasets.manifest import PARTS, fingerprint, manifest_files, read_manifest, write_manifest
from adaptloc.datasets.synthetic import generate
from adaptloc.io.colmap import MODEL_FILES, has_model

from .conftest import shared_data
from .fixtures import write_aachen_layout
from .test_robotcar import write_robotcar
from .workflow import snakemake, tiny_config, write_config

# Files opened while the hook is on (sys.addaudithook cannot be removed: it records only
# while `_OPENED` is a list).
_OPENED = None


def _audit(event, args):
    if _OPENED is not None and event == "open" and isinstance(args[0], (str, os.PathLike)):
        _OPENED.append(Path(os.fsdecode(args[0])).resolve())


sys.addaudithook(_audit)


def opened_while(call):
    global _OPENED
    _OPENED = []
    try:
        result = call()
        return result, _OPENED
    finally:
        _OPENED = None


def files_read(type, root, targets=None):
    """Every file under `root` a run reads: what the adapter opens (Python-level opens),
    the COLMAP model files pycolmap reads in C++, and the images of every view, which the
    stages read."""
    root = Path(root).resolve()
    ds, opened = opened_while(lambda: load_dataset("d", type, root, targets))
    images = {"reference": {ds.image_root / v.name for v in ds.references},
              "queries": {ds.image_root / v.name for vs in (*ds.queries.values(), *ds.training_pool.values()) for v in vs}}
    model = root / MODEL_V1_1
    if type != "robotcar" and has_model(model):
        opened += [p for n in MODEL_FILES for p in model.glob(f"{n}.*")]
    return {p for p in opened if root in p.parents}, images


def check_cover(type, root, targets=None):
    root = Path(root).resolve()
    parts = {part: {root / n for n in names} for part, names in manifest_files(type, root).items()}
    opened, images = files_read(type, root, targets)
    assert opened, "the adapter opened no file: the audit hook saw nothing"
    missing = opened - parts["reference"] - parts["queries"]
    assert not missing, f"read but in no part: {sorted(map(str, missing))}"
    for part in PARTS:
        assert images[part] <= parts[part], f"{part} images missing from the {part} part: {sorted(map(str, images[part] - parts[part]))[:5]}"
    return parts, opened


def test_parts_cover_every_file_the_aachen_adapter_reads(tmp_path):
    write_aachen_layout(tmp_path)
    parts, opened = check_cover("aachen", tmp_path, ["night"])
    root = tmp_path.resolve()
    assert {root / "queries" / "night_time_queries_with_intrinsics.txt", root / "ground_truth" / "night.txt"} <= opened
    assert {root / MODEL_V1_1 / "images.bin", root / MODEL_V1_1 / "cameras.bin"} <= parts["reference"]
    assert not parts["reference"] & parts["queries"]


def test_aachen_v1_1_sequences_are_reference_images_and_other_files_are_not_listed(tmp_path):
    write_aachen_layout(tmp_path)
    seq = tmp_path / "images_upright" / "sequences" / "gopro3_undistorted" / "frame_001.png"
    seq.parent.mkdir(parents=True)
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(seq)
    (tmp_path / "images_upright" / "db" / "notes.txt").write_text("not an image")
    (tmp_path / "3D-models" / "aachen_v_1_1" / "project.ini").write_text("not read")
    parts = manifest_files("aachen", tmp_path)
    assert "images_upright/sequences/gopro3_undistorted/frame_001.png" in parts["reference"]
    assert not any(n.endswith(("notes.txt", "project.ini")) for p in parts.values() for n in p)
    assert all(not n.startswith("images_upright/query/") for n in parts["reference"])


def test_parts_cover_the_real_aachen_v1_0_sample():
    root = shared_data("aachen_v1_0_sample")
    parts, opened = check_cover("aachen", root, ["day"])
    assert root.resolve() / "3D-models" / "aachen_cvpr2018_db.nvm" in opened  # the NVM model, read by Python
    assert len(parts["reference"]) == 4 and len(parts["queries"]) == 5  # 3 db images + NVM; 4 day queries + intrinsics


@pytest.mark.parametrize("v2", [True, False])
def test_parts_cover_every_file_the_robotcar_adapter_reads(tmp_path, v2):
    write_robotcar(tmp_path, v2=v2)
    parts, opened = check_cover("robotcar", tmp_path, ["night"])
    root = tmp_path.resolve()
    intrinsics = {root / "intrinsics" / f"{c}_intrinsics.txt" for c in ("left", "rear", "right")}
    assert intrinsics | {root / "3D-models" / "all-merged" / "all.nvm"} <= opened
    assert intrinsics <= parts["reference"] and intrinsics <= parts["queries"]  # both sides' intrinsics
    assert (root / "robotcar_v2_train.txt" in parts["queries"]) == v2 and (root / "robotcar_v2_test.txt" in parts["queries"]) == v2
    assert all("overcast-reference" not in str(p) for p in parts["queries"] - intrinsics)


def test_parts_cover_every_file_of_a_synthetic_dataset(tmp_path):
    root = generate(tmp_path / "demo", {"preset": "tiny", "num_reference": 3, "num_day_queries": 1, "num_night_queries": 2,
                                        "texture_px_per_m": 24, "workers": 1})
    check_cover("synthetic", root, ["night"])
    assert all(not n.startswith("depth/") for p in manifest_files("synthetic", root).values() for n in p)  # tests only read it


def test_listing_opens_no_file(tmp_path):
    """By layout only: nothing is parsed (Aachen's model files are large), in stat mode
    nothing is even opened."""
    write_aachen_layout(tmp_path)
    _, opened = opened_while(lambda: [fingerprint("aachen", tmp_path, p, "stat") for p in PARTS])
    assert not [p for p in opened if tmp_path.resolve() in p.parents]
    _, opened = opened_while(lambda: fingerprint("aachen", tmp_path, "reference", "content"))
    assert {p for p in opened if tmp_path.resolve() in p.parents} == {tmp_path.resolve() / n for n in manifest_files("aachen", tmp_path)["reference"]}


def _prints(root):
    return {(part, mode): fingerprint("aachen", root, part, mode) for part in PARTS for mode in ("stat", "content")}


def _changed(before, after):
    return {key for key in before if before[key] != after[key]}


def test_fingerprint_follows_size_mtime_and_content_and_nothing_else(tmp_path):
    write_aachen_layout(tmp_path)
    db = tmp_path / "images_upright" / "db" / "1001.jpg"
    query = tmp_path / "images_upright" / "query" / "night" / "nexus5x" / "IMG_002.jpg"
    prints = _prints(tmp_path)
    assert _prints(tmp_path) == prints  # nothing changed
    (tmp_path / "images_upright" / "db" / "notes.txt").write_text("no stage reads it")
    assert _prints(tmp_path) == prints

    st = db.stat()  # the same bytes written again: a new mtime
    db.write_bytes(db.read_bytes())
    os.utime(db, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    after = _prints(tmp_path)
    assert _changed(prints, after) == {("reference", "stat")}
    prints = after

    data = bytearray(query.read_bytes())  # other bytes, same size and mtime: only content sees it
    st = query.stat()
    data[len(data) // 2] ^= 0xFF
    query.write_bytes(bytes(data))
    os.utime(query, ns=(st.st_atime_ns, st.st_mtime_ns))
    after = _prints(tmp_path)
    assert _changed(prints, after) == {("queries", "content")}
    prints = after

    query.write_bytes(bytes(data) + b"\0")  # one byte more (size and mtime)
    after = _prints(tmp_path)
    assert _changed(prints, after) == {("queries", "stat"), ("queries", "content")}
    prints = after

    shutil.copy(db, db.with_name("1099.jpg"))  # an added image
    after = _prints(tmp_path)
    assert _changed(prints, after) == {("reference", "stat"), ("reference", "content")}
    prints = after

    (tmp_path / "ground_truth" / "day.txt").unlink()  # a removed file
    assert _changed(prints, _prints(tmp_path)) == {("queries", "stat"), ("queries", "content")}


def test_manifest_csv_lists_the_part_and_is_written_atomically(tmp_path):
    root = tmp_path / "aachen"
    write_aachen_layout(root)
    out = tmp_path / "results" / "manifest"
    for mode in ("stat", "content"):
        path = write_manifest("aachen", root, "queries", mode, out / f"queries-{mode}.csv")
        rows = read_manifest(path)
        assert [r["path"] for r in rows] == manifest_files("aachen", root)["queries"]
        first = root / rows[0]["path"]
        assert (rows[0]["size"], rows[0]["mtime_ns"]) == (first.stat().st_size, first.stat().st_mtime_ns)
        assert ("sha256" in rows[0]) == (mode == "content")
    assert sorted(p.name for p in out.iterdir()) == ["queries-content.csv", "queries-stat.csv"]  # no temporary left
    with pytest.raises(DatasetError, match=r"no reference files in the aachen layout; place the dataset as README.md's"):
        write_manifest("aachen", tmp_path / "empty", "reference", "stat", out / "reference.csv")
    with pytest.raises(ValueError, match=r"manifest must be one of \('stat', 'content'\)"):
        fingerprint("aachen", root, "queries", "mtime")


# ---------------------------------------------------------------- through Snakemake
#
# A user-placed dataset (type aachen: the layout written by the test, as a user unzips it)
# with every output of the tiny configuration present and up to date, then one file
# changed: the dry run's jobs show what a real run would redo. Outputs are placeholders
# (`--touch` records each job's metadata, params included), except the manifests, which
# run for real: their CSVs and fingerprints are the thing tested.

TARGETS = ["results/tiny/recall.csv", "results/tiny/validation.csv", "results/tiny/report/recall.md",
           "results/tiny/report/recall.png", "results/tiny/report/training_curves.png", "results/tiny/report/matches.png"]
REFERENCE_SIDE = {"reference_features", "reference_pairs", "reference_matches", "sfm", "vocabulary"}
QUERY_SIDE = {"split", "pretrained_query_features", "registration_features"}  # read query images and nothing of the reference side
BOTH = {"retrieval_pairs", "registration", "correspondences", "adapt", "localize", "evaluate", "report_training"}


def scheduled(work, cfg):
    """What a dry run towards TARGETS would do: rule -> number of jobs, and for each
    manifest job its part -> the reason Snakemake gives."""
    r = snakemake(work, cfg, *TARGETS)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    if "Nothing to be done" in out:
        return {}, {}
    lines = out.splitlines()
    jobs = {}
    for line in lines[lines.index(next(l for l in lines if l.split() == ["job", "count"])) + 2:]:  # the job stats table
        rule, count = line.split()
        if rule == "total":
            assert int(count) == sum(jobs.values())
            break
        jobs[rule] = int(count)
    manifests = {}
    for block in re.split(r"\n(?=(?:local)?rule \w+:\n)", out):
        if block.startswith(("rule manifest:", "localrule manifest:")):
            fields = dict(line.strip().split(": ", 1) for line in block.splitlines()[1:] if ": " in line)
            manifests[fields["wildcards"].split("part=")[1]] = fields["reason"]
    return jobs, manifests


@pytest.fixture(scope="module")
def up_to_date(tmp_path_factory):
    work = tmp_path_factory.mktemp("placed")
    write_aachen_layout(work / "datasets" / "tiny", n_db=6, n_night=12)
    config = tiny_config()
    config["datasets"]["tiny"] = {k: v for k, v in config["datasets"]["tiny"].items() if k != "synthetic"} | {"type": "aachen"}
    cfg = write_config(work / "config.yaml", config)
    r = snakemake(work, cfg, "results/tiny/manifest/reference.csv", "results/tiny/manifest/queries.csv", dry_run=False)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    r = snakemake(work, cfg, *TARGETS, "--summary", dry_run=False)  # lists the DAG's files, runs nothing
    assert r.returncode == 0, r.stderr[-2000:]
    old = (work / "results" / "tiny" / "manifest" / "queries.csv").stat().st_mtime - 3600
    for line in r.stdout.splitlines()[1:]:
        name, _, rule, *_ = line.split("\t")
        assert _, f"not a summary line: {line!r}"
        path = work / name
        if not path.exists():
            path.mkdir(parents=True) if rule == "sfm" else (path.parent.mkdir(parents=True, exist_ok=True), path.touch())
            os.utime(path, (old, old))  # older than the manifests: `--touch` then touches (and records) every job
    r = snakemake(work, cfg, *TARGETS, "--touch", dry_run=False)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return work


@pytest.fixture
def placed(up_to_date, tmp_path):
    work = shutil.copytree(up_to_date, tmp_path / "work", symlinks=True)  # mtimes kept (copy2)
    return work, work / "config.yaml", work / "datasets" / "tiny" / "images_upright"


def test_a_placed_dataset_left_alone_reruns_nothing(placed):
    work, cfg, _ = placed
    assert scheduled(work, cfg) == ({}, {})


def rewrite_same_bytes(image):
    data = image.read_bytes()
    image.unlink()
    image.write_bytes(data)
    st = image.stat()
    os.utime(image, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a second later, whatever the clock's resolution


def replace_image(image):
    rng = np.random.default_rng(1)
    w, h = Image.open(image).size
    Image.fromarray(rng.integers(0, 255, (h, w, 3), dtype=np.uint8)).save(image)


def add_reference_image(images):
    shutil.copy(images / "db" / "1001.jpg", images / "db" / "1099.jpg")


@pytest.mark.parametrize("change", [
    lambda images: rewrite_same_bytes(images / "db" / "1002.jpg"),
    lambda images: replace_image(images / "db" / "1002.jpg"),
    add_reference_image,
], ids=["rewritten-same-bytes", "replaced", "added"])
def test_a_repaired_reference_image_reruns_the_reference_side(placed, change):
    work, cfg, images = placed
    change(images)
    jobs, manifests = scheduled(work, cfg)
    assert list(manifests) == ["reference"] and "Params have changed" in manifests["reference"]  # the fingerprint
    assert jobs["reference_features"] == 2 and jobs["sfm"] == 2  # xfeat and sift
    assert REFERENCE_SIDE | BOTH <= set(jobs)
    assert not QUERY_SIDE & set(jobs), f"query-side jobs rerun: {QUERY_SIDE & set(jobs)}"


def test_a_replaced_query_image_reruns_the_query_side_and_not_sfm(placed):
    work, cfg, images = placed
    replace_image(images / "query" / "night" / "nexus5x" / "IMG_003.jpg")
    jobs, manifests = scheduled(work, cfg)
    assert list(manifests) == ["queries"] and "Params have changed" in manifests["queries"]
    assert QUERY_SIDE | BOTH <= set(jobs)  # retrieval_pairs: the pretrained query features change
    assert not REFERENCE_SIDE & set(jobs), f"reference-side jobs rerun: {REFERENCE_SIDE & set(jobs)}"


def test_content_mode_ignores_a_rewrite_with_the_same_bytes(placed):
    """With `manifest: content` only a change of bytes reruns (each DAG build reads every file)."""
    work, cfg, images = placed
    config = yaml.safe_load(cfg.read_text()) | {"manifest": "content"}
    content = write_config(work / "content.yaml", config)
    r = snakemake(work, content, *TARGETS, "--touch", dry_run=False)  # the new mode's fingerprints recorded
    assert r.returncode == 0, r.stderr[-2000:]
    rewrite_same_bytes(images / "db" / "1002.jpg")
    assert scheduled(work, content) == ({}, {})
    replace_image(images / "db" / "1002.jpg")
    jobs, manifests = scheduled(work, content)
    assert list(manifests) == ["reference"] and "sfm" in jobs
