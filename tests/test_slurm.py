"""The tiny synthetic DAG as SLURM batch jobs: profiles/slurm with
snakemake-executor-plugin-slurm on a one-node SLURM cluster started on this machine
(tests/slurm/setup.sh), against the same config run locally with profiles/local (the
end-to-end tests' run). Everything is seeded, so the outputs must be equal exactly.

The batch run builds the pretrained network's recall and the `ours` network: the reference
side, the SIFT model, registration, training and the query side, sharded, as batch jobs.
The finetune and adapted query chains are the same rules again, so they are left out:
every level of the DAG costs the executor's status polling (tens of seconds).

Needs root (slurmctld and slurmd run as root) and Debian's slurm-wlm and munge, which the
setup script installs with apt-get when they are missing; skipped where neither is possible.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
import yaml

from .workflow import PROJECT, snakemake, tiny_config, write_config

SLURM_SCRIPTS = PROJECT / "tests" / "slurm"
TARGETS = ("results/tiny/pretrained/recall.csv", "results/tiny/adaptation/ours/night/model.pt")
MARKER = "# One-node test cluster written by tests/slurm/setup.sh."
SLURM_CONF = Path("/etc/slurm/slurm.conf")
TIMEOUT = 1500


def skip_reason() -> str | None:
    if os.geteuid() != 0:
        return "needs root: the test starts munged, slurmctld and slurmd (SlurmUser=root)"
    tools = ("slurmctld", "slurmd", "sbatch", "squeue", "srun", "munged")
    if not all(shutil.which(t) for t in tools) and not shutil.which("apt-get"):
        return "slurm-wlm and munge are not installed and there is no apt-get to install them"
    if SLURM_CONF.exists() and MARKER not in SLURM_CONF.read_text().splitlines():
        return f"{SLURM_CONF} belongs to a real SLURM installation; the test cluster would need it"
    return None


def run(cmd: list, timeout: int = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A running one-node SLURM: its state folder and its node's CPUs and memory (MB);
    stopped afterwards by tests/slurm/teardown.sh through the daemons' pid files."""
    reason = skip_reason()
    if reason:
        pytest.skip(reason)
    state = tmp_path_factory.mktemp("slurm-cluster")
    try:
        # apt-get update + install on a fresh machine: about half a minute.
        up = run(["bash", SLURM_SCRIPTS / "setup.sh", state], timeout=900)
        if up.returncode in (3, 4):  # a real SLURM's slurm.conf, or another test cluster running
            pytest.skip(up.stderr.strip())
        logs = "".join(f"\n--- {p.name}\n{p.read_text()[-2000:]}" for p in sorted((state / "log").glob("*.log")))
        assert up.returncode == 0, f"tests/slurm/setup.sh failed:\n{up.stdout}\n{up.stderr}{logs}"
        cpus, mem_mb = run(["sinfo", "-h", "-N", "-o", "%c %m"]).stdout.split()[:2]
        yield state, int(cpus), int(mem_mb)
    finally:
        down = run(["bash", SLURM_SCRIPTS / "teardown.sh", state])
        assert down.returncode == 0, f"tests/slurm/teardown.sh: {down.stdout}{down.stderr}"


def slurm_profile(path: Path, cpus: int, mem_mb: int) -> Path:
    """profiles/slurm fitted to the test node, with fast status polling and two shards per
    sharded stage: no job asks for more memory than its share (setup.sh lets two jobs
    share a core; a job's CPUs are its rule's threads, at most 2), squeue answers status queries (there is no accounting database for
    sacct), and no account is guessed."""
    profile = yaml.safe_load((PROJECT / "profiles" / "slurm" / "config.yaml").read_text())
    share = mem_mb // (2 * cpus)
    for resources in [profile["default-resources"], *profile["set-resources"].values()]:
        resources["mem_mb"] = min(resources["mem_mb"], share)
    profile |= {
        "config": ["shards=2"],  # the profile shards (8): enough to run shards and gathers as jobs
        "slurm-status-command": "squeue",
        "slurm-init-seconds-before-status-checks": 1,
        "seconds-between-status-checks": 1,
        "slurm-no-account": True,
        "keep-going": False,
        "latency-wait": 5,
    }
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump(profile))
    return path


def failure_details(work: Path, r: subprocess.CompletedProcess, state: Path | None = None) -> str:
    text = f"{r.stdout[-3000:]}\n{r.stderr[-4000:]}"
    for log in sorted((work / ".snakemake" / "slurm_logs").rglob("*.log")):  # kept for failed jobs
        text += f"\n--- {log}\n{log.read_text()[-2000:]}"
    for log in sorted((state / "log").glob("slurm*.log")) if state else []:
        text += f"\n--- {log.name}\n{log.read_text()[-1500:]}"
    return text


@pytest.fixture(scope="module")
def runs(cluster, tiny_run, tmp_path_factory):
    """TARGETS as SLURM jobs, beside the local run of the same config (tiny_run)."""
    state, cpus, mem_mb = cluster
    local_work, _ = tiny_run
    slurm_work = tmp_path_factory.mktemp("slurm-run")
    # The generated dataset of the local run (the generator is tested on its own): one level
    # of the DAG fewer to poll for.
    shutil.copytree(local_work / "datasets", slurm_work / "datasets")
    profile = slurm_profile(tmp_path_factory.mktemp("profile") / "slurm", cpus, mem_mb)
    slurm = snakemake(slurm_work, write_config(slurm_work / "config.yaml", tiny_config()), "--profile", str(profile), *TARGETS,
                      dry_run=False, timeout=TIMEOUT)
    assert slurm.returncode == 0, "SLURM run failed:\n" + failure_details(slurm_work, slurm, state)
    return slurm_work, slurm, local_work, yaml.safe_load((profile / "config.yaml").read_text())


def test_every_job_ran_as_a_slurm_job_with_the_profiles_resources(runs):
    """Every job but the Snakefile's localrules (manifests, gathers, scoring) is a batch job with the
    profile's CPUs and memory."""
    _, slurm, _, profile = runs
    log = slurm.stdout + slurm.stderr
    submitted = log.count("has been submitted with SLURM jobid")
    local = re.findall(r"^localrule (\w+):$", log, flags=re.M)
    steps = [line for line in log.splitlines() if "steps (100%) done" in line]
    assert steps and submitted + len(local) == int(steps[-1].split()[2]), log[-3000:]
    assert {"manifest", "gather_reference_features", "gather_localize", "evaluate"} <= set(local), local
    assert "rule generate_tiny:" not in log  # the local run's dataset
    # The threads Snakemake gave each rule's jobs (its `threads:`; the profile sets none).
    # (Snakemake prints a job's threads only when they are more than one.)
    threads = {rule: int(t) for rule, t in re.findall(r"^rule (\w+):\n(?:    .*\n)*?    threads: (\d+)$", log, flags=re.M)}
    # Finished jobs stay in squeue for MinJobAge; sbatch's comment is rule_<rule>[_wildcards_...].
    jobs = run(["squeue", "-h", "--states=all", "-o", "%k|%C|%m|%T"]).stdout.splitlines()
    seen = set()
    for job in jobs:
        comment, job_cpus, job_mem, job_state = job.split("|")
        rule = comment.removeprefix("rule_").split("_wildcards_")[0]
        if rule not in profile["set-resources"]:
            continue  # a rule with its own resources
        assert job_state == "COMPLETED", job
        assert int(job_cpus) == threads.get(rule, 1), job  # the rule's own threads: the local run's numbers
        assert job_mem == f"{profile['set-resources'][rule]['mem_mb']}M", job
        seen.add(rule)
    assert {"reference_features_shard", "reference_matches_shard", "sfm", "registration", "correspondences", "adapt",
            "query_matches_shard", "localize_shard"} <= seen, jobs
    assert not seen & set(local), "a localrule went to SLURM"


def test_slurm_outputs_equal_the_local_runs(runs):
    import torch

    slurm_work, _, local_work, _ = runs
    slurm, local = (pd.read_csv(w / TARGETS[0]) for w in (slurm_work, local_work))
    pd.testing.assert_frame_equal(slurm, local, check_exact=True)
    poses = "results/tiny/pretrained/poses.txt"
    assert (slurm_work / poses).read_text() == (local_work / poses).read_text()
    # Sharded as SLURM jobs and gathered, one job each locally: the same bytes.
    for name in ("features/xfeat-db.h5", "features/pretrained-queries.h5", "matches/xfeat-db.h5",
                 "matches/sift-registration.h5", "matches/pretrained-queries.h5"):
        assert (slurm_work / "results/tiny" / name).read_bytes() == (local_work / "results/tiny" / name).read_bytes(), name
    # The network trained in a batch job: the same weights.
    slurm_model, local_model = (torch.load(w / TARGETS[1], map_location="cpu", weights_only=False) for w in (slurm_work, local_work))
    assert slurm_model["state_dict"].keys() == local_model["state_dict"].keys() and local_model["state_dict"]
    for key, weights in local_model["state_dict"].items():
        assert torch.equal(slurm_model["state_dict"][key], weights), key
