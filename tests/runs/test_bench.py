"""The bench's loop section and argument checks, on a few hundred steps.  No timing assertions:
the figures are checked by ``lhl-mujoco bench``, not by tests."""
import numpy as np
import pytest

from lhl_mujoco.cli import main
from lhl_mujoco.runs.bench import LOOP_AIMS, format_loop, run_bench, time_loop


@pytest.mark.slow
def test_loop_section_smoke():
    r = time_loop(steps=200, blocks=2)
    assert r["steps"] == 200 and r["blocks"] == 2 and r["L"] == 10
    assert r["backend"] in ("numba", "numpy") and r["diverged_at"] == {}
    for k in ("bare", "u0", "stable", "controller"):
        assert len(r["us_per_step_blocks"][k]) == 2
        assert r["us_per_step"][k] > 0 and 0 < r["us_per_step_best"][k] <= r["us_per_step"][k]
    for k in ("u0", "stable"):
        assert np.isfinite(r["ratio"][k]) and r["ratio"][k] > 0
        assert r["aims"][k] == LOOP_AIMS[k] and r["met"][k] == (r["ratio"][k] <= LOOP_AIMS[k])
    text = "\n".join(format_loop(r))
    assert r["ratio"]["controller"] > 0 and set(r["met"]) == {"u0", "stable"}
    for word in ("bare Python loop", "u0 PD controller", "stable L=10", "callback route", "<= 1.5x", "<= 2.5x",
                 "controller alone", "floor"):
        assert word in text


@pytest.mark.parametrize("kw", [{"steps": 0}, {"steps": -3}, {"blocks": 0}, {"steps": 2.5}])
def test_loop_section_rejects_bad_sizes(kw):
    with pytest.raises(ValueError, match="positive integers"):
        time_loop(**{"steps": 10, "blocks": 1, **kw})


@pytest.mark.parametrize("kw", [{"steps": 0}, {"steps": -1}, {"repeats": 0}])
def test_run_bench_rejects_bad_sizes(kw):
    with pytest.raises(ValueError, match="positive integer"):
        run_bench(**kw)


@pytest.mark.parametrize("value", ["0", "-5", "abc", "1.5"])
def test_cli_bench_steps_must_be_positive(value, capsys):
    with pytest.raises(SystemExit) as info:
        main(["bench", "--steps", value])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "positive integer" in err and "--steps" in err


def test_cli_bench_loop_only(tmp_path, capsys):
    out = tmp_path / "loop.json"
    assert main(["bench", "--loop", "--steps", "50", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "bare Python loop" in text and "controller alone" in text and "closed loop (plant" not in text and "arms:" not in text
    import json

    assert set(json.loads(out.read_text())) == {"loop"}


def test_arms_section_smoke():
    from lhl_mujoco.runs.bench import format_arms, time_arms

    r = time_arms(steps=40, blocks=1, arms=("paper arm", "three-link"))
    assert [a["arm"] for a in r["arms"]] == ["paper arm", "three-link"] and [a["p"] for a in r["arms"]] == [45, 91]
    for a in r["arms"]:
        assert set(a["us_per_step"]) == {"bare", "u0", "stable L=0", "stable L=10", "controller L=0", "controller L=10"}
        assert all(v > 0 for v in a["us_per_step"].values()) and not a["diverged_at"]
    assert set(r["exponent"]) == {"loop L=0", "controller L=0", "loop L=10", "controller L=10"}
    text = "\n".join(format_arms(r))
    assert "growth exponent" in text and "three-link" in text and "<= 2.5x" in text


def test_the_bench_arms_build_and_run_the_six_and_seven_dof_models(tmp_path):
    """The 6-DoF Jaco (MjSpec: six torque motors added to dm_control's arm) and the shipped 7-DoF
    chain: the sizes the scaling table claims, and stable's compiled step on each."""
    from lhl_mujoco.runs.bench import _arm_paths, arm_setup

    paths = _arm_paths(tmp_path)
    for name, joints, p in (("6-DoF Jaco", 6, 325), ("7-DoF chain", 7, 435)):
        plant, cfg, ref, x0 = arm_setup(name, paths[name], 10)
        assert plant.m == joints and plant.n == 2 * joints and len(cfg.Q) == 2 * joints
        from lhl_mujoco.core.controller import LHLController

        c = LHLController(cfg, plant, 0)
        assert c.cfeat.dim == p
        x = plant.reset(x0)
        xd = ref(np.array([0.0, 0.01]))
        u = c.act(x, xd[0])
        c.learn(x, xd[0], u, plant.step(u), xd[1])


@pytest.mark.slow
def test_linalg_section_smoke():
    from lhl_mujoco.runs.bench import format_linalg, time_linalg

    r = time_linalg(sizes=(5,), repeats=1)
    names = {row["primitive"].split(":")[0] for row in r["rows"]}
    assert names == {"cholesky", "cho_solve", "gemv", "rank1", "chol_update", "matvec"}
    assert all(row["hand_us"] > 0 and row["numpy_us"] > 0 for row in r["rows"])
    assert "pays" in "\n".join(format_linalg(r))
