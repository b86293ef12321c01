"""The installed wheel works on its own: models and the deviation catalogue ship as package data.

Builds a wheel of this checkout, installs it without dependencies into a fresh virtual
environment that borrows this environment's third-party packages (so nothing is downloaded),
and runs a short study from outside the checkout.
"""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from lhl_mujoco.backends.numba_step import source_stamp

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_wheel_runs_a_study_and_reports_deviations(tmp_path):
    pytest.importorskip("setuptools")
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(ROOT)],
                   check=True, capture_output=True)
    wheel = next(wheels.glob("lhl_mujoco-*.whl"))
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # third-party packages from this environment (a plain path: its editable-install hooks stay off)
    (site / "borrowed.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run([str(py), "-c", "import lhl_mujoco.plants.model as m; print(m.__file__); print(m.ARM_XML.is_file())"],
                           cwd=work, env=env, check=True, capture_output=True, text=True).stdout.split()
    assert Path(where[0]).is_relative_to(site) and where[1] == "True"
    # the compiled backend ships whole: the installed sources hash to the checkout's (the on-disk cache's key)
    stamp = subprocess.run([str(py), "-c", "from lhl_mujoco.backends.numba_step import source_stamp; print(source_stamp())"],
                           cwd=work, env=env, check=True, capture_output=True, text=True).stdout.strip()
    assert stamp == source_stamp()
    # the study runs on the numpy reference: a compile in the fresh site (~120 CPU-s) would test numba, not the wheel;
    # without figures: report.py imports every figures module (so a figures module missing from the wheel fails here),
    # and drawing them is the checkout's tests' job
    out = work / "run"
    res = subprocess.run([str(py), "-m", "lhl_mujoco", "reproduce", "lifelong", "--preset", "stable", "--seeds", "1",
                          "--steps", "60,60,60", "--no-video", "--no-figures", "--no-context", "--quiet", "--backend", "numpy",
                          "--out", str(out)],
                         cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    report = (out / "report.md").read_text()
    assert "## Deviations from the paper in effect" in report and "](deviations.md#d12-" in report
    assert (out / "deviations.md").read_text() == (ROOT / "docs" / "deviations.md").read_text()
