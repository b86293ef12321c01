"""The compiled step's on-disk cache: files a kernel's earlier versions left are pruned, nothing else."""
from __future__ import annotations

import os

from lhl_mujoco.backends import numba_rollout, numba_step


def test_prune_removes_only_the_stale_files_of_that_function():
    d = numba_step.act_entry
    folder = d._cache.cache_path
    os.makedirs(folder, exist_ok=True)
    base = d._cache._cache_file._index_name[: -len(".nbi")]  # <module>.<function>-<line>.pyXY
    stem, line_py = base.rsplit("-", 1)
    py = line_py.split(".", 1)[1]
    stale = [f"{stem}-1{line_py}.nbi", f"{stem}-1{line_py}.3.nbc"]  # another line number: an earlier source
    kept = [f"{base}.nbi.keep-me.nbi", f"{stem}-x.{py}.nbi", f"{stem}-7.py27.nbi", f"{stem}_other-3.{py}.nbi",
            "unrelated.nbi"]
    made = []
    try:
        for name in stale + kept:
            path = os.path.join(folder, name)
            if not os.path.exists(path):
                open(path, "w").close()
                made.append(path)
        removed = numba_step.prune_cache(d)
        assert sorted(removed) == sorted(stale)
        assert all(os.path.exists(os.path.join(folder, n)) for n in kept)
    finally:
        for path in made:
            if os.path.exists(path):
                os.remove(path)


def test_the_frozen_window_cache_is_keyed_on_the_step_too():
    assert numba_rollout._stamp() != numba_step.source_stamp()
    assert len(numba_rollout._stamp()) == 64
