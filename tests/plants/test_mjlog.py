"""MuJoCo's warnings and fatal errors: kept with the run, never in MUJOCO_LOG.TXT; a fatal error in
compiled code ends only a worker, whose item the parent reruns on the Python route."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest

from lhl_mujoco.plants import mjlog
from lhl_mujoco.plants.native import native_ready, python_route
from lhl_mujoco.runs.executor import Executor

#: A two-link arm over a floor whose arena (5 KB) holds the free arm but not its contacts: the
#: first contacts end mj_step with "mj_stackAlloc: out of memory" (about 0.3 s in, falling freely).
CONTACT_ARM = """
<mujoco model="contact_arm">
  <size memory="5K"/>
  <option timestep="0.01" gravity="0 0 -9.8"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" pos="0 0 -0.6"/>
    <body name="l1">
      <joint name="j1" type="hinge" axis="0 -1 0"/>
      <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05" mass="1"/>
      <body name="l2" pos="1 0 0">
        <joint name="j2" type="hinge" axis="0 -1 0"/>
        <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05" mass="1"/>
        <geom type="box" pos="1 0 0" size="0.1 0.3 0.1" mass="0.1"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="j1"/><motor joint="j2"/></actuator>
</mujoco>
"""

#: Steps the arm with mj_step called through its C address (as the compiled loops do), under
#: fatal_errors and a last_words hook; a forked child's copy of the hook must stay silent.
RAW_STEP = textwrap.dedent("""
    import ctypes, os, sys
    import mujoco
    from lhl_mujoco.plants import mjlog
    from lhl_mujoco.plants.native import mj_step_address
    m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m)
    step = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(mj_step_address())
    with mjlog.capture_warnings(), mjlog.fatal_errors(), mjlog.last_words(lambda msg: print("HOOK", msg.split(":")[0], flush=True)):
        if os.fork() == 0:
            for _ in range(300):
                step(m._address, d._address)
            os._exit(0)
        print("CHILD", os.wait()[1] >> 8, flush=True)
        for _ in range(300):
            step(m._address, d._address)
    print("SURVIVED")
""")


@pytest.fixture
def contact_arm(tmp_path):
    p = tmp_path / "contact_arm.xml"
    p.write_text(CONTACT_ARM)
    return p


def test_warnings_are_collected_not_logged_and_the_handler_is_restored(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = mujoco.get_mju_user_warning()
    m = mujoco.MjModel.from_xml_string(CONTACT_ARM.replace('memory="5K"', 'memory="100K"'))
    d = mujoco.MjData(m)
    with mjlog.capture_warnings() as w:
        d.qpos[0] = np.nan  # MuJoCo warns of a bad QPOS and resets the data
        mujoco.mj_step(m, d)
    assert w.count == 1 and w.first[0].startswith("Nan, Inf or huge value in QPOS"), w.first
    assert w.meta() == {"count": w.count, "first": w.first}
    assert mujoco.get_mju_user_warning() is before
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mjlog.MujocoWarnings().meta() is None


def test_a_fatal_error_in_the_bindings_still_raises(contact_arm):
    m = mujoco.MjModel.from_xml_path(str(contact_arm))
    d = mujoco.MjData(m)
    with mjlog.capture_warnings(), mjlog.fatal_errors(), pytest.raises(mujoco.FatalError, match="mj_stackAlloc"):
        for _ in range(300):
            mujoco.mj_step(m, d)


def test_a_fatal_error_in_compiled_code_ends_the_process_with_its_status_and_one_line(contact_arm, tmp_path):
    r = subprocess.run([sys.executable, "-c", RAW_STEP, str(contact_arm)], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == mjlog.FATAL_EXIT, (r.stdout, r.stderr)
    assert "SURVIVED" not in r.stdout
    # the child ended the same way, without calling the parent's hook; the parent called its own
    assert f"CHILD {mjlog.FATAL_EXIT}" in r.stdout and r.stdout.count("HOOK mj_stackAlloc") == 1, r.stdout
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("lhl-mujoco: error:")]
    assert len(lines) == 2 and all("MuJoCo fatal error inside the compiled loop: mj_stackAlloc" in ln for ln in lines), r.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def _dies_in_compiled_code(path):
    """A pool item: on the compiled route it meets the fatal error; on the Python route it says so."""
    if not native_ready():
        return "python route"
    import ctypes

    from lhl_mujoco.plants.native import mj_step_address

    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    step = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(mj_step_address())
    with mjlog.fatal_errors():
        for _ in range(300):
            step(m._address, d._address)
    return "survived"


def test_the_pool_reruns_a_fatal_item_on_the_python_route(contact_arm, capfd):
    got = {}
    with Executor(2) as ex:
        lost = ex.run(_dies_in_compiled_code, [str(contact_arm), str(contact_arm)], on_result=got.__setitem__)
    assert lost == [] and got == {0: "python route", 1: "python route"}
    assert native_ready()  # the route is back
    assert "MuJoCo fatal error inside the compiled loop" in capfd.readouterr().err
    with python_route():
        assert not native_ready()
    assert native_ready()


@pytest.mark.slow
def test_a_run_that_meets_a_fatal_error_completes_with_the_rollout_diverged(contact_arm, tmp_path):
    """lhl-mujoco run: with workers, the u0 row's compiled rollout meets the arena overflow, the
    parent reruns it on the Python route, and the run completes with MuJoCo's message as its
    divergence; in one process it ends with FATAL_EXIT, one error line and the hint. No
    MUJOCO_LOG.TXT is written in the working directory either way."""
    scen = tmp_path / "s.toml"
    scen.write_text(f'name = "fatal"\nseeds = [0]\n[controller]\npreset = "stable"\n[plant]\nmodel = "{contact_arm.name}"\n'
                    '[[task]]\nreference = "setpoint"\nposition = [-0.9, 0.0]\nsteps = 600\n')
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "lhl_mujoco", "run", str(scen), "--no-video", "--no-figures"]
    r = subprocess.run([*cmd, "--out", str(tmp_path / "o"), "--workers", "2"], capture_output=True, text=True, cwd=tmp_path,
                       env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    runs = {x["label"]: x for x in json.loads((tmp_path / "o" / "metrics.json").read_text())["runs"]}
    assert runs["u0"]["diverged_at"] is not None and runs["u0"]["divergence_reason"].startswith("MuJoCo fatal error: mj_stackAlloc")
    assert runs["u0"]["mujoco_warnings"]["count"] >= 1
    assert "## MuJoCo warnings" in (tmp_path / "o" / "report.md").read_text()
    one = subprocess.run([*cmd, "--out", str(tmp_path / "o1"), "--workers", "1"], capture_output=True, text=True, cwd=tmp_path,
                         env=env, timeout=600)
    assert one.returncode == mjlog.FATAL_EXIT, one.stderr
    assert "lhl-mujoco: error: MuJoCo fatal error inside the compiled loop: mj_stackAlloc" in one.stderr
    assert "--workers 2" in one.stderr and (tmp_path / "o1" / "INCOMPLETE").is_file()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
