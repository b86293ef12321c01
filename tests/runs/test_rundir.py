"""Run directories are all or nothing, and no name escapes them."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.rundir import INCOMPLETE, LOCK, MANIFEST, RunDirectory, _sha256, atomic_path, check_name, safe_stem


@pytest.mark.parametrize("bad", ["../x", "../../../x", "/etc/x", "a/b", "a\\b", "..", ".", "", "x\x00y", "x\ny", "C:x"])
def test_check_name_refuses_escapes(bad):
    with pytest.raises(ConfigError, match="scenario.name"):
        check_name(bad, "scenario.name")


@pytest.mark.parametrize("ok", ["stable", "my run 1", "stable L=10", "a..b", "ünïcode"])
def test_check_name_accepts_plain_names(ok):
    assert check_name(ok, "name") == ok


def test_safe_stem():
    assert safe_stem("stable L=10") == "stable_L_10" and safe_stem("../..") == "run" and safe_stem("a/b") == "a_b"


def test_file_refuses_escape(tmp_path):
    rd = RunDirectory.open(tmp_path / "run")
    for bad in ("../x.png", "/tmp/x.png", "records/../../x", "a/../../b"):
        with pytest.raises(ConfigError):
            rd.file(bad)
    assert rd.file("records/a.npz") == tmp_path / "run" / "records" / "a.npz"
    rd.release()


def test_lifecycle(tmp_path):
    out = tmp_path / "run"
    rd = RunDirectory.open(out)
    assert (out / INCOMPLETE).is_file() and (out / LOCK).is_file()
    rd.write_json("metrics.json", {"a": 1})
    rd.write_text("records/x.txt", "hi")
    rd.finish(command="lhl-mujoco test", versions={"v": "1"})
    man = json.loads((out / MANIFEST).read_text())
    assert man["complete"] and man["command"] == "lhl-mujoco test" and set(man["files"]) == {"metrics.json", "records/x.txt"}
    assert not (out / INCOMPLETE).exists() and not (out / LOCK).exists()
    # a second run into the same directory: refused, unless overwrite, which removes the old files
    with pytest.raises(ConfigError, match="not empty; pass --overwrite"):
        RunDirectory.open(out)
    rd = RunDirectory.open(out, overwrite=True)
    assert not (out / "metrics.json").exists() and not (out / "records").exists()
    rd.finish()


def test_out_is_a_file_or_unwritable(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        RunDirectory.open(f)
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        with pytest.raises(ConfigError, match="not writable"):
            RunDirectory.open(ro / "run")


def test_lock_keeps_a_second_run_out(tmp_path):
    out = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from lhl_mujoco.runs.rundir import RunDirectory; "
                               f"rd = RunDirectory.open({str(out)!r}); print('ok', flush=True); time.sleep(30)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "ok"
        with pytest.raises(ConfigError, match="in use by another run"):
            RunDirectory.open(out, overwrite=True)
    finally:
        holder.kill()
        holder.wait()
    # the holder died without releasing: its lock is stale, and the directory says it is incomplete
    assert (out / INCOMPLETE).is_file()
    RunDirectory.open(out, overwrite=True).finish()


def test_atomic_path_keeps_old_content_on_failure(tmp_path):
    p = tmp_path / "metrics.json"
    p.write_text("old")
    with pytest.raises(OSError):
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise OSError(28, "No space left on device")
    assert p.read_text() == "old" and [x.name for x in tmp_path.iterdir()] == ["metrics.json"]


def test_interrupt_marks_incomplete(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        with RunDirectory.open(out) as rd:
            rd.write_text("metrics.json", "{}")
            raise KeyboardInterrupt
    assert "interrupted" in (out / INCOMPLETE).read_text() and not (out / LOCK).exists()


KILL_SCRIPT = """
import sys
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.rundir import RunDirectory
from lhl_mujoco.runs.studies import run_study
rd = RunDirectory.open(sys.argv[1], overwrite=True)
res = run_study("lifelong", ["stable"], [int(sys.argv[2])], 1, progress=False, steps=(60, 60, 60), context=False)
write_run(res, rd, video=False, command="kill-test")
"""


def _state(out):
    """'complete' (manifest matches the files exactly) or 'incomplete' (INCOMPLETE says so)."""
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")}
    if (out / INCOMPLETE).is_file():
        return "incomplete", files
    man = json.loads((out / MANIFEST).read_text())
    assert man["complete"] and set(man["files"]) == files - {MANIFEST}, "manifest does not match the directory"
    return "complete", files


@pytest.mark.slow
def test_kill_9_never_leaves_a_mix(tmp_path):
    import random
    import signal
    import time

    out = tmp_path / "run"
    subprocess.run([sys.executable, "-c", KILL_SCRIPT, str(out), "0"], check=True, capture_output=True)
    assert _state(out)[0] == "complete"
    old = json.loads((out / MANIFEST).read_text())["files"]
    rng = random.Random(0)
    seen = set()
    for delay in [rng.uniform(0.2, 6.0) for _ in range(4)]:
        p = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(out), "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
        state, files = _state(out)
        seen.add(state)
        if state == "incomplete":  # nothing of the old run is left beside the new one's partial files
            for name in ("metrics.json", "report.md", MANIFEST):
                if name in files and name in old:
                    assert _sha256(out / name) != old[name]["sha256"], f"{name} of the old run left in an incomplete new one"
    assert seen  # every kill left one of the two legal states


def test_ctrl_c_during_the_video_keeps_the_rest(tmp_path, monkeypatch):
    from lhl_mujoco.analysis import report
    from lhl_mujoco.runs.studies import run_study

    res = run_study("lifelong", ["stable"], [0], 1, progress=False, steps=(30, 30, 30), context=False)

    def interrupted(*a, **k):
        raise RuntimeError("ffmpeg exited: broken pipe")  # what mediapy raises when Ctrl-C killed ffmpeg

    monkeypatch.setattr(report, "render_video", interrupted)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        report.write_run(res, out, video=True, draw_figures=False)  # the video comes after the figures either way
    assert (out / "report.md").is_file() and (out / "metrics.json").is_file()
    assert "video interrupted" in (out / INCOMPLETE).read_text()
    assert json.loads((out / MANIFEST).read_text())["complete"] is False and not (out / LOCK).exists()


# ----------------------------------------------------------------------------- issue 20: overwrite, kinds, the OS lock, verify
from lhl_mujoco.runs.rundir import PREVIOUS, inspect, verify  # noqa: E402


def _complete_run(out, files=None):
    rd = RunDirectory.open(out)
    for name, text in (files or {"metrics.json": "{}", "records/a.npz": "a"}).items():
        rd.write_text(name, text)
    rd.finish(command="lhl-mujoco test")
    return out


def test_overwrite_refuses_a_directory_lhl_mujoco_did_not_write(tmp_path):
    d = tmp_path / "project"
    (d / "src" / ".git").mkdir(parents=True)
    (d / "important.txt").write_text("x")
    with pytest.raises(ConfigError, match="important.txt, src/.*replaces only a run directory"):
        RunDirectory.open(d, overwrite=True)
    assert sorted(os.listdir(d)) == ["important.txt", "src"] and (d / "src" / ".git").is_dir()


def test_overwrite_refuses_a_run_holding_a_users_file(tmp_path):
    out = _complete_run(tmp_path / "run")
    (out / "notes.txt").write_text("mine")
    (out / "records" / "mine.npz").write_text("mine too")
    with pytest.raises(ConfigError, match="notes.txt, records/mine.npz, which lhl-mujoco did not write"):
        RunDirectory.open(out, overwrite=True)
    assert verify(out)[1] == ["not in the manifest: notes.txt", "not in the manifest: records/mine.npz"]


def test_the_old_run_is_kept_until_the_new_one_completes(tmp_path):
    out = _complete_run(tmp_path / "run", {"metrics.json": "old", "old.png": "old"})
    rd = RunDirectory.open(out, overwrite=True)
    assert (out / PREVIOUS / "old.png").read_text() == "old" and not (out / "old.png").exists()
    rd.write_text("metrics.json", "new")
    rd.finish(command="new")
    assert not (out / PREVIOUS).exists() and not (out / "old.png").exists() and verify(out)[0]


def test_a_failed_overwrite_that_wrote_nothing_puts_the_old_run_back(tmp_path):
    out = _complete_run(tmp_path / "run")
    before = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(RuntimeError):
        with RunDirectory.open(out, overwrite=True):
            raise RuntimeError("a bug before the first file")
    assert {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before and verify(out)[0]


def test_a_failed_overwrite_that_wrote_something_keeps_both(tmp_path):
    out = _complete_run(tmp_path / "run", {"metrics.json": "old"})
    with pytest.raises(KeyboardInterrupt):
        with RunDirectory.open(out, overwrite=True) as rd:
            rd.write_text("metrics.json", "new, partial")
            raise KeyboardInterrupt
    assert (out / "metrics.json").read_text() == "new, partial" and (out / PREVIOUS / "metrics.json").read_text() == "old"
    assert "kept, complete, in previous-run/" in (out / INCOMPLETE).read_text() and verify(out / PREVIOUS)[0]
    # the next --overwrite replaces the incomplete run, keeps the complete one until it completes, then drops it
    rd = RunDirectory.open(out, overwrite=True)
    assert not (out / "metrics.json").exists() and (out / PREVIOUS / "metrics.json").read_text() == "old"
    rd.write_text("metrics.json", "newer")
    rd.finish()
    assert not (out / PREVIOUS).exists() and verify(out)[0]


def test_a_run_that_fails_before_writing_leaves_no_new_directory(tmp_path):
    out = tmp_path / "new"
    with pytest.raises(RuntimeError):
        with RunDirectory.open(out):
            raise RuntimeError("nothing was computed")
    assert not out.exists()


def test_kinds_never_mix(tmp_path):
    run = _complete_run(tmp_path / "run")
    with pytest.raises(ConfigError, match="holds a run, not a sweep"):
        RunDirectory.open(run, kind="sweep", resume=True)
    sweep = tmp_path / "sweep"
    RunDirectory.open(sweep, kind="sweep", resume=True).finish()
    assert inspect(sweep).kind == "sweep" and json.loads((sweep / MANIFEST).read_text())["kind"] == "sweep"
    with pytest.raises(ConfigError, match="holds a sweep, not a run"):
        RunDirectory.open(sweep, overwrite=True)


def test_resume_keeps_the_rollouts_and_refuses_a_complete_run(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        with RunDirectory.open(out) as rd:
            rd.write_text("rollouts/a.npz", "a")
            rd.write_text("report.md", "partial")
            raise KeyboardInterrupt
    rd = RunDirectory.open(out, resume=True)
    assert (out / "rollouts" / "a.npz").is_file() and not (out / "report.md").exists()  # a partial write is redone
    rd.write_text("report.md", "whole")
    rd.finish()
    assert not (out / "rollouts").exists() and verify(out)[0]  # the checkpoints go once the run is complete
    with pytest.raises(ConfigError, match="complete run: nothing to resume"):
        RunDirectory.open(out, resume=True)


def test_verify_reports_missing_changed_and_incomplete(tmp_path):
    out = _complete_run(tmp_path / "run")
    assert verify(out) == (True, [])
    (out / "metrics.json").write_text('{"edited": 1}')
    (out / "records" / "a.npz").unlink()
    ok, notes = verify(out)
    assert not ok and notes == ["changed: metrics.json (its SHA-256 no longer matches the manifest)", "missing: records/a.npz"]
    with pytest.raises(ConfigError, match="not a directory lhl-mujoco wrote"):
        verify(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with RunDirectory.open(tmp_path / "cut") as rd:
            rd.write_text("x.txt", "x")
            raise KeyboardInterrupt
    ok, notes = verify(tmp_path / "cut")
    assert not ok and notes[0].startswith("incomplete: interrupted")


LOCK_RACE = """
import multiprocessing as mp, os, sys
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.rundir import RunDirectory

def contend(path, barrier, q):
    barrier.wait()
    try:
        rd = RunDirectory.open(path, overwrite=True)
    except ConfigError:
        q.put("refused")
        return
    except Exception as exc:
        q.put(f"crash {type(exc).__name__}: {exc}")
        return
    q.put("held")
    try:
        barrier.wait(timeout=10)  # the other has tried while this one holds the lock
    except Exception:
        pass
    rd.finish()

if __name__ == "__main__":
    ctx = mp.get_context("fork")
    both = crashes = 0
    for t in range(int(sys.argv[2])):
        path = os.path.join(sys.argv[1], f"t{t % 3}")  # reused directories: the lock file comes and goes
        barrier, q = ctx.Barrier(2), ctx.Queue()
        ps = [ctx.Process(target=contend, args=(path, barrier, q)) for _ in range(2)]
        [p.start() for p in ps]
        got = [q.get(timeout=30) for _ in ps]
        if got.count("held") < 2:
            barrier.abort()
        [p.join() for p in ps]
        both += got.count("held") == 2
        crashes += sum(g.startswith("crash") for g in got)
        if crashes:
            print(got, file=sys.stderr)
    print(both, crashes)
"""


@pytest.mark.slow
def test_the_lock_is_never_held_twice(tmp_path):
    """Two processes open one directory at the same instant, 300 times (the pid-file lock of
    before was held by both 11 times in 300, and crashed 6 times more)."""
    r = subprocess.run([sys.executable, "-c", LOCK_RACE, str(tmp_path), "300"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["0", "0"], (r.stdout, r.stderr[-2000:])


def test_a_forked_worker_does_not_hold_the_lock(tmp_path):
    """The lock is the parent's: a worker forked while it is held does not keep it after the
    parent releases it (or dies)."""
    import multiprocessing as mp

    out = tmp_path / "run"
    rd = RunDirectory.open(out)
    ctx = mp.get_context("fork")
    ev = ctx.Event()
    p = ctx.Process(target=ev.wait, args=(30,))
    p.start()
    try:
        rd.release()
        RunDirectory.open(out, overwrite=True).release()  # free, though the worker still runs
    finally:
        ev.set()
        p.join()
