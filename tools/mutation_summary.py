"""Summary of one cosmic-ray session (called by tools/mutation.sh; not part of the package).

Usage::

    python tools/mutation_summary.py SESSION.sqlite MODULE EQUIVALENT.md OUT.txt

Counts the mutants of MODULE in the session: run, killed (a test failed),
timeouts (counted as killed, listed apart), survived, equivalent (a survivor
listed in EQUIVALENT.md), incompetent, still pending, and the score
``killed / (run - equivalent)``.  Survivors are printed with their diff.

A survivor is recognised as equivalent when EQUIVALENT.md has a line::

    - `MODULE` `OPERATOR`: `ORIGINAL LINE` -> `MUTATED LINE` -- reason

(lines compared with surrounding whitespace stripped, so the entry survives
edits elsewhere in the module that shift line numbers).
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import TestOutcome, WorkerOutcome

_ENTRY = re.compile(
    r"^- `(?P<module>[^`]+)` `(?P<op>[^`]+)`: `(?P<before>.*?)` -> `(?P<after>.*?)` -- (?P<reason>.+)$"
)


def equivalent_entries(path: Path) -> dict[tuple[str, str, str, str], str]:
    entries = {}
    if not path.exists():
        return entries
    for line in path.read_text().splitlines():
        match = _ENTRY.match(line.strip())
        if match:
            key = (match["module"], match["op"], match["before"].strip(), match["after"].strip())
            entries[key] = match["reason"]
    return entries


def changed_lines(diff: str) -> tuple[str, str]:
    """The first removed and the first added source line of a unified diff."""
    before = after = ""
    for line in (diff or "").splitlines():
        if line.startswith("-") and not line.startswith("---") and not before:
            before = line[1:].strip()
        elif line.startswith("+") and not line.startswith("+++") and not after:
            after = line[1:].strip()
    return before, after


def main(argv: list[str]) -> int:
    session, module, equivalent_md, out = argv
    equivalents = equivalent_entries(Path(equivalent_md))
    counts = dict(mutants=0, filtered=0, run=0, killed=0, timeouts=0, survived=0, equivalent=0,
                  incompetent=0, pending=0)
    survivors = []
    with use_db(session, WorkDB.Mode.open) as db:
        results = dict(db.results)
        for item in db.work_items:
            counts["mutants"] += 1
            result = results.get(item.job_id)
            if result is None:
                counts["pending"] += 1
                continue
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                counts["filtered"] += 1
                continue
            mutation = item.mutations[0]
            if result.test_outcome == TestOutcome.INCOMPETENT or result.worker_outcome != WorkerOutcome.NORMAL:
                counts["incompetent"] += 1
                continue
            counts["run"] += 1
            if result.test_outcome == TestOutcome.KILLED:
                if (result.output or "").strip() == "timeout":
                    counts["timeouts"] += 1
                counts["killed"] += 1
                continue
            counts["survived"] += 1
            before, after = changed_lines(result.diff)
            key = (module, mutation.operator_name, before, after)
            reason = equivalents.get(key)
            if reason is not None:
                counts["equivalent"] += 1
            survivors.append((mutation.start_pos[0], mutation.operator_name, before, after, reason, result.diff))
    considered = counts["run"] - counts["equivalent"]
    score = 100.0 * counts["killed"] / considered if considered else float("nan")
    lines = [
        f"module: {module}",
        f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        "mutants generated: {mutants}  filtered out (operators/lines/pragma): {filtered}".format(**counts),
        "run: {run}  killed: {killed} (of which timeouts: {timeouts})  survived: {survived}  "
        "equivalent: {equivalent}  incompetent: {incompetent}  not run yet: {pending}".format(**counts),
        f"score (killed / (run - equivalent)): {score:.1f} %",
        "",
    ]
    for line_no, operator, before, after, reason, diff in sorted(survivors):
        status = f"EQUIVALENT: {reason}" if reason else "SURVIVED (not killed, not documented as equivalent)"
        lines.append(f"line {line_no} {operator}: {status}")
        lines.append(f"    - {before}")
        lines.append(f"    + {after}")
        lines.append(f"    equivalent-entry: - `{module}` `{operator}`: `{before}` -> `{after}` -- REASON")
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    Path(out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
