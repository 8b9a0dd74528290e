"""Real training killed (SIGKILL) mid-way leaves nothing at the output path that a rerun
would take for a result or reuse, and the rerun trains the same network, bit for bit, and
writes the same log as an uninterrupted run."""
import os
import subprocess
import sys

import pandas as pd
import pytest
import torch

from .fixtures import kill_at_marker
from .workflow import PROJECT

# The child trains the tiny known-answer pair (tests/fixtures.py) with the real `train`, on
# one thread as the rules do, and stops at `stage` (announcing it in a file) so that the kill
# lands at a known point: "training" after optimiser step STOP_STEP (validations at 0, 2,
# 4, 6: the best network so far is in memory only), "checkpoint" once the checkpoint's
# temporary file is written and before it is renamed to model.pt.
STEPS, STOP_STEP = 6, 3
CHILD = r"""
import sys, time
from pathlib import Path
import numpy, torch
from torch.optim.optimizer import register_optimizer_step_post_hook
stage, marker, out, project = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4]
sys.path.insert(0, project)
from adaptloc import training
from adaptloc.training import train
from tests.fixtures import tiny_training_setup, training_options

torch.set_num_threads(1)

def stop():
    marker.write_text(stage)
    time.sleep(600)

steps = []
def after_step(optimizer, args, kwargs):
    steps.append(1)
    if stage == "training" and len(steps) == STOP_STEP:
        stop()
register_optimizer_step_post_hook(after_step)

real_save = torch.save
def save(obj, f, *a, **k):
    real_save(obj, f, *a, **k)
    if stage == "checkpoint":
        stop()
training.torch.save = save

backbone, cache, pair = tiny_training_setup()
opts = training_options(lr=1e-3, steps=STEPS, batch_size=1, val_every=2, max_correspondences=128, max_detections=256,
                        select_by="loss", score_weights="detached")
train(backbone, [pair], [pair], cache, {"corres": 1.0, "softmatch": 0.5}, opts, out / "model.pt", out / "training_log.csv")
""".replace("STOP_STEP", str(STOP_STEP)).replace("STEPS", str(STEPS))


def run_child(stage, out, marker):
    return subprocess.Popen([sys.executable, "-c", CHILD, stage, str(marker), str(out), str(PROJECT)], env=dict(os.environ))


def train_to_completion(out, tmp_path):
    child = run_child("none", out, tmp_path / "never")
    assert child.wait(timeout=300) == 0
    return read_run(out)


def read_run(out):
    """The checkpoint (state dict and metadata) and the log without its wall-clock column."""
    ckpt = torch.load(out / "model.pt", map_location="cpu", weights_only=True)
    log = pd.read_csv(out / "training_log.csv").drop(columns="wall_time_s")
    return ckpt.pop("state_dict"), ckpt, log


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    d = tmp_path_factory.mktemp("uninterrupted")
    out = d / "adaptation"
    out.mkdir()
    return train_to_completion(out, d)


@pytest.mark.parametrize("stage", ["training", "checkpoint"])
def test_killed_training_leaves_no_model_and_reruns_identically(uninterrupted, tmp_path, stage):
    out = tmp_path / "adaptation"
    out.mkdir()  # as Snakemake makes an output's folder before the job starts
    marker = tmp_path / "stopped"
    kill_at_marker(run_child(stage, out, marker), marker, f"training ({stage})", timeout=300)
    left = sorted(p.name for p in out.iterdir())
    assert "model.pt" not in left and "training_log.csv" not in left
    # Mid-training nothing is on disk; killed while saving, only the checkpoint's temporary,
    # which the next run writes afresh (never reads) and renames.
    assert left == ([] if stage == "training" else ["model.pt.tmp"])

    state, meta, log = train_to_completion(out, tmp_path)
    assert sorted(p.name for p in out.iterdir()) == ["model.pt", "training_log.csv"]
    want_state, want_meta, want_log = uninterrupted
    assert state.keys() == want_state.keys() and all(torch.equal(state[k], want_state[k]) for k in state)
    assert meta == want_meta and meta["step"] > 0  # a trained network, not the starting one
    pd.testing.assert_frame_equal(log, want_log)
    assert log[log.split == "train"].step.tolist() == list(range(1, STEPS + 1))
