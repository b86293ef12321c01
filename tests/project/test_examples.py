"""Every example script runs from a fresh checkout in its --short mode, and writes no tracked file."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted(p for p in (ROOT / "examples").glob("*.py") if not p.name.startswith("_"))
#: The examples that write a run directory take --no-figures here: what is checked is that they run
#: and say what they did; the figures of a run are checked by tests/analysis (test_figures,
#: test_report_html) and tests/runs/test_studies.py's every-file run directory.
NO_FIGURES = {"hybrid_study.py", "lifelong_study.py"}


def _tracked_state():
    """Modification times of the tracked files an example could be tempted to write."""
    out = subprocess.run(["git", "ls-files", "docs/media", "docs/results", "examples", "models"], cwd=ROOT, capture_output=True, text=True)
    files = out.stdout.split() if out.returncode == 0 else []
    return {f: (ROOT / f).stat().st_mtime_ns for f in files if (ROOT / f).exists()}


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_example_runs_short(script, tmp_path):
    if script.name == "gymnasium_env.py":
        pytest.importorskip("gymnasium")
    before = _tracked_state()
    env = {**os.environ, "PYTHONPATH": str(ROOT / "examples")}
    argv = [sys.executable, str(script), "--short", *(["--no-figures"] if script.name in NO_FIGURES else [])]
    res = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip(), "an example should say what it did"
    assert "Traceback" not in res.stderr
    after = _tracked_state()
    assert after == before, f"the example touched a tracked file: {sorted(k for k in after if after[k] != before.get(k))}"
