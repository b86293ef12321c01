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


@pytest.mark.slow
def test_ctrl_c_during_the_video_keeps_the_rest(tmp_path, monkeypatch):
    from lhl_mujoco.analysis import report
    from lhl_mujoco.runs.studies import run_study

    res = run_study("lifelong", ["stable"], [0], 1, progress=False, steps=(30, 30, 30), context=False)

    def interrupted(*a, **k):
        raise RuntimeError("ffmpeg exited: broken pipe")  # what mediapy raises when Ctrl-C killed ffmpeg

    monkeypatch.setattr(report, "render_video", interrupted)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        report.write_run(res, out, video=True)
    assert (out / "report.md").is_file() and (out / "metrics.json").is_file()
    assert "video interrupted" in (out / INCOMPLETE).read_text()
    assert json.loads((out / MANIFEST).read_text())["complete"] is False and not (out / LOCK).exists()
