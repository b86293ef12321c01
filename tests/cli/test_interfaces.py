"""Small interfaces (issue 12 item 5): ``lhl-mujoco presets --json`` and one version everywhere."""
from __future__ import annotations

import importlib.metadata
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import lhl_mujoco
from lhl_mujoco.cli import main
from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.presets import PRESETS


def test_presets_json_all_round_trips(capsys):
    assert main(["presets", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == list(PRESETS)
    for name, d in out.items():
        assert ControllerConfig.from_dict(d) == PRESETS[name], name


def test_presets_json_one(capsys):
    assert main(["presets", "stable", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d == PRESETS["stable"].to_dict() and d["name"] == "stable"
    assert main(["presets", "no-such-preset", "--json"]) == 2
    assert "unknown preset 'no-such-preset'" in capsys.readouterr().err


@pytest.mark.slow
def test_module_and_console_script_report_the_same_version():
    script = Path(sys.executable).with_name("lhl-mujoco")
    script = str(script) if script.is_file() else shutil.which("lhl-mujoco")
    if script is None:
        pytest.skip("the lhl-mujoco console script is not installed (pip install -e .)")
    via_module = subprocess.run([sys.executable, "-m", "lhl_mujoco", "--version"], capture_output=True, text=True, timeout=120)
    via_script = subprocess.run([script, "--version"], capture_output=True, text=True, timeout=120)
    assert via_module.returncode == via_script.returncode == 0, via_module.stderr + via_script.stderr
    assert via_module.stdout == via_script.stdout == f"lhl-mujoco {lhl_mujoco.__version__}\n"
    assert importlib.metadata.version("lhl-mujoco") == lhl_mujoco.__version__  # pyproject's version, as installed
