"""The README's library snippet runs as printed (on a shortened schedule)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def test_readme_library_snippet_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"### The library\s+```python\n(.*?)```", text, re.S).group(1)
    assert "paper_schedule()" in block
    code = block.replace("paper_schedule()", "paper_schedule((40, 40, 40))")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    rec = ns["rec"]
    assert rec.diverged_at is None and np.isfinite(rec.x).all() and rec.x.shape == (121, 4)
    assert (tmp_path / "ckpt.npz").is_file()


def test_root_exports():
    import lhl_mujoco

    for name in ("LHLController", "MujocoPlant", "PDController", "get_preset", "rollout", "paper_schedule"):
        assert getattr(lhl_mujoco, name) is not None, name
