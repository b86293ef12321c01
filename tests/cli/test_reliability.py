"""Hostile and careless input, interrupts and run directories (issue 10): every outcome is a
valid run or a one-line error that names the key, and a run directory is never a mix."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from lhl_mujoco.cli import main
from lhl_mujoco.cli._common import write_interrupted
from lhl_mujoco.errors import RunInterrupted, ScenarioError
from lhl_mujoco.runs.rundir import RunDirectory
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.spec import RunSpec
from lhl_mujoco.runs.studies import StudyResult, partial_result, run_many

ROOT = Path(__file__).resolve().parents[2]
SCEN = """
name = "t"
seeds = [0]
[plant]
engine = "analytic"
[[task]]
reference = "sinusoid"
steps = 40
"""


def _scenario(tmp_path, text=SCEN, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_line_error(capsys, argv, *needles):
    """main(argv) exits 2 (a SystemExit from argparse or a return) with one stderr line naming ``needles``."""
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith("lhl-mujoco: error:"), err
    for n in needles:
        assert n in err[0], err[0]
    return err[0]


# ----------------------------------------------------------------------------- 1. CLI and run directories
def test_out_is_checked_before_any_computation(tmp_path, capsys, monkeypatch):
    p = _scenario(tmp_path)
    calls = []
    monkeypatch.setattr("lhl_mujoco.cli.run.run_many", lambda *a, **k: calls.append(1))
    (tmp_path / "afile").write_text("x")
    _one_line_error(capsys, ["run", str(p), "--out", str(tmp_path / "afile"), "--no-video"], "is a file")
    full = tmp_path / "full"
    full.mkdir()
    (full / "old.txt").write_text("old")
    _one_line_error(capsys, ["run", str(p), "--out", str(full), "--no-video"], "not empty", "old.txt", "not a directory lhl-mujoco wrote")
    _one_line_error(capsys, ["run", str(p), "--out", str(full), "--no-video", "--overwrite"], "old.txt", "replaces only a run directory")
    assert not calls and (full / "old.txt").read_text() == "old" and sorted(os.listdir(full)) == ["old.txt"]


def test_overwrite_replaces_the_old_run_and_reproduce_line_records_options(tmp_path, capsys):
    p = _scenario(tmp_path, SCEN.replace("seeds = [0]", "seeds = [0, 1]"))
    out = tmp_path / "out"
    first = _scenario(tmp_path, SCEN.replace('name = "t"', 'name = "old"'), name="old.toml")
    assert main(["run", str(first), "--out", str(out), "--no-video", "--no-figures", "--quiet", "--workers", "1", "--backend", "numpy"]) == 0
    stale = sorted(p.relative_to(out).as_posix() for p in (out / "records").iterdir())
    assert stale and all("old_" in n for n in stale)
    assert main(["run", str(p), "--out", str(out), "--no-video", "--no-figures", "--quiet", "--workers", "1", "--overwrite",
                 "--backend", "numpy", "--seeds", "0,2"]) == 0
    assert not any((out / n).exists() for n in stale) and not (out / "INCOMPLETE").exists() and not (out / "previous-run").exists()
    m = json.loads((out / "metrics.json").read_text())
    for opt in ("--seeds 0,2", "--plant analytic", "--backend numpy", "--no-video", "--no-figures", "--out"):
        assert opt in m["command"], m["command"]
    assert m["command"] in (out / "report.md").read_text()
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] and "metrics.json" in man["files"]


def test_no_figures_writes_the_numbers_and_says_the_figures_were_skipped(tmp_path, capsys):
    """``--no-figures``: metrics, tables, records and both reports, no PNG; report.md says why there
    are none, the Reproduce-with line keeps the option, and the run is complete."""
    from lhl_mujoco.analysis.report import FIGURES_SKIPPED

    out = tmp_path / "out"
    assert main(["run", str(_scenario(tmp_path)), "--out", str(out), "--no-video", "--no-figures", "--quiet", "--workers", "1",
                 "--backend", "numpy"]) == 0
    assert "no figures (--no-figures)" in capsys.readouterr().out
    assert not list(out.rglob("*.png")) and not list(out.rglob("*.svg"))
    report = (out / "report.md").read_text()
    assert "## Figures" in report and FIGURES_SKIPPED in report and "![" not in report
    assert "| stable |" in report  # the tables are there
    assert "--no-figures" in json.loads((out / "metrics.json").read_text())["command"]
    assert "data:image/png" not in (out / "report.html").read_text() and "--no-figures" in (out / "report.html").read_text()
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] and "records/t_stable_seed0.npz" in man["files"]
    assert main(["verify", str(out)]) == 0


@pytest.mark.parametrize("argv,needle", [
    (["--workers", "0"], "--workers"), (["--workers", "two"], "--workers"), (["--workers", "-3"], "--workers"),
    (["--seeds", "0,0"], "more than once"), (["--seeds", "3-1"], "--seeds"), (["--seeds", "-1"], "--seeds"),
])
def test_bad_run_options_are_one_line(tmp_path, capsys, argv, needle):
    _one_line_error(capsys, ["run", str(_scenario(tmp_path)), "--out", str(tmp_path / "o"), *argv], needle)


def test_every_option_has_help_with_its_default():
    from lhl_mujoco.cli import build_parser

    ap = build_parser()
    for action in ap._subparsers._group_actions:
        for name in ("run", "reproduce"):
            for a in action.choices[name]._actions:
                if a.dest in ("help",):
                    continue
                assert a.help and ("default" in a.help or not a.option_strings), (name, a.dest, a.help)


def test_preset_families_are_accepted_by_presets_and_preset(capsys):
    assert main(["presets", "paper"]) == 0
    out = capsys.readouterr().out
    assert "paper-lifelong" in out and "no-lhl" in out
    from lhl_mujoco.cli._common import families

    assert families("paper", "lifelong") == ["paper"]


def test_preset_dump_only_with_verbose(tmp_path, capsys):
    p = _scenario(tmp_path)
    assert main(["run", str(p), "--out", str(tmp_path / "a"), "--no-video", "--no-figures", "--quiet", "--workers", "1"]) == 0
    def dumped(out):  # the preset's dump has a line "critic:" (a verdict sentence may say "the critic: ...")
        return any(line.strip() == "critic:" for line in out.splitlines())

    assert not dumped(capsys.readouterr().out)
    assert main(["run", str(p), "--out", str(tmp_path / "b"), "--no-video", "--no-figures", "--quiet", "--workers", "1", "--verbose"]) == 0
    assert dumped(capsys.readouterr().out)


def test_analytic_plant_on_another_model_is_refused(tmp_path, capsys):
    model = ROOT / "models" / "three_link_arm.xml"
    p = _scenario(tmp_path, f'name = "three"\n[plant]\nmodel = "{model}"\n[[task]]\nreference = "setpoint"\n'
                            'position = [0.1, 0.1, 0.1]\nsteps = 20\n')
    _one_line_error(capsys, ["run", str(p), "--plant", "analytic", "--out", str(tmp_path / "o"), "--no-video"], "analytic")
    with pytest.raises(ScenarioError, match="analytic"):
        scenario_specs(load_scenario(p), plant="analytic")


@pytest.mark.parametrize("name", ["../../x", "/abs/x", "a/b", "..", "bad\x00name", "tab\tname"])
def test_scenario_names_cannot_leave_the_run_directory(tmp_path, name):
    p = _scenario(tmp_path, SCEN.replace('name = "t"', f"name = {json.dumps(name)}"))
    with pytest.raises(ScenarioError, match="name"):
        load_scenario(p)


def test_render_check_comes_before_computation(tmp_path, capsys, monkeypatch):
    from lhl_mujoco.errors import RenderError

    def no_gl(*a, **k):
        raise RenderError("off-screen rendering is not available (MUJOCO_GL=none): test")

    monkeypatch.setattr("lhl_mujoco.cli._common.check_rendering", no_gl)
    calls = []
    monkeypatch.setattr("lhl_mujoco.cli.reproduce.run_study", lambda *a, **k: calls.append(1))
    _one_line_error(capsys, ["reproduce", "hybrid", "--out", str(tmp_path / "o")], "rendering")
    assert not calls and not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- 2. interrupts
def _short(label, seed, steps=30, controller="u0"):
    return RunSpec(label=label, controller=controller, seed=seed, plant="analytic", steps=(steps,), cost_preset="stable",
                   backend="numpy")


def test_interrupted_study_is_written_as_an_incomplete_run(tmp_path):
    specs = [_short("stable", 0, controller="stable"), _short("stable", 1, controller="stable"), _short("u0", 0), _short("u0", 1)]
    fam = {"t": {"method": "stable", "baseline": "stable", "labels": ["stable", "u0"], "cost_preset": "stable", "overrides": ()}}
    done = run_many(specs[:1] + specs[2:3], 1, progress=False)
    recs = [done[0], None, done[1], None]
    exc = RunInterrupted(recs, specs)
    rd = RunDirectory.open(tmp_path / "o")
    part = partial_result(StudyResult("scenario", recs, specs, fam, {"plant": "analytic", "seeds": [0, 1]}))
    assert len(part.records) == 2
    assert write_interrupted(exc, part, rd, "lhl-mujoco run x", draw_figures=False) == 130
    out = tmp_path / "o"
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] is False and "2 of 4" in man["incomplete_reason"]
    assert "interrupted" in (out / "INCOMPLETE").read_text()
    assert "Incomplete run" in (out / "report.md").read_text()
    assert not (out / ".lock").exists()


INTERRUPT_SCRIPT = textwrap.dedent("""
    import sys, time
    from lhl_mujoco.errors import RunInterrupted
    from lhl_mujoco.runs.spec import RunSpec
    from lhl_mujoco.runs.studies import run_many
    def spec(seed, steps):
        return RunSpec(label="u0", controller="u0", seed=seed, plant="analytic", steps=(steps,), cost_preset="stable")
    specs = [spec(0, 20), spec(1, 20), spec(2, 1_500_000), spec(3, 1_500_000)]
    print("STARTED", flush=True)
    try:
        run_many(specs, 2, progress=False)
    except RunInterrupted as exc:
        print("INTERRUPTED", [r is not None for r in exc.records], flush=True)
        sys.exit(130)
    print("FINISHED", flush=True)
""")


def _interruptible(args, **kw):
    """``subprocess.Popen`` whose child Python takes SIGINT as Ctrl-C, whatever this process inherited.

    Started with SIGINT ignored (pytest run as a background job: ``cmd &`` in a script, nohup,
    a CI runner), this process passes the ignore on through fork and exec, and Python then sets
    no KeyboardInterrupt handler: the child never sees the test's SIGINT and the test waits out
    its timeout (this, not the code, failed these tests in background full-suite runs).  The
    child gets SIGINT's default back; a normal run is left as it is."""
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        return subprocess.Popen(args, **kw)
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # inherited through exec as "default", so Python handles it
    try:
        return subprocess.Popen(args, **kw)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _kill_group(proc):
    """Whatever happened, leave no process of the test behind (workers ignore SIGINT)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def _children(pid):
    try:
        out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    except FileNotFoundError:  # pragma: no cover
        return []
    return [int(p) for p in out]


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.signals
def test_ctrl_c_stops_every_worker_and_keeps_finished_runs(tmp_path):
    proc = _interruptible([sys.executable, "-c", INTERRUPT_SCRIPT], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path, start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == "STARTED"
        t_end = time.time() + 120
        while len(_children(proc.pid)) < 2 and time.time() < t_end:  # the workers run
            time.sleep(0.2)
        time.sleep(8)  # the two short rollouts finish, the two long ones run
        workers = _children(proc.pid)
        time.sleep(0.5)
        t0 = time.time()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        elapsed = time.time() - t0
        time.sleep(0.5)
        alive = [p for p in workers if os.path.exists(f"/proc/{p}") and "Z" not in Path(f"/proc/{p}/stat").read_text().split()[2]]
    finally:
        _kill_group(proc)  # after the checks: whatever happened, no worker outlives the test
    assert proc.returncode == 130, out
    assert "INTERRUPTED [True, True, False, False]" in out
    assert elapsed < 5, elapsed
    assert not alive, alive


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.signals
def test_ctrl_c_on_the_cli_leaves_an_incomplete_run_that_says_so(tmp_path):
    # 30 000 numpy steps (30-45 s) outlast the interrupt by far; the records stay small (a run 10x as long
    # once failed with an unexplained ENOMEM in a full-suite run)
    p = _scenario(tmp_path, SCEN.replace("steps = 40", "steps = 30000").replace("seeds = [0]", "seeds = [0, 1]"))
    out = tmp_path / "o"
    proc = _interruptible([sys.executable, "-m", "lhl_mujoco", "run", str(p), "--out", str(out), "--no-video", "--no-figures",
                             "--workers", "2", "--backend", "numpy"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        t_end = time.time() + 120
        while len(_children(proc.pid)) < 2 and time.time() < t_end:  # the workers run
            time.sleep(0.2)
        time.sleep(1)
        t0 = time.time()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        elapsed = time.time() - t0
    finally:
        _kill_group(proc)
    assert proc.returncode == 130, err
    assert elapsed < 8, elapsed
    assert "interrupted" in err and "Traceback" not in err
    assert (out / "manifest.json").is_file(), (err, sorted(os.listdir(out)))
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] is False and "interrupted" in (out / "INCOMPLETE").read_text()
    assert not (out / ".lock").exists()


def test_reliability_doc_has_the_probe_table():
    """docs/reliability.md is written by docs/tools/probes.py: at least 40 probes, all as asked."""
    text = (ROOT / "docs" / "reliability.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln.split("|")[1].strip().isdigit()]
    assert len(rows) >= 40 and all(ln.rstrip().endswith("| yes |") for ln in rows)
    assert (ROOT / "docs" / "tools" / "probes.py").is_file()


def test_reproduce_records_every_option_that_shaped_the_run(tmp_path, monkeypatch, capsys):
    """The Reproduce-with line comes from the parsed, resolved options (defaults written out)."""
    def interrupted(kind, fams, seeds, workers, **kw):
        raise RunInterrupted([None], [None])

    monkeypatch.setattr("lhl_mujoco.cli.reproduce.run_study", interrupted)
    out = tmp_path / "o"
    assert main(["reproduce", "hybrid", "--out", str(out), "--no-video", "--plant", "analytic", "--seeds", "0,3",
                 "--steps", "50", "--L", "0,2", "--preset", "stable"]) == 130
    cmd = json.loads((out / "manifest.json").read_text())["command"]
    for opt in ("reproduce hybrid", "--preset stable", "--seeds 0,3", "--plant analytic", "--backend numba", "--steps 50",
                "--L 0,2", "--no-video"):
        assert opt in cmd, cmd


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.signals
def test_workers_do_not_outlive_a_killed_parent(tmp_path):
    """kill -9 of the parent (which cannot stop its workers) still ends them: they ignore SIGINT,
    so the kernel's parent-death signal is what keeps them from running on as orphans."""
    proc = subprocess.Popen([sys.executable, "-c", INTERRUPT_SCRIPT], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path, start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == "STARTED"
        t_end = time.time() + 120
        while len(_children(proc.pid)) < 2 and time.time() < t_end:
            time.sleep(0.2)
        workers = _children(proc.pid)
        assert workers
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t_end = time.time() + 10
        alive = workers
        while alive and time.time() < t_end:
            time.sleep(0.2)
            alive = [p for p in workers if os.path.exists(f"/proc/{p}") and "Z" not in Path(f"/proc/{p}/stat").read_text().split()[2]]
    finally:
        _kill_group(proc)
    assert not alive, alive


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.signals
def test_a_killed_worker_loses_only_its_rollout_and_resume_finishes_the_run(tmp_path):
    """kill -9 of one worker of --workers 2: the other rollouts finish and are kept, the lost one is
    named (exit 1, no 'internal error'), and --resume runs only that one."""
    p = _scenario(tmp_path, SCEN.replace("steps = 40", "steps = 1500").replace("seeds = [0]", "seeds = [0, 1]"))
    out = tmp_path / "o"
    argv = [sys.executable, "-m", "lhl_mujoco", "run", str(p), "--out", str(out), "--no-video", "--no-figures", "--workers", "2",
            "--backend", "numpy", "--quiet"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        t_end = time.time() + 120
        while len(_children(proc.pid)) < 2 and time.time() < t_end:  # both learners run
            time.sleep(0.1)
        victim = _children(proc.pid)[0]
        time.sleep(0.5)
        os.kill(victim, signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
    finally:
        _kill_group(proc)
    assert proc.returncode == 1, err
    assert "internal error" not in err and "Traceback" not in err and "1 of 4 rollouts were lost" in err and "--resume" in err
    reason = (out / "INCOMPLETE").read_text()
    assert "killed by SIGKILL" in reason and "stable seed" in reason
    assert len(list((out / "rollouts").glob("*.npz"))) == 3  # the finished ones, kept
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    r = subprocess.run(argv + ["--resume"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "resuming: 3 of 4 rollouts already finished" in r.stdout
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] and not (out / "INCOMPLETE").exists() and not (out / "rollouts").exists()
    assert main(["verify", str(out)]) == 0


def test_a_model_mujoco_warns_about_is_still_a_one_line_error(tmp_path, capsys, monkeypatch):
    """MuJoCo warns (a singular inertia) while the free-joint arm loads; the bad-input error stays one line,
    and the warning is not appended to a MUJOCO_LOG.TXT in the working directory."""
    monkeypatch.chdir(tmp_path)
    arm = (ROOT / "models" / "two_link_arm.xml").read_text()
    (tmp_path / "arm_free.xml").write_text(arm.replace('<joint name="shoulder"/>', '<freejoint name="shoulder"/>'))
    p = _scenario(tmp_path, 'name = "free"\n[plant]\nmodel = "arm_free.xml"\n[[task]]\nreference = "sinusoid"\nsteps = 30\n')
    _one_line_error(capsys, ["run", str(p), "--out", str(tmp_path / "o"), "--no-video", "--quiet", "--workers", "1"],
                    "'shoulder' is a free joint")
    assert not (tmp_path / "o").exists() and not (tmp_path / "MUJOCO_LOG.TXT").exists()
