"""Tables in the README and docs/results.md are what a run wrote: copied from the run's own
Markdown reports, never typed, and checked against any other run.

A table's place in a document is a pair of markers naming the report it comes from:

    <!-- run table: results/demo/report/recall.md (written by benchmarks/run_tables.py; do not edit) -->
    <!-- /run table -->

    python benchmarks/run_tables.py write README.md docs/results.md   # every table from its report
    python benchmarks/run_tables.py check                             # README.md's tables against the reports
    python benchmarks/run_tables.py check --report /elsewhere/results/demo/report/recall.md

`write` copies each report's tables (its notes left out) under a line saying when the
report was written and how its numbers were made: the report's own "Made with" line,
which it read from the files the numbers come from (commit, cpu_isa, CPU, device;
adaptloc.provenance), not this checkout's. `check` says whether a report agrees with the
document's table row for row: exit 0 when every table agrees (rows in another order are
the same table, and it says so), 1 naming the rows that differ, 2 when there is nothing to
compare (`--report` names no file, or a report no table of the document comes from);
`--report` compares another run's report with the table of the report of the same name
(`make demo` runs `check` after printing its table).
"""
from __future__ import annotations

import argparse
import datetime
import re
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
BEGIN = re.compile(r"^<!-- run table: (\S+) \(written by benchmarks/run_tables.py; do not edit\) -->$")
END = "<!-- /run table -->"
STAMP = "Written from `"
MADE = "Made with: "  # the report's line of how its numbers were made (adaptloc.provenance)
NOTHING = 2  # check's exit status when there is nothing to compare


def report_lines(report: Path) -> list[str]:
    """The report's tables and their headings, without its notes and its made-with line."""
    if not report.exists():
        sys.exit(f"{report}: no such report; make it first (e.g. `make demo` writes results/demo/report/recall.md)")
    return _strip(line for line in report.read_text().splitlines() if not line.startswith(("Note:", MADE)))


def made_with(report: Path) -> str:
    """How the report's numbers were made, from its own made-with line."""
    for line in report.read_text().splitlines():
        if line.startswith(MADE):
            return "made with " + line[len(MADE):].rstrip(".")
    return "made with: not recorded (a report of an older version)"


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


def write(doc: Path) -> None:
    lines = doc.read_text().splitlines()
    for start, end, report in reversed(blocks(doc)):
        path = PROJECT / report
        if not path.exists():
            print(f"{doc}: no {report} yet; its table is left as it was")
            continue
        day = datetime.date.fromtimestamp(path.stat().st_mtime).isoformat()
        stamp = f"{STAMP}{report}` of {day}, {made_with(path)}:"
        lines[start + 1:end] = [stamp, "", *report_lines(path)]
        print(f"{doc}: table from {report}")
    doc.write_text("\n".join(lines) + "\n")


def check(doc: Path, other: Path | None) -> int:
    if other is not None and not other.is_file():
        print(f"{other}: no such report; give the path of a run's report (e.g. /elsewhere/results/demo/report/recall.md)")
        return NOTHING
    lines, status, compared = doc.read_text().splitlines(), 0, 0
    for start, end, report in blocks(doc):
        if other is not None and Path(report).parts[-3:] != other.parts[-3:]:  # e.g. demo/report/recall.md
            continue
        compared += 1
        run = other or PROJECT / report
        ours = report_lines(run)
        theirs = _strip(line for line in lines[start + 1:end] if not line.startswith(STAMP))
        if ours == theirs:
            print(f"{run} agrees with {doc.name}'s table, row for row.")
            continue
        if sorted(ours) == sorted(theirs):
            print(f"{run} agrees with {doc.name}'s table: the same rows, in another order (the config lists the methods "
                  "in another order).")
            continue
        status = 1
        print(f"{run} DIFFERS from {doc.name}'s table:")
        print("\n".join([f"  {doc.name}: {line}" for line in theirs if line not in ours]
                        + [f"  this run: {line}" for line in ours if line not in theirs]))
    if not compared:
        names = sorted({Path(r).parts[-3:] and "/".join(Path(r).parts[-3:]) for _, _, r in blocks(doc)})
        print(f"{other}: {doc.name} has no table from a report of this name; its tables come from {', '.join(names)}")
        return NOTHING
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
    args = ap.parse_args()
    if args.action == "write":
        for doc in args.docs:
            write(doc)
    else:
        sys.exit(max(check(doc, args.report) for doc in args.docs))


if __name__ == "__main__":
    main()
