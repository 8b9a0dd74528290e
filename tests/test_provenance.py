"""How an output was made (adaptloc.provenance): recorded in every HDF5 file and checkpoint
the pipeline writes, and read back from them by the reports, so that a report describes
the jobs that made its numbers and names the files of a results folder made otherwise."""
from __future__ import annotations

import json

import h5py
import torch

from adaptloc import provenance
from adaptloc.io.h5 import atomic_h5
from adaptloc.training import save_trainable


def _h5(path, monkeypatch, **environment):
    for key, value in environment.items():
        monkeypatch.setenv(key, value)
    with atomic_h5(path, {"stage": "test"}) as f:
        f.create_dataset("x", data=[1, 2, 3])
    return path


def test_every_file_records_how_it_was_made(tmp_path, monkeypatch):
    path = _h5(tmp_path / "features.h5", monkeypatch, ADAPTLOC_CPU_ISA="avx2")
    with h5py.File(path) as f:
        made = json.loads(f.attrs["made_with"])
    assert made["cpu_isa"] == "avx2"
    assert made["device"] and made["commit"] and made["cpu"] and made["vector_unit"]
    save_trainable(tmp_path / "model.pt", "xfeat", {"w": torch.zeros(1)}, {"step": 0})
    assert provenance.read(tmp_path / "model.pt")["cpu_isa"] == "avx2"


def test_a_gathered_file_keeps_its_shards_provenance(tmp_path, monkeypatch):
    monkeypatch.setenv("ADAPTLOC_CPU_ISA", "avx2")
    shard = {"made_with": json.dumps(dict(provenance.made_with(), cpu_isa="native"))}
    with atomic_h5(tmp_path / "gathered.h5", shard):
        pass
    assert provenance.read(tmp_path / "gathered.h5")["cpu_isa"] == "native"


def test_a_report_says_how_its_numbers_were_made_and_what_was_made_otherwise(tmp_path, monkeypatch):
    a = _h5(tmp_path / "a.h5", monkeypatch, ADAPTLOC_CPU_ISA="avx2")
    b = _h5(tmp_path / "b.h5", monkeypatch, ADAPTLOC_CPU_ISA="avx2")
    line, notes = provenance.summarize([a, b])
    assert line.startswith("Made with: cpu_isa avx2, ") and "of 2 inputs" not in line
    assert not [n for n in notes if "mixes" in n]
    c = _h5(tmp_path / "c.h5", monkeypatch, ADAPTLOC_CPU_ISA="native")
    line, notes = provenance.summarize([a, b, c])
    assert "cpu_isa avx2" in line and "(2 of 3 inputs)" in line
    mixed = [n for n in notes if "mixes files made otherwise" in n]
    assert mixed and str(c) in mixed[0] and "cpu_isa native" in mixed[0]
    assert any("cpu_isa is native" in n for n in notes)  # that job's own caveat, not the report job's


def test_a_gpu_and_files_of_an_older_version_are_named(tmp_path, monkeypatch):
    monkeypatch.setenv("ADAPTLOC_CPU_ISA", "avx2")
    monkeypatch.setitem(provenance._RUN, "device", "cuda:0 (NVIDIA H100)")
    gpu = _h5(tmp_path / "gpu.h5", monkeypatch)
    with h5py.File(tmp_path / "old.h5", "w") as f:
        f.attrs["stage"] = "features"
    line, notes = provenance.summarize([gpu, tmp_path / "old.h5"])
    assert "device cuda:0 (NVIDIA H100)" in line
    assert any("GPU" in n for n in notes) and any("1 of 2 inputs record nothing" in n for n in notes)
