"""A real SfM run killed (SIGKILL) mid-way leaves nothing behind once it is run again, and
the rerun writes the same bytes as an uninterrupted run."""
import os
import pickle
import subprocess
import sys

import pytest

from adaptloc.matching import match_features
from adaptloc.pairs import pairs_from_poses
from adaptloc.sfm import triangulate_model

from .fixtures import kill_at_marker, pipeline_options, write_point_scene

# The child runs the real triangulate_model and stops at `stage` (announcing it in a file)
# so that the kill lands at a known point: "database" half-way through filling the COLMAP
# database, "model" after triangulation, before the model is moved into place.
CHILD = r"""
import numpy, pickle, sys, time
from pathlib import Path
import pycolmap
from adaptloc import sfm

stage, marker, args = sys.argv[1], Path(sys.argv[2]), pickle.loads(Path(sys.argv[3]).read_bytes())

def stop():
    marker.write_text(stage)
    time.sleep(600)

calls = []
real_read_matches, real_triangulate = sfm.read_matches, pycolmap.triangulate_points

def read_matches(*a, **k):
    calls.append(1)
    if stage == "database" and len(calls) == 5:
        stop()
    return real_read_matches(*a, **k)

def triangulate_points(*a, **k):
    rec = real_triangulate(*a, **k)
    if stage == "model":
        stop()
    return rec

sfm.read_matches, pycolmap.triangulate_points = read_matches, triangulate_points
sfm.triangulate_model(**args)
"""


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("sfm_inputs")
    scene = write_point_scene(d, n_points=1500)
    pairs = pairs_from_poses(scene["views"], **pipeline_options("pairs", num_pairs=4, depth_range=(5.0, 20.0)))
    match_features(d / "features.h5", pairs, d / "matches.h5")
    (d / "images").mkdir()
    return dict(views=scene["views"], image_root=d / "images", features_path=d / "features.h5",
                matches_path=d / "matches.h5", pairs=pairs, **pipeline_options("sfm", min_points=100))


@pytest.fixture(scope="module")
def uninterrupted(inputs, tmp_path_factory):
    out = triangulate_model(**inputs, output=tmp_path_factory.mktemp("reference") / "sfm")
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


@pytest.mark.parametrize("stage", ["database", "model"])
def test_killed_sfm_leaves_nothing_and_reruns_identically(inputs, uninterrupted, tmp_path, stage):
    out_dir = tmp_path / "results"
    out_dir.mkdir()  # as Snakemake makes an output's folder before the job starts
    output = out_dir / "sfm"
    args = tmp_path / "args.pkl"
    args.write_bytes(pickle.dumps({**inputs, "output": output}))
    marker = tmp_path / "stopped"
    child = subprocess.Popen([sys.executable, "-c", CHILD, stage, str(marker), str(args)], env=dict(os.environ))
    kill_at_marker(child, marker, f"the SfM run ({stage})", timeout=120)
    left = sorted(p.name for p in out_dir.iterdir())
    assert left and "sfm" not in left  # the kill left temporaries, and no half model as the output

    triangulate_model(**inputs, output=output)
    assert sorted(p.name for p in out_dir.iterdir()) == ["sfm"]
    assert {p.name: p.read_bytes() for p in sorted(output.iterdir())} == uninterrupted
