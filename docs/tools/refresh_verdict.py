"""Rewrite the Verdict section of stored run directories' report.md from their own metrics.json and
continual.json, with today's analysis/verdict.py (the verdict is a function of those two files alone).

For a stored suite run whose records are not kept (docs/results/suite_*): the report's other sections
are left as written. Every bullet the old Verdict had must still be there (else the directory is left
alone and named: the numbers or the other words changed, and the study should be rerun). The manifest's
entry for report.md is updated to the new file.

    python docs/tools/refresh_verdict.py docs/results/suite_*
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from lhl_mujoco.analysis.verdict import verdict

HEAD, TAIL = "## Verdict\n\n", "\nReproduce with:"


def refresh(d: Path) -> str:
    report = d / "report.md"
    text = report.read_text()
    if HEAD not in text or TAIL not in text:
        return f"{d}: no Verdict section; left alone"
    metrics = json.loads((d / "metrics.json").read_text())
    cont = json.loads((d / "continual.json").read_text()) if (d / "continual.json").is_file() else None
    before, rest = text.split(HEAD, 1)
    old, after = rest.split(TAIL, 1)
    old_lines = [ln for ln in old.splitlines() if ln.startswith("- ")]
    new_lines = [f"- {line}" for line in verdict(metrics, cont)]
    lost = [ln for ln in old_lines if ln not in new_lines]
    if lost:
        return f"{d}: {len(lost)} of the old verdict's lines are not in the new one (first: {lost[0][:100]}...); rerun the study"
    if new_lines == old_lines:
        return f"{d}: unchanged"
    report.write_text(before + HEAD + "\n".join(new_lines) + "\n" + TAIL + after)
    man = d / "manifest.json"
    if man.is_file():
        m = json.loads(man.read_text())
        if "report.md" in m.get("files", {}):
            data = report.read_bytes()
            m["files"]["report.md"] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
            man.write_text(json.dumps(m, indent=2) + "\n")
    return f"{d}: {len(new_lines) - len(old_lines)} verdict line(s) added"


def main(argv=None) -> int:
    dirs = [Path(a) for a in (argv if argv is not None else sys.argv[1:])]
    if not dirs:
        print(__doc__)
        return 2
    for d in dirs:
        print(refresh(d))
    return 0


if __name__ == "__main__":
    sys.exit(main())
