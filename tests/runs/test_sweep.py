"""Sweeps: validation, content-hashed resumable runs, merged results, local and Ray engines."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lhl_mujoco.analysis.sweep import run_sweep
from lhl_mujoco.cli import main
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.rundir import RunDirectory, verify
from lhl_mujoco.runs.sweep import count_units, load_sweep, sweep_units

SWEEP = """
name = "t"
seeds = 2
presets = ["stable"]
baseline = "stable-hybrid-only"
steps = [40, 40, 40]
backend = "numpy"
[grid]
"actor.lambda_a" = [1.0, 10.0]
"actor.alpha_u" = [0.01, 0.02]
[plot]
x = "actor.lambda_a"
y = "actor.alpha_u"
"""


@pytest.fixture
def sweep_file(tmp_path):
    p = tmp_path / "sweep.toml"
    p.write_text(SWEEP)
    return p


@pytest.mark.parametrize("edit,match", [
    (("seeds = 2", "seeds = [0, 0]"), "seeds: seeds must be a non-empty list of unique"),
    (("seeds = 2", "seeds = true"), "seeds"),
    (('presets = ["stable"]', 'presets = ["nope"]'), "unknown preset 'nope'"),
    (('name = "t"', 'name = "../../x"'), "path separator"),
    (('"actor.alpha_u" = [0.01, 0.02]', '"actor.nope" = [1]'), "unknown config key 'actor.nope'"),
    (('backend = "numpy"', 'backend = "gpu"'), "unknown backend 'gpu'"),
    (('backend = "numpy"', 'backend = "numpy"\nextra = 1'), "extra: unknown key"),
    (('x = "actor.lambda_a"', 'x = "critic.L"'), "not an axis of the sweep"),
    (("steps = [40, 40, 40]", "steps = [40, -1, 40]"), "steps must be positive"),
    (('y = "actor.alpha_u"', 'y = "actor.alpha_u"\nvalue = "mean"'), "plot.value: Input should be 'rms_reduction', 'tail' or"),
    (('backend = "numpy"', 'backend = "numpy"\ndiagnostics = {every = -1}'), "diagnostics.every: Input should be greater than"),
    (('backend = "numpy"', 'backend = "numpy"\ndiagnostics = {often = 1}'), "diagnostics.often: unknown key"),
    (('backend = "numpy"', 'backend = "numpy"\ndiagnostics = {every = 0, mc_states = 2}'), "diagnostics.mc_states = 2 needs the diagnostic on"),
    (('y = "actor.alpha_u"', 'y = "actor.alpha_u"\nvalue = "feedforward_within"\n[diagnostics]\nevery = 0'),
     "plot.value = 'feedforward_within' needs the diagnostic on"),
])
def test_bad_sweep_files_name_the_key(tmp_path, edit, match):
    p = tmp_path / "s.toml"
    p.write_text(SWEEP.replace(*edit))
    with pytest.raises(ConfigError, match=match):
        load_sweep(p)


def test_units_are_keyed_by_content(sweep_file):
    spec, base = load_sweep(sweep_file)
    units = sweep_units(spec, base)
    assert len(units) == 2 * 2 * 2 * 2 and len({u["key"] for u in units}) == len(units)
    assert len({u["cell"] for u in units}) == 4
    # the same settings give the same keys; another setting gives another key
    assert [u["key"] for u in sweep_units(spec, base)] == [u["key"] for u in units]
    other = spec.model_copy(update={"steps": [40, 40, 41]})
    assert not {u["key"] for u in sweep_units(other, base)} & {u["key"] for u in units}


@pytest.mark.slow
def test_local_sweep_resumes_and_merges(sweep_file, tmp_path):
    out = tmp_path / "out"
    res = run_sweep(sweep_file, out, workers=2, progress=False)
    assert res == {**res, "ran": 16, "skipped": 0}
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 16 * 3 and {r["task"] for r in rows} == {"1", "2", "3"}
    assert {"feedforward_within", "gain_sign_right", "clipped_fraction"} <= set(rows[0])
    assert {r["axis:actor.lambda_a"] for r in rows} == {"1.0", "10.0"}
    m = json.loads((out / "metrics.json").read_text())
    cell = next(iter(m["cells"].values()))
    assert cell["last_task_rms_reduction"]["n"] == 2 and cell["roles"]["method"]["tasks"][2]["rms_error"]["n"] == 2
    assert (out / "sweep_heatmap.png").stat().st_size > 5000 and (out / "sweep_heatmap.svg").is_file()
    # a killed sweep resumes: remove two finished runs, rerun, only those two run again
    for f in sorted((out / "units").glob("*.json"))[:2]:
        f.unlink()
    again = run_sweep(sweep_file, out, workers=1, progress=False)
    assert again["ran"] == 2 and again["skipped"] == 14
    assert json.loads((out / "metrics.json").read_text())["cells"] == m["cells"]  # the same numbers


def test_the_diagnostic_runs_on_every_learning_run_unless_turned_off(sweep_file, tmp_path):
    """Default every = 100 for the paper's schedule; a scenario's own [diagnostics] table; the sweep's table over both."""
    spec, base = load_sweep(sweep_file)
    assert {(u["spec"].diagnose_every, u["spec"].diagnose_mc) for u in sweep_units(spec, base)} == {(100, 0)}
    off = tmp_path / "off.toml"
    off.write_text(SWEEP.replace('backend = "numpy"', 'backend = "numpy"\n[diagnostics]\nevery = 0'))
    spec_off, _ = load_sweep(off)
    units_off = sweep_units(spec_off, base)
    assert {u["spec"].diagnose_every for u in units_off} == {0}
    assert not {u["key"] for u in units_off} & {u["key"] for u in sweep_units(spec, base)}  # another setting, other runs
    sc = tmp_path / "scen.toml"
    sc.write_text('name = "sc"\n[diagnostics]\nevery = 50\nmc_states = 2\n[[task]]\nreference = "sinusoid"\nsteps = 30\n')
    sw = tmp_path / "sw.toml"
    sw.write_text('name = "w"\nscenarios = ["scen.toml"]\nbackend = "numpy"\n')
    spec_sc, base_sc = load_sweep(sw)
    assert {(u["spec"].diagnose_every, u["spec"].diagnose_mc) for u in sweep_units(spec_sc, base_sc)} == {(50, 2)}
    sw.write_text('name = "w"\nscenarios = ["scen.toml"]\nbackend = "numpy"\n[diagnostics]\nevery = 20\n')
    spec_sc, base_sc = load_sweep(sw)
    assert {(u["spec"].diagnose_every, u["spec"].diagnose_mc) for u in sweep_units(spec_sc, base_sc)} == {(20, 0)}


def _op(task, ff, g=(30.0, 10.0), kc=(-50.0, -20.0), kt=(-40.0, -10.0), clipped=0.5):
    return {"task": task, "q": [0.0, 0.0], "feedforward": list(ff), "holding_torque": list(g),
            "greedy_gain_critic": [[kc[0], 0.0], [0.0, kc[1]]], "greedy_gain_true": [[kt[0], 0.0], [0.0, kt[1]]],
            "clipped_fraction": clipped}


def test_merge_states_where_the_feedforward_is_right(tmp_path):
    """Hand-made units: results.csv carries each run's verdicts at each task's point, metrics.json the
    seeds right at every point, and the feed-forward heat map shows n_within / n."""
    from lhl_mujoco.analysis.sweep import merge

    sw = tmp_path / "s.toml"
    sw.write_text(SWEEP.replace('y = "actor.alpha_u"', 'y = "actor.alpha_u"\nvalue = "feedforward_within"'))
    spec, base = load_sweep(sw)
    units = sweep_units(spec, base)
    (tmp_path / "units").mkdir()
    task = {"rms_error": 0.1, "final_rms_error": 0.05, "cost": 1.0, "diverged": False}
    for u in units:
        seed = u["spec"].seed
        # seed 0: right at both points; seed 1: 20 % over on joint 1 at task 2, and the critic gain's sign wrong there
        ops = [_op(0, (31.0, 10.5)), _op(1, (31.0, 9.5) if seed == 0 else (36.0, 9.5), kc=(-50.0, -20.0) if seed == 0 else (50.0, -20.0))]
        m = {"diverged_at": None, "tasks": [{"task": i, **task} for i in range(2)], "total": {"cost": 2.0}, "operating_points": ops}
        (tmp_path / "units" / f"{u['key']}.json").write_text(json.dumps({"controller": u["spec"].controller, "seed": seed, "metrics": m}))
    metrics = merge(spec, units, tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    r1 = [r for r in rows if r["seed"] == "1" and r["task"] == "2"][0]
    assert (r1["feedforward_within"], r1["gain_sign_right"]) == ("False", "False")
    assert float(r1["feedforward_error"]) == pytest.approx(0.2)
    r0 = [r for r in rows if r["seed"] == "0" and r["task"] == "2"][0]
    assert (r0["feedforward_within"], r0["gain_sign_right"], r0["clipped_fraction"]) == ("True", "True", "0.5")
    cell = next(iter(metrics["cells"].values()))
    meth = cell["roles"]["method"]
    assert meth["feedforward_within_all"] == {"n_within": 1, "n": 2}
    assert [t["n_feedforward_within"] for t in meth["operating_points"]] == [2, 1]
    assert [t["n_gain_sign_right"] for t in meth["operating_points"]] == [2, 1]
    assert (tmp_path / "sweep_heatmap.png").stat().st_size > 5000
    from lhl_mujoco.analysis.sweep import _square

    assert _square(cell, "feedforward_within", True) == (0.5, "1/2")
    assert _square(cell, "tail", True) == (0.05, "0.050\nn=2")


def test_other_sweep_in_same_directory_refused(sweep_file, tmp_path):
    out = tmp_path / "out"
    (out).mkdir()
    (out / "sweep.json").write_text(json.dumps({"sweep": {"name": "other"}, "version": "0"}))
    with pytest.raises(ConfigError, match="holds a sweep with other settings"):
        run_sweep(sweep_file, out, progress=False)


@pytest.mark.slow
def test_cli_sweep(sweep_file, tmp_path, capsys):
    assert main(["sweep", str(sweep_file), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet"]) == 0
    assert "16 runs now" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["sweep", str(sweep_file), "--workers", "0"])
    assert e.value.code == 2


@pytest.mark.slow
def test_ray_engine_matches_local(sweep_file, tmp_path):
    pytest.importorskip("ray")
    local = run_sweep(sweep_file, tmp_path / "local", workers=1, progress=False)
    ray_res = run_sweep(sweep_file, tmp_path / "ray", engine="ray", workers=2, progress=False)
    assert ray_res["ran"] == 16
    assert ray_res["metrics"]["cells"] == local["metrics"]["cells"]


# ----------------------------------------------------------------------------- issue 20: stale units, sizes, kinds, the lock

ARM = Path(__file__).resolve().parents[2] / "models" / "two_link_arm.xml"


def _model_sweep(tmp_path, masses="1"):
    model = tmp_path / "arm.xml"
    model.write_text(ARM.read_text().replace('mass="1"', f'mass="{masses}"'))
    sc = tmp_path / "scen.toml"
    sc.write_text('name = "st"\n[plant]\nmodel = "arm.xml"\n[[task]]\nreference = "sinusoid"\nsteps = 30\n')
    sw = tmp_path / "sw.toml"
    sw.write_text('name = "stale"\nseeds = 1\nscenarios = ["scen.toml"]\nbackend = "numpy"\n')
    return sw, model, sc


def test_unit_keys_hash_the_model_bytes_and_the_scenario(tmp_path):
    sw, model, sc = _model_sweep(tmp_path)
    spec, base = load_sweep(sw)
    key = sweep_units(spec, base)[0]["key"]
    model.write_text(model.read_text().replace('mass="1"', 'mass="2"'))  # same path, other masses
    heavier = sweep_units(spec, base)[0]["key"]
    sc.write_text(sc.read_text() + "# a comment\n")
    commented = sweep_units(spec, base)[0]["key"]
    assert len({key, heavier, commented}) == 3


def test_unit_keys_follow_included_files(tmp_path):
    (tmp_path / "body.xml").write_text("<mujoco/>")
    main = tmp_path / "main.xml"
    main.write_text('<mujoco><include file="body.xml"/></mujoco>')
    from lhl_mujoco.runs.keys import files_digest, model_files

    files = model_files(main)
    assert files == [main.resolve(), (tmp_path / "body.xml").resolve()]
    before = files_digest(files)
    (tmp_path / "body.xml").write_text("<mujoco><!-- edited --></mujoco>")
    assert files_digest(model_files(main)) != before


@pytest.mark.slow
def test_a_stale_model_is_run_again(tmp_path):
    """After the MJCF's masses change (same path), a rerun runs the unit again instead of
    reporting '0 runs now, 1 already done' with the old model's numbers."""
    sw, model, _ = _model_sweep(tmp_path)
    out = tmp_path / "out"
    first = run_sweep(sw, out, workers=1, progress=False)
    again = run_sweep(sw, out, workers=1, progress=False)
    assert (first["ran"], again["ran"], again["skipped"]) == (1, 0, 1)
    model.write_text(model.read_text().replace('mass="1"', 'mass="2"'))
    stale = run_sweep(sw, out, workers=1, progress=False)
    assert (stale["ran"], stale["skipped"]) == (1, 0)
    rms = [c["roles"]["method"]["tasks"][0]["rms_error"]["mean"] for m in (first, stale) for c in m["metrics"]["cells"].values()]
    assert rms[0] != rms[1]
    assert verify(out)[0]


@pytest.mark.parametrize("body,match", [
    ('name = "s"\nseeds = 1000000000\n', "1000000000 seeds is more than"),
    ('name = "g"\n[grid]\n' + "".join(f'"{k}" = [{", ".join(str(0.01 + i / 100) for i in range(20))}]\n'
                                      for k in ("gamma", "kp", "kd", "noise_std", "actor.lambda_a", "actor.alpha_u", "actor.k_v", "critic.k_v")),
     "25600000000 runs; more than"),
    ('name = "t"\nsteps = [1000000000000]\n', "GiB of records"),
])
def test_sizes_are_counted_before_anything_is_built(tmp_path, body, match):
    p = tmp_path / "s.toml"
    p.write_text(body)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=match):
        run_sweep(p, tmp_path / "out", progress=False)
    assert time.perf_counter() - t0 < 5 and not (tmp_path / "out").exists()


def test_count_units_counts_without_building(sweep_file):
    spec, _ = load_sweep(sweep_file)
    assert count_units(spec) == 16 == len(sweep_units(spec, sweep_file.parent))


def test_a_sweep_is_never_written_into_a_run(sweep_file, tmp_path):
    out = tmp_path / "run"
    rd = RunDirectory.open(out)
    rd.write_text("metrics.json", "{}")
    rd.finish(command="a run")
    before = (out / "metrics.json").read_text()
    with pytest.raises(ConfigError, match="holds a run, not a sweep"):
        run_sweep(sweep_file, out, progress=False)
    assert (out / "metrics.json").read_text() == before and not (out / "units").exists() and verify(out)[0]


@pytest.mark.slow
def test_a_sweep_being_written_is_locked(sweep_file, tmp_path):
    out = tmp_path / "out"
    holder = RunDirectory.open(out, kind="sweep", resume=True)  # another sweep writes it
    try:
        r = subprocess.run([sys.executable, "-m", "lhl_mujoco", "sweep", str(sweep_file), "--out", str(out), "--quiet"],
                           capture_output=True, text=True, timeout=300)
    finally:
        holder.release()
    assert r.returncode == 2 and "in use by another run" in r.stderr
