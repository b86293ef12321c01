"""Sweeps: validation, content-hashed resumable runs, merged results, local and Ray engines."""
from __future__ import annotations

import csv
import json

import pytest

from lhl_mujoco.analysis.sweep import load_sweep, run_sweep, sweep_units
from lhl_mujoco.cli import main
from lhl_mujoco.errors import ConfigError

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
