"""The same bits on every x86-64 machine (adaptloc.reproducibility): the CPU libraries'
vector-unit caps and fixed threads per stage.

The end-to-end test runs the tiny DAG as another machine would, beside the session's run
(tiny_run: this machine's own CPUs at --cores 4, the default `cpu_isa: avx2`): an AVX2-only CPU
(emulated here with the libraries' own caps, which is what such a CPU picks by itself, and
`cpu_isa: native`, so the pipeline adds nothing) with one core and Snakemake's --cores 1,
which grants every 2-thread rule one thread.
Every file must be the same bytes (benchmarks/same_outputs.py). Without the caps the same
comparison finds the dataset, the features, the models and the poses different on an
AVX-512 machine (docs/results.md); on a CPU without AVX-512 both runs are AVX2 and the test
checks the threads alone.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from adaptloc import reproducibility

from .workflow import PROJECT, snakemake, tiny_config, write_config

TARGETS = ("results/tiny/pretrained/recall.csv", "results/tiny/ours/recall.csv")


AVX2_CPU = {"sse4_2", "avx", "avx2", "fma"}
AVX512_CPU = AVX2_CPU | {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx512_vnni"}


def test_the_avx2_cap_names_each_librarys_own_control(monkeypatch):
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: AVX512_CPU)
    controls = reproducibility.environment("avx2")
    assert controls["ATEN_CPU_CAPABILITY"] == "avx2" and controls["ONEDNN_MAX_CPU_ISA"] == "AVX2"
    assert controls["MKL_CBWR"] == "AVX2" and controls["OPENBLAS_CORETYPE"] == "Haswell"
    assert "X86_V4" in controls["NPY_DISABLE_CPU_FEATURES"].split()
    assert controls["OPENCV_IPP"] == "avx2"  # OpenCV's IPP has AVX-512 kernels of its own
    assert controls["OPENCV_CPU_DISABLE"].split(",") == ["AVX512-COMMON", "AVX512-SKX", "AVX512-CLX"]
    assert reproducibility.environment("native") == {}
    with pytest.raises(ValueError, match="cpu_isa must be one of"):
        reproducibility.environment("avx512")


def test_avx_vnni_is_capped_where_an_avx2_cpu_has_it(monkeypatch):
    """Some AVX2 CPUs have AVX-VNNI and others lack it, and OpenCV dispatches code for it."""
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: AVX2_CPU | {"avx_vnni"})
    assert reproducibility.environment("avx2")["OPENCV_CPU_DISABLE"] == "AVX_VNNI"
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: AVX2_CPU)
    assert "OPENCV_CPU_DISABLE" not in reproducibility.environment("avx2")  # OpenCV warns of features a CPU lacks


def test_a_cpu_without_avx2_is_never_told_to_run_avx2_code(monkeypatch):
    """OpenBLAS's Haswell kernels are an illegal instruction on a CPU without AVX2."""
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: {"sse4_2", "avx"})
    controls = reproducibility.environment("avx2")
    assert "OPENBLAS_CORETYPE" not in controls and "MKL_CBWR" not in controls
    assert controls["ATEN_CPU_CAPABILITY"] == "avx2"  # an upper bound: each library takes the lower of it and the CPU


def test_no_library_computes_otherwise_than_the_cap_asks():
    """Each library asked, in a process with the environment every job gets, what it
    dispatches to (torch's capability, oneDNN's ISA line, MKL's code path and branch,
    numpy's dispatch targets, OpenCV's enabled features and IPP library, OpenBLAS's
    kernels): nothing beyond AVX2. On a CPU with AVX-512 this fails for any library whose
    control is missing or ignored."""
    code = ("import json, adaptloc.reproducibility as r; r.apply('avx2'); rep = r.dispatch_report(); "
            "print(json.dumps([rep, r.off_cap(rep)]))")
    env = {k: v for k, v in os.environ.items() if k not in reproducibility.VARIABLES and k != "ADAPTLOC_CPU_ISA"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    report, off = json.loads(out.stdout.splitlines()[-1])
    assert report["torch"] and report["onednn"] and report["mkl"] and report["ipp"], report  # each library answered
    assert off == [], report


def test_what_computes_otherwise_is_named_library_by_library():
    capped = dict(torch="AVX2", onednn="Intel AVX2", mkl="Intel(R) 64 architecture Intel(R) Architecture processors",
                  mkl_cnr="AUTO", vendor="AuthenticAMD", numpy=[], opencv=["SSE4.1", "AVX", "AVX2"],
                  ipp="ippIP AVX2 (l9) 2026.1.0", openblas=["Haswell"])
    assert reproducibility.off_cap(capped) == []
    native = dict(torch="AVX512", onednn="Intel AVX-512 with Intel DL Boost",
                  mkl="Intel(R) Advanced Vector Extensions 512 (Intel(R) AVX-512) enabled processors", mkl_cnr="OFF",
                  vendor="GenuineIntel", numpy=["X86_V4"], opencv=["AVX2", "AVX_VNNI", "AVX512-SKX"],
                  ipp="ippIP AVX-512F/CD/BW/DQ/VL (k0) 2026.1.0", openblas=["SkylakeX"])
    named = reproducibility.off_cap(native)
    assert [line.split(":")[0] for line in named] == ["torch's kernels", "oneDNN", "MKL", "numpy", "OpenCV", "OpenCV's IPP",
                                                      "OpenBLAS"], named
    assert reproducibility.off_cap(capped | dict(vendor="GenuineIntel", mkl_cnr="AUTO")) != []  # Intel obeys MKL_CBWR


def test_numpy_dispatching_past_the_cap_is_named(monkeypatch):
    """numpy before 2.4 names its features otherwise, so NPY_DISABLE_CPU_FEATURES would
    not cap it: the check asks numpy itself."""
    import numpy  # noqa: F401  (loaded: the check looks at loaded libraries)

    monkeypatch.setenv("ADAPTLOC_CPU_ISA", "avx2")
    monkeypatch.setattr(reproducibility, "_numpy_beyond_avx2", lambda: ["X86_V4"])
    assert any("numpy" in w and "X86_V4" in w for w in reproducibility.ignored_controls())


def test_a_process_under_the_cap_reports_avx2_and_one_thread(tmp_path):
    """What the libraries themselves say they use, in a process started with the
    environment `apply` gives (torch reads it when it loads)."""
    probe = ("import adaptloc.reproducibility as r; r.apply('avx2'); import subprocess, sys; "
             "print(subprocess.run([sys.executable, '-c', 'import torch; print(torch.backends.cpu.get_cpu_capability(), "
             "torch.get_num_threads())'], capture_output=True, text=True).stdout)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    capability, threads = out.stdout.split()
    assert capability in ("AVX2", "DEFAULT") and threads == "1", out.stdout  # DEFAULT: a CPU without AVX2


def test_a_library_loaded_before_the_cap_is_named():
    """torch and numpy loaded first, the cap set afterwards: on an AVX-512 CPU both still
    compute with AVX-512 kernels, and the check names them; under the cap, nothing."""
    late = ("import torch, numpy, os, adaptloc.reproducibility as r; os.environ['ADAPTLOC_CPU_ISA'] = 'avx2'; "
            "print(len(r.ignored_controls()), torch.backends.cpu.get_cpu_capability())")
    early = "import adaptloc.reproducibility as r; r.run_under('avx2'); import torch, numpy; print(len(r.ignored_controls()))"
    env = {k: v for k, v in os.environ.items() if k not in reproducibility.VARIABLES and k != "ADAPTLOC_CPU_ISA"}
    out = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env) for code in (late, early)]
    assert all(o.returncode == 0 for o in out), [o.stderr for o in out]
    named, capability = out[0].stdout.split()
    assert int(named) >= (capability == "AVX512"), out[0].stdout
    assert out[1].stdout.split() == ["0"], out[1].stdout


def test_the_caveat_says_when_numbers_may_differ(monkeypatch):
    monkeypatch.delenv("ADAPTLOC_CPU_ISA", raising=False)
    assert "not applied" in reproducibility.caveat()
    monkeypatch.setenv("ADAPTLOC_CPU_ISA", "native")
    assert "native" in reproducibility.caveat()
    monkeypatch.setenv("ADAPTLOC_CPU_ISA", "avx2")
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: {"sse4_2", "avx"})
    monkeypatch.setattr(reproducibility.platform, "machine", lambda: "x86_64")
    assert "no AVX2" in reproducibility.caveat()
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: {"avx", "avx2", "fma"})
    assert reproducibility.caveat() is None
    monkeypatch.setattr(reproducibility.platform, "machine", lambda: "aarch64")
    assert "not x86-64" in reproducibility.caveat()


def test_a_job_computes_with_its_rules_threads_whatever_snakemake_grants(monkeypatch, caplog):
    """At --cores 1 Snakemake grants a 2-thread rule one thread; one thread rounds otherwise
    than two, so the stage takes the rule's own count."""
    from types import SimpleNamespace

    monkeypatch.delenv(reproducibility.RULE_THREADS, raising=False)
    assert reproducibility.declare_threads({"query_matches": 2, "adapt": 1, "per_job": lambda w: 1}) == \
        {"adapt": 1, "query_matches": 2}
    with caplog.at_level("INFO", logger="adaptloc"):
        assert reproducibility.job_threads(SimpleNamespace(rule="query_matches", threads=1)) == 2
    assert "granted 1 of rule query_matches's 2 threads" in caplog.text
    assert reproducibility.job_threads(SimpleNamespace(rule="adapt", threads=1)) == 1
    assert reproducibility.job_threads(SimpleNamespace(rule="not_declared", threads=3)) == 3


def test_changing_cpu_isa_reruns_nothing(tiny_run):
    work, _ = tiny_run
    cfg = write_config(work / "native.yaml", tiny_config() | {"cpu_isa": "native"})
    r = snakemake(work, cfg, "all")
    assert r.returncode == 0, r.stderr
    assert "Nothing to be done" in r.stdout + r.stderr, (r.stdout + r.stderr)[-3000:]


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs os.sched_setaffinity to run on one core")
def test_an_avx2_machine_with_one_core_computes_the_same_bits(tiny_run, tmp_path):
    local, _ = tiny_run
    work = tmp_path / "avx2-one-core"
    cfg = write_config(tmp_path / "native.yaml", tiny_config() | {"cpu_isa": "native"})
    emulated = reproducibility.environment("avx2")  # what an AVX2-only CPU's libraries pick by themselves
    # --cores 1: Snakemake grants each 2-thread rule one core, and the stage still computes with its 2 threads
    r = snakemake(work, cfg, *TARGETS, dry_run=False, timeout=1200, cores=1, env=emulated,
                  cpus={min(os.sched_getaffinity(0))})
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for part in ("datasets", "results"):
        same = subprocess.run([sys.executable, PROJECT / "benchmarks" / "same_outputs.py", work / part, local / part],
                              capture_output=True, text=True, timeout=600)
        assert same.returncode == 0, same.stdout[-4000:] + same.stderr[-2000:]
