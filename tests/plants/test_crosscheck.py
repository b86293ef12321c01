"""The MuJoCo-vs-analytic cross-check passes, and its CLI writes JSON and sets the exit code."""
import json

import pytest

from lhl_mujoco.cli import main
from lhl_mujoco.runs import crosscheck as cc


@pytest.fixture(scope="module")
def result():
    return cc.crosscheck(seed=0, n_states=1000)


def test_crosscheck_passes(result):
    failed = [c for c in result["checks"] if not c["ok"]]
    assert result["passed"], failed
    t = cc.tolerances
    assert result["terms"]["mass_matrix"] <= t["mass_matrix"] and result["terms"]["bias"] <= t["bias"]
    rk4 = next(p for p in result["pairs"] if (p["mujoco"], p["analytic"]) == ("rk4", "rk4"))
    assert rk4["open_loop_1s"] <= t["rk4_1s"] and rk4["pd_10s"] <= t["pd_10s"]
    # the contrast pairs really are different maps
    assert all(p["one_step"] > 1e-6 for p in result["pairs"] if p["role"] == "contrast")
    assert {(p["mujoco"], p["analytic"]) for p in result["pairs"]} == {(a, b) for a, b, _ in cc.PAIRS}


def test_table_lists_every_check(result):
    table = cc.format_table(result)
    assert "passed: yes" in table
    for c in result["checks"]:
        assert c["name"] in table
    assert "contrast" in table


def test_tolerances_are_read_only():
    with pytest.raises(TypeError):
        cc.tolerances["rk4_1s"] = 1.0


def test_main_writes_json(tmp_path, capsys):
    path = tmp_path / "out" / "crosscheck.json"
    assert main(["crosscheck", "--json", str(path), "--seed", "3", "--n-states", "50"]) == 0
    data = json.loads(path.read_text())
    assert data["passed"] is True and data["seed"] == 3 and data["n_states"] == 50
    assert "passed: yes" in capsys.readouterr().out


def test_main_exit_code_1_when_a_tolerance_breaks(monkeypatch, capsys):
    monkeypatch.setattr(cc, "tolerances", {**cc.tolerances, "mass_matrix": 1e-20})
    assert main(["crosscheck", "--n-states", "20"]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_bad_n_states():
    with pytest.raises(ValueError, match="n_states must be a positive integer"):
        cc.crosscheck(n_states=0)
