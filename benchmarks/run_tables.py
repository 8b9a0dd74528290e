"""Tables in the README and docs/results.md are what a run wrote: copied from the run's own
Markdown reports, never typed, and checked against any other run.

A table's place in a document is a pair of markers naming the report it comes from:

    <!-- run table: results/demo/report/recall.md (written by benchmarks/run_tables.py; do not edit) -->
    <!-- /run table -->

    python benchmarks/run_tables.py write README.md docs/results.md   # every table from its report
    python benchmarks/run_tables.py write README.md --commit 87af9f7  # the commit the run was made at
    python benchmarks/run_tables.py check                             # README.md's tables against the reports
    python benchmarks/run_tables.py check --report /elsewhere/results/demo/report/recall.md

`write` copies each report's tables (the report's note on the machine is left out) under a
line saying when the report was written, at which commit (`--commit`, else the checkout's)
and on which machine (this one: run it where the run was made). `check` says whether a report agrees with
the document's table, row for row: exit 0 when every table agrees, 1 with the rows that
differ; `--report` compares another run's report with the table of the report of the same
name (`make demo` runs `check` after printing its table).
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
BEGIN = re.compile(r"^<!-- run table: (\S+) \(written by benchmarks/run_tables.py; do not edit\) -->$")
END = "<!-- /run table -->"
STAMP = "Written from `"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(PROJECT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "-C", str(PROJECT), "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True)
        return out.stdout.strip() + (" with local changes" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"


def report_lines(report: Path) -> list[str]:
    """The report's tables and their headings, without its note on the machine."""
    if not report.exists():
        sys.exit(f"{report}: no such report; make it first (e.g. `make demo` writes results/demo/report/recall.md)")
    return _strip(line for line in report.read_text().splitlines() if not line.startswith("Note:"))


def blocks(doc: Path) -> list[tuple[int, int, str]]:
    """(first line, last line, report) of every run table in `doc`."""
    lines, out, start = doc.read_text().splitlines(), [], None
    for i, line in enumerate(lines):
        if m := BEGIN.match(line):
            start, report = i, m.group(1)
        elif line == END and start is not None:
            out.append((start, i, report))
            start = None
    if not out:
        sys.exit(f"{doc}: no run table; mark its place with\n<!-- run table: results/demo/report/recall.md "
                 f"(written by benchmarks/run_tables.py; do not edit) -->\n{END}")
    return out


def write(doc: Path, made_at: str | None = None) -> None:
    from adaptloc.config import load_config

    lines = doc.read_text().splitlines()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    for start, end, report in reversed(blocks(doc)):
        path = PROJECT / report
        if not path.exists():
            print(f"{doc}: no {report} yet; its table is left as it was")
            continue
        made = datetime.date.fromtimestamp(path.stat().st_mtime).isoformat()
        stamp = (f"{STAMP}{report}` of {made}, commit {made_at or commit()}, {cpu_model()}, {cores} cores, "
                 f"cpu_isa {load_config()['cpu_isa']}:")
        lines[start + 1:end] = [stamp, "", *report_lines(path)]
        print(f"{doc}: table from {report}")
    doc.write_text("\n".join(lines) + "\n")


def check(doc: Path, other: Path | None) -> int:
    lines, status = doc.read_text().splitlines(), 0
    for start, end, report in blocks(doc):
        if other is not None and Path(report).parts[-3:] != other.parts[-3:]:  # e.g. demo/report/recall.md
            continue
        run = other or PROJECT / report
        ours = report_lines(run)
        theirs = _strip(line for line in lines[start + 1:end] if not line.startswith(STAMP))
        if ours == theirs:
            print(f"{run} agrees with {doc.name}'s table, row for row.")
            continue
        status = 1
        print(f"{run} DIFFERS from {doc.name}'s table:")
        print("\n".join([f"  {doc.name}: {line}" for line in theirs if line not in ours]
                        + [f"  this run: {line}" for line in ours if line not in theirs]))
    return status


def _strip(lines) -> list[str]:
    lines = list(lines)
    while lines and not lines[0].strip():
        lines.pop(0)
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("action", choices=["write", "check"])
    ap.add_argument("docs", type=Path, nargs="*", default=[PROJECT / "README.md"])
    ap.add_argument("--report", type=Path, help="check: another run's report, against the table of the report of its name")
    ap.add_argument("--commit", help="write: the commit the run was made at (default: the checkout's)")
    args = ap.parse_args()
    if args.action == "write":
        for doc in args.docs:
            write(doc, args.commit)
    else:
        sys.exit(max(check(doc, args.report) for doc in args.docs))


if __name__ == "__main__":
    main()
