"""The same bits on every x86-64 machine: the CPU libraries' own reproducibility controls.

Each numerical library the pipeline runs picks, when it loads, code for the vector unit
of the CPU under it, and AVX-512 code rounds differently from AVX2 code: torch's own
kernels (ATen), its convolutions (oneDNN) and BLAS (MKL), numpy's loops, the OpenBLAS
under numpy and scikit-learn, OpenCV's loops. Measured on the demo, that moved recall by
3.5 points between two machines (docs/results.md, "The same table on every machine").
Every one of these libraries has a documented control that caps the instruction set it
dispatches to; `environment("avx2")` gives them, read once when each library loads, so
they must be in the environment before the process imports it: the Snakefile sets them for
every job it starts (`apply`), and a process of one's own calls `apply` first thing.

The cap is AVX2 (with FMA): what every x86-64 CPU of the last decade has, so that such a
machine computes what an AVX-512 machine computes under the cap. The other half of the
same bits is a fixed number of threads per stage (a reduction split over two threads
rounds differently from one): `fix_threads`, with each rule's own count (`job_threads`).

`dispatch_report` asks each library what it dispatches to (python -m
adaptloc.reproducibility prints it); `off_cap` names what computes otherwise than the cap asks. One
library does not obey on every CPU: MKL honours MKL_CBWR's instruction-set branches on
Intel CPUs only and runs its own choice elsewhere (docs/design.md, "The same bits on every
machine"; its size on the matcher: benchmarks/mkl_branch.md).
"""
from __future__ import annotations

import os
import platform
import re
import sys
from pathlib import Path

from . import logger

# name -> environment variables (each library's documented control).
CONTROLS: dict[str, dict[str, str]] = {
    "avx2": {
        "ATEN_CPU_CAPABILITY": "avx2",         # torch's own kernels (reductions, softmax, ...)
        "ONEDNN_MAX_CPU_ISA": "AVX2",          # torch's convolutions (oneDNN)
        "MKL_CBWR": "AVX2",                    # torch's BLAS: MKL's conditional numerical reproducibility
        "OPENBLAS_CORETYPE": "Haswell",        # numpy's and scikit-learn's BLAS: Haswell = AVX2 + FMA kernels
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy >= 2.4's loops: the AVX-512 groups off
        "OPENCV_IPP": "avx2",                  # OpenCV's bundled Intel IPP (it has AVX-512 kernels)
    },
    "native": {},
}
ISAS = tuple(CONTROLS)
# Every variable a cap may set (to clear them all, as on a machine that never set one).
VARIABLES = (*CONTROLS["avx2"], "OPENCV_CPU_DISABLE")
# Controls that name AVX2 code, which a CPU without AVX2 cannot run (OpenBLAS's Haswell
# kernels are an illegal instruction there): left out on such a CPU, whose numbers differ anyway.
NEEDS_AVX2 = ("MKL_CBWR", "OPENBLAS_CORETYPE")
# OpenCV's dispatched code beyond AVX2 (OPENCV_CPU_DISABLE names) -> the CPU flags each needs:
# only those the CPU has are named (OpenCV complains of any other). AVX-VNNI is an AVX2-class
# extension that some AVX2 CPUs have and others lack.
_SKX = {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}
OPENCV_BEYOND_AVX2 = {
    "AVX_VNNI": {"avx_vnni"},
    "AVX512-COMMON": {"avx512f", "avx512cd"},
    "AVX512-SKX": _SKX,
    "AVX512-CLX": _SKX | {"avx512_vnni"},
    "AVX512-CNL": _SKX | {"avx512ifma", "avx512vbmi"},
    "AVX512-ICL": _SKX | {"avx512ifma", "avx512vbmi", "avx512_vnni", "avx512_vbmi2", "avx512_bitalg", "avx512_vpopcntdq"},
}
# Threads of a job whose stage does not set its own (`fix_threads`): one, not the
# machine's core count, which every library would take by default.
DEFAULT_THREADS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def environment(isa: str) -> dict[str, str]:
    """The environment variables that cap the libraries at `isa` ('native': none)."""
    if isa not in CONTROLS:
        raise ValueError(f"cpu_isa must be one of {ISAS}, got {isa!r}")
    controls = dict(CONTROLS[isa])
    if not controls:
        return controls
    flags = _cpu_flags()
    if flags and not {"avx2", "fma"} <= flags:
        for key in NEEDS_AVX2:
            controls.pop(key)
    disabled = [name for name, needs in OPENCV_BEYOND_AVX2.items() if needs <= flags]
    if disabled:
        controls["OPENCV_CPU_DISABLE"] = ",".join(disabled)
    return controls


def apply(isa: str) -> dict[str, str]:
    """Put the controls of `isa` and one thread per library (`DEFAULT_THREADS`) in this
    process's environment, for the processes it starts and the libraries it has not
    loaded yet; returns them."""
    controls = environment(isa) | DEFAULT_THREADS
    os.environ.update(controls)
    os.environ["ADAPTLOC_CPU_ISA"] = isa
    return controls


def run_under(isa: str) -> None:
    """For a script of one's own (the benchmarks): restart this process under `isa`'s
    controls unless its environment has chosen already (ADAPTLOC_CPU_ISA set, e.g. by the
    Snakefile or a caller comparing ISAs). The libraries read the controls when they load,
    so the restart is what makes them count whatever was imported before."""
    if os.environ.get("ADAPTLOC_CPU_ISA"):
        return
    apply(isa)
    sys.stdout.flush()
    os.execv(sys.executable, [sys.executable, *sys.orig_argv[1:]])


RULE_THREADS = "ADAPTLOC_RULE_THREADS"  # the environment variable of declare_threads


def declare_threads(rules: dict) -> dict[str, int]:
    """The Snakefile, after its rules: each rule's declared threads (`threads:`), in the
    environment of the jobs it starts, for `job_threads`. Rules whose threads are computed
    per job are left out."""
    import json

    declared = {}
    for name, threads in rules.items():
        value = getattr(threads, "value", threads)  # Snakemake wraps it in a Resource
        if isinstance(value, int) and not isinstance(value, bool):
            declared[name] = value
    os.environ[RULE_THREADS] = json.dumps(declared, sort_keys=True)
    return declared


def job_threads(job) -> int:
    """The threads a Snakemake job's stage computes with: its rule's declared count
    (declare_threads), not the share of --cores Snakemake grants it. At --cores 1 a rule
    of 2 threads is granted one, and one thread rounds otherwise than two (other bits,
    docs/results.md): the stage runs its 2 threads on the one core, slower, and says so."""
    import json

    declared = json.loads(os.environ.get(RULE_THREADS, "{}")).get(getattr(job, "rule", None))
    if declared is None:
        return int(job.threads)
    if declared != job.threads:
        logger.info("Snakemake granted %d of rule %s's %d threads (--cores): computing with %d, so that the numbers do "
                    "not depend on --cores", job.threads, job.rule, declared, declared)
    return declared


def fix_threads(threads: int) -> None:
    """`threads` intra-op threads for torch, BLAS and OpenMP, whatever the machine's core
    count: a stage's numbers depend on its thread count, not on the machine's."""
    import torch
    from threadpoolctl import threadpool_limits

    os.environ.update({k: str(threads) for k in DEFAULT_THREADS})  # for the libraries loaded later
    torch.set_num_threads(threads)
    threadpool_limits(threads)  # those loaded already
    from .provenance import note_threads

    note_threads(threads)
    logger.info("%d intra-op thread%s (torch, BLAS, OpenMP)", threads, "" if threads == 1 else "s")
    for warning in ignored_controls():
        logger.warning("%s", warning)


WITHIN_CAP = ("AVX2", "DEFAULT", "NO AVX")  # torch's kernel levels at or below the cap


def ignored_controls() -> list[str]:
    """Libraries loaded in this process that report another vector unit than the cap
    (where they report one: torch's kernels, OpenBLAS)."""
    if os.environ.get("ADAPTLOC_CPU_ISA") != "avx2":
        return []
    out = []
    torch = sys.modules.get("torch")
    if torch is not None and torch.backends.cpu.get_cpu_capability() not in WITHIN_CAP:
        out.append(f"torch computes with {torch.backends.cpu.get_cpu_capability()} despite ATEN_CPU_CAPABILITY=avx2 "
                   "(was torch imported before the cap was set?): numbers may differ from another machine's")
    from threadpoolctl import threadpool_info

    for lib in threadpool_info():
        if lib.get("internal_api") == "openblas" and lib.get("architecture") not in (None, "Haswell", "Prescott", "Nehalem", "Sandybridge"):
            out.append(f"OpenBLAS ({lib['filepath']}) uses {lib['architecture']} kernels despite OPENBLAS_CORETYPE=Haswell: "
                       "numbers may differ from another machine's")
    numpy = sys.modules.get("numpy")
    if numpy is not None:
        beyond = _numpy_beyond_avx2()
        if beyond:
            out.append(f"numpy {numpy.__version__} dispatches {', '.join(beyond)} despite NPY_DISABLE_CPU_FEATURES (numpy "
                       "before 2.4 names its features otherwise; the project needs numpy >= 2.4): numbers may differ from "
                       "another machine's")
    return out


# What each library says it dispatches to ----------------------------------------------------

X86_V3 = ("X86_V2", "X86_V3")  # numpy's dispatch targets within AVX2 (2.4's x86-64 levels)


def _numpy_beyond_avx2() -> list[str]:
    """numpy's enabled dispatch targets beyond x86-64-v3 (AVX2); none off x86-64, where
    the cap does not apply (caveat)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return []
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [t for t in __cpu_dispatch__ if t not in X86_V3 and __cpu_features__.get(t)]


_PROBE = """
import json, sys
import numpy, cv2, torch
from threadpoolctl import threadpool_info
from adaptloc.reproducibility import _numpy_beyond_avx2
x = torch.randn(1, 32, 96, 96)
with torch.no_grad():
    torch.nn.Conv2d(32, 32, 3)(x)  # oneDNN's ISA line (ONEDNN_VERBOSE)
    torch.randn(64, 64) @ torch.randn(64, 64)  # MKL's header and CNR mode (MKL_VERBOSE)
features = cv2.getCPUFeaturesLine().split()
print("ADAPTLOC_PROBE " + json.dumps(dict(
    torch=torch.backends.cpu.get_cpu_capability(),
    numpy=_numpy_beyond_avx2(),
    opencv=[f.lstrip("*") for f in features if f.startswith("*") and not f.endswith("?")],
    ipp=cv2.ipp.getIppVersion() if cv2.ipp.useIPP() else "off",
    openblas=[lib.get("architecture") for lib in threadpool_info() if lib.get("internal_api") == "openblas"],
)), flush=True)
"""


def dispatch_report(env: dict | None = None) -> dict:
    """What each CPU library dispatches to in a fresh process with this process's
    environment (a job's, after `apply`) updated by `env`: torch's kernels, oneDNN's ISA,
    MKL's code path and reproducibility mode, numpy's dispatch targets beyond AVX2,
    OpenCV's enabled dispatched features, its IPP library, OpenBLAS's kernels."""
    import json
    import re
    import subprocess

    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=300,
                         env=os.environ | (env or {}) | {"ONEDNN_VERBOSE": "1", "MKL_VERBOSE": "1"})
    if out.returncode:
        raise RuntimeError(f"the dispatch probe failed: {out.stderr[-2000:]}")
    text = out.stdout + out.stderr
    report = json.loads(text.split("ADAPTLOC_PROBE ", 1)[1].splitlines()[0])
    isa = re.search(r"onednn_verbose,.*?info,cpu,isa:([^\n]+)", text)
    mkl = re.search(r"MKL_VERBOSE (oneMKL|Intel\(R\) MKL)[^\n]* for ([^\n]+?), Lnx", text)
    cnr = re.search(r"CNR:(\S+)", text)
    report |= dict(onednn=isa.group(1).strip() if isa else None, mkl=mkl.group(2) if mkl else None,
                   mkl_cnr=cnr.group(1) if cnr else None, vendor=_cpu_field("vendor_id"))
    return report


def off_cap(report: dict) -> list[str]:
    """What in a `dispatch_report` computes otherwise than the AVX2 cap asks, one line
    each: past AVX2 (AVX-512, AMX, VNNI), OpenBLAS's kernels other than Haswell's, MKL on
    an Intel CPU in another reproducibility branch than AVX2 (elsewhere MKL ignores it)."""
    past = re.compile(r"AVX-?512|AMX|VNNI|DL Boost", re.I)
    out = []
    if report["torch"] not in WITHIN_CAP:
        out.append(f"torch's kernels: {report['torch']}")
    if report["onednn"] and past.search(report["onednn"]):
        out.append(f"oneDNN: {report['onednn']}")
    if report["mkl"] and past.search(report["mkl"]) or report["vendor"] == "GenuineIntel" and report["mkl_cnr"] != "AVX2":
        out.append(f"MKL: {report['mkl']} (CNR {report['mkl_cnr']})")
    if report["numpy"]:
        out.append(f"numpy: {', '.join(report['numpy'])}")
    if beyond := [f for f in report["opencv"] if past.search(f)]:
        out.append(f"OpenCV: {', '.join(beyond)}")
    if past.search(report["ipp"]) or re.search(r"\(k\d\)", report["ipp"]):
        out.append(f"OpenCV's IPP: {report['ipp']}")
    if beyond := [a for a in report["openblas"] if a and a not in ("Haswell", "Prescott", "Nehalem", "Sandybridge")]:
        out.append(f"OpenBLAS: {', '.join(beyond)} kernels")
    return out


def _cpu_field(name: str) -> str:
    """A field of the first CPU in /proc/cpuinfo (Linux); '' where it is not readable."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return ""
    for line in text.splitlines():
        if line.split(":", 1)[0].strip() == name:
            return line.split(":", 1)[1].strip()
    return ""


def _cpu_flags() -> set[str]:
    """The CPU's feature flags (Linux); empty where /proc/cpuinfo is not readable."""
    return set(_cpu_field("flags").split())


def caveat() -> str | None:
    """Why this process's numbers may differ from another machine's, or None when they
    should not: the controls are off (`cpu_isa: native`), or the CPU cannot run the cap."""
    isa = os.environ.get("ADAPTLOC_CPU_ISA")
    if isa is None:
        return "the CPU controls were not applied (adaptloc.reproducibility.apply): numbers are this CPU's own"
    if isa == "native":
        return "cpu_isa is native: every library uses this CPU's own vector unit, so numbers may differ from another machine's"
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        return f"this is a {machine} CPU, not x86-64: the AVX2 cap does not apply and numbers may differ from an x86-64 machine's"
    flags = _cpu_flags()
    if flags and not {"avx2", "fma"} <= flags:
        return ("this CPU has no AVX2/FMA: the libraries run older code (OPENBLAS_CORETYPE and MKL_CBWR are left unset, "
                "which would name AVX2 code) and numbers may differ from an AVX2 machine's (between AVX2 and AVX-512 code "
                "the demo's recall moved by up to 3.5 points)")
    return None


def log_state(threads: int | None = None) -> None:
    """One log line: the cap and threads this job computes with, and a warning when its
    numbers may differ from another machine's."""
    isa = os.environ.get("ADAPTLOC_CPU_ISA", "not applied")
    logger.info("CPU: vector unit %s (cpu_isa)%s", isa, f", {threads} threads" if threads else "")
    warning = caveat()
    if warning:
        logger.warning("%s", warning)


if __name__ == "__main__":  # python -m adaptloc.reproducibility [avx2|native]: what each library dispatches to
    import json

    apply(sys.argv[1] if len(sys.argv) > 1 else "avx2")
    found = dispatch_report()
    print(json.dumps(found, indent=1))
    print("\n".join(off_cap(found)) or "every library computes as the AVX2 cap asks")
