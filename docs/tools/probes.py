"""Abuse probes of issues 10 and 20: hostile or careless input to scenarios, the CLI, checkpoints,
the controller, run directories, sweeps, the executor, reports and the environments.  Runs each
probe and writes the table of docs/reliability.md.

    python docs/tools/probes.py            # prints the table
    python docs/tools/probes.py --write    # also rewrites docs/reliability.md
    python docs/tools/probes.py --only sweep   # the probes whose area or name holds "sweep"

Each probe passes when its outcome is what the issues ask for: a valid run, or a one-line error
(exit status 2 on the CLI) that names the key; never a traceback, a silent coercion or a mix.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from lhl_mujoco.cli import main  # noqa: E402
from lhl_mujoco.core.controller import LHLController  # noqa: E402
from lhl_mujoco.core.presets import get_preset  # noqa: E402
from lhl_mujoco.errors import ControllerDiverged, LHLError  # noqa: E402
from lhl_mujoco.plants.plant import AnalyticPlant, MujocoPlant  # noqa: E402
from lhl_mujoco.runs.rundir import RunDirectory  # noqa: E402
from lhl_mujoco.runs.scenario import load_scenario  # noqa: E402

BASE = """name = "probe"
seeds = [0]
[plant]
engine = "analytic"
[[task]]
reference = "sinusoid"
steps = 30
"""
TMP = Path(tempfile.mkdtemp(prefix="lhl-probes-"))
PROBES = []


def probe(area, what):
    def deco(fn):
        PROBES.append((area, what, fn))
        return fn
    return deco


def refused(fn, *needles):
    """Run fn; the outcome text, and whether it was a one-line package error naming ``needles``."""
    try:
        fn()
    except (LHLError, ValueError) as exc:
        msg = str(exc)
        ok = "\n" not in msg and all(n in msg for n in needles)
        return f"refused: {msg[:150]}", ok
    except Exception as exc:  # noqa: BLE001
        return f"**{type(exc).__name__}**: {str(exc)[:120]}", False
    return "**accepted**", False


def scenario(edit_from=None, edit_to=None, prefix="", suffix=""):
    text = BASE if edit_from is None else BASE.replace(edit_from, edit_to, 1)
    p = TMP / f"s{len(list(TMP.iterdir()))}.toml"
    p.write_text(prefix + text + suffix)
    return p


def scen_probe(what, needle, **edit):
    probe("scenario", what)(lambda: refused(lambda: load_scenario(scenario(**edit)), needle))


def cli(argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code
    return rc, err.getvalue().strip()


def cli_probe(what, argv_fn, needle, rc_want=2):
    def run():
        rc, err = cli(argv_fn())
        lines = err.splitlines()
        ok = rc == rc_want and (rc_want == 0 or (len(lines) == 1 and needle in lines[0]))
        return f"exit {rc}: {lines[-1][:150] if lines else ''}", ok
    probe("cli", what)(run)


# ----------------------------------------------------------------------------- scenario
scen_probe('name = "../../../x"', "name", edit_from='name = "probe"', edit_to='name = "../../../x"')
scen_probe('name = "/abs/x"', "name", edit_from='name = "probe"', edit_to='name = "/abs/x"')
scen_probe("name with a NUL", "name", edit_from='name = "probe"', edit_to='name = "a\\u0000b"')
scen_probe('restart_clock = "false"', "task[1].restart_clock", edit_from="steps = 30", edit_to='steps = 30\nrestart_clock = "false"')
scen_probe('noise.per_task = "false"', "noise.per_task", suffix='[noise]\nper_task = "false"\n')
scen_probe('compare.context = "no"', "compare.context", suffix='[compare]\ncontext = "no"\n')
scen_probe("dt = 0.02", "dt", prefix="dt = 0.02\n")
scen_probe("divergence_weights = nan", "divergence_weights", edit_from="[plant]", edit_to="[controller.overrides]\ndivergence_weights = nan\n[plant]")
scen_probe("divergence_state = -1", "divergence_state", edit_from="[plant]", edit_to="[controller.overrides]\ndivergence_state = -1.0\n[plant]")
scen_probe("seeds = [0, 0]", "seeds", edit_from="seeds = [0]", edit_to="seeds = [0, 0]")
scen_probe("seeds = [-1]", "seeds", edit_from="seeds = [0]", edit_to="seeds = [-1]")
scen_probe("seeds = [true]", "seeds", edit_from="seeds = [0]", edit_to="seeds = [true]")
scen_probe("R = [-1, -1]", "R", prefix="R = [-1, -1]\n")
scen_probe("Q = [1, 1, 1] (wrong size)", "Q", prefix="Q = [1, 1, 1]\n")
scen_probe("Q = [1, 1, 1, -1]", "Q", prefix="Q = [1, 1, 1, -1]\n")
scen_probe("steps = 1000000000000", "GiB", edit_from="steps = 30", edit_to="steps = 1000000000000")
scen_probe("steps = 0", "task[1].steps", edit_from="steps = 30", edit_to="steps = 0")
scen_probe("steps = 2.5", "task[1].steps", edit_from="steps = 30", edit_to="steps = 2.5")
scen_probe("[controller] critic = 5", "controller.critic", edit_from="[plant]", edit_to="[controller]\ncritic = 5\n[plant]")
scen_probe('hidden = "big"', "hidden", edit_from="[plant]", edit_to='[controller.actor]\nhidden = "big"\n[plant]')
scen_probe("hidden = [100000]", "hidden", edit_from="[plant]", edit_to='[controller.actor]\nhidden = [100000]\nactivation = "sigmoid"\n[plant]')
scen_probe("inner_iterations = true", "inner_iterations", edit_from="[plant]", edit_to="[controller.critic]\ninner_iterations = true\n[plant]")
scen_probe("gamma = inf", "gamma", prefix="gamma = inf\n")
scen_probe("unknown key", "speed", edit_from="steps = 30", edit_to="steps = 30\nspeed = 3")
scen_probe("position on a sinusoid task", "position", edit_from="steps = 30", edit_to="steps = 30\nposition = [0.1, 0.2]")
scen_probe("compare.presets = ['../x']", "compare.presets", suffix='[compare]\npresets = ["../x"]\n')
scen_probe("no [[task]]", "task", edit_from="[[task]]\nreference = \"sinusoid\"\nsteps = 30\n", edit_to="")
scen_probe("plant.engine = 'bullet'", "plant.engine", edit_from='engine = "analytic"', edit_to='engine = "bullet"')
scen_probe("malformed MJCF", "plant.model", edit_from='engine = "analytic"', edit_to=f'engine = "mujoco"\nmodel = "{TMP}/bad.xml"')
(TMP / "bad.xml").write_text("<mujoco><worldbody><body></mujoco>")
scen_probe("not TOML", "TOML", prefix="[[[\n")


@probe("scenario", "a valid scenario runs")
def _valid():
    rc, err = cli(["run", str(scenario()), "--out", str(TMP / "valid"), "--no-video", "--quiet", "--workers", "1"])
    return f"exit {rc}, manifest {'written' if (TMP / 'valid' / 'manifest.json').is_file() else 'missing'}", rc == 0


# ----------------------------------------------------------------------------- CLI
THREE = ROOT / "models" / "three_link_arm.xml"
cli_probe("--workers 0", lambda: ["run", str(scenario()), "--workers", "0"], "--workers")
cli_probe("--workers two", lambda: ["run", str(scenario()), "--workers", "two"], "--workers")
cli_probe("--seeds 0,0", lambda: ["run", str(scenario()), "--seeds", "0,0"], "--seeds")
cli_probe("--seeds 5-2", lambda: ["run", str(scenario()), "--seeds", "5-2"], "--seeds")
cli_probe("--steps 0", lambda: ["reproduce", "hybrid", "--steps", "0"], "--steps")
cli_probe("bench --steps 0", lambda: ["bench", "--steps", "0"], "positive")
cli_probe("--preset nonsense", lambda: ["reproduce", "lifelong", "--preset", "nonsense", "--no-video", "--out", str(TMP / "np")], "nonsense")
cli_probe("--L 1,1", lambda: ["reproduce", "hybrid", "--L", "1,1"], "--L")
cli_probe("--probe-every -1", lambda: ["reproduce", "lifelong", "--probe-every", "-1"], "--probe-every")
cli_probe("hybrid --probe-every 100", lambda: ["reproduce", "hybrid", "--probe-every", "100"], "--probe-every")
cli_probe("--out is a file", lambda: ["run", str(scenario()), "--out", str(TMP / "afile"), "--no-video"], "is a file")
(TMP / "afile").write_text("x")
cli_probe("--out non-empty, no --overwrite", lambda: ["run", str(scenario()), "--out", str(TMP / "valid"), "--no-video"], "not empty")
cli_probe("--out unwritable", lambda: ["run", str(scenario()), "--out", "/proc/lhl-probe", "--no-video"], "--out")
cli_probe("--plant analytic on the three-link arm",
          lambda: ["run", str(scenario(prefix="", edit_from='engine = "analytic"',
                                       edit_to=f'model = "{THREE}"') if False else _three()), "--plant", "analytic", "--no-video"], "analytic")
cli_probe("missing scenario file", lambda: ["run", str(TMP / "nope.toml")], "not found")
cli_probe("presets paper (a family)", lambda: ["presets", "paper"], "", rc_want=0)
cli_probe("presets nonsense", lambda: ["presets", "nonsense"], "nonsense")


def _three():
    p = TMP / "three.toml"
    p.write_text(f'name = "three"\n[plant]\nmodel = "{THREE}"\n[[task]]\nreference = "setpoint"\nposition = [0.1, 0.1, 0.1]\nsteps = 20\n')
    return p


@probe("cli", "--overwrite replaces the old run, stale files gone")
def _overwrite():
    out = TMP / "ow"
    rc0, _ = cli(["run", str(scenario(edit_from='name = "probe"', edit_to='name = "old"')), "--out", str(out), "--no-video", "--quiet",
                  "--workers", "1"])
    stale = sorted((out / "records").iterdir())
    rc, _ = cli(["run", str(scenario()), "--out", str(out), "--no-video", "--quiet", "--workers", "1", "--overwrite"])
    gone = stale and not any(p.exists() for p in stale) and not (out / "previous-run").exists()
    return f"exit {rc0}, then {rc}; the old run's {len(stale)} records {'removed' if gone else 'kept'}", rc0 == rc == 0 and gone


@probe("cli", "Reproduce-with records --seeds/--plant/--backend")
def _command():
    out = TMP / "cmd"
    rc, _ = cli(["run", str(scenario()), "--out", str(out), "--no-video", "--quiet", "--workers", "1", "--seeds", "3", "--backend", "numpy"])
    cmd = json.loads((out / "metrics.json").read_text())["command"] if rc == 0 else ""
    ok = all(s in cmd for s in ("--seeds 0-2", "--plant analytic", "--backend numpy"))
    return f"exit {rc}: `{cmd[-90:]}`", ok


# ----------------------------------------------------------------------------- controller
def _ctrl(backend="numpy"):
    p = AnalyticPlant()
    return LHLController(get_preset("stable"), p, 0, backend=backend), p


def _learn_bad(backend, which):
    c, _ = _ctrl(backend)
    z = np.zeros(4)
    u = c.act(z, z)
    args = {"x": z, "u": u, "x_next": z}
    args[which] = np.full_like(args[which], np.nan)
    w0 = c.W_a.copy()
    try:
        c.learn(args["x"], z, args["u"], args["x_next"], z)
    except ValueError as exc:
        same = np.array_equal(w0, c.W_a) and c.k == 0
        return f"refused: {str(exc)[:90]}; state {'unchanged' if same else 'CHANGED'}", same
    return "**accepted**", False


for be in ("numpy", "numba"):
    for which in ("x", "u", "x_next"):
        probe("controller", f"learn(NaN {which}) [{be}]")(lambda be=be, which=which: _learn_bad(be, which))


@probe("controller", "act() after a diverged step")
def _broken():
    c, _ = _ctrl()
    z = np.zeros(4)
    c.act(z, z)
    with contextlib.suppress(ControllerDiverged), np.errstate(all="ignore"):
        c.learn(z, z, np.full(2, 1e150), np.full(4, 1e150), z)
    return refused(lambda: c.act(z, z), "diverged earlier")


@probe("controller", "act(NaN x)")
def _act_nan():
    c, _ = _ctrl()
    return refused(lambda: c.act(np.array([np.nan, 0, 0, 0]), np.zeros(4)), "NaN")


def _refused_act_draws_no_noise(backend):
    """issue 20 item 11: a refused act() uses no probing-noise draw (the next actions are the clean sequence)."""
    clean, c = _ctrl(backend)[0], _ctrl(backend)[0]
    x, z = np.array([0.1, -0.2, 0.3, 0.0]), np.zeros(4)
    with contextlib.suppress(ValueError):
        c.act(np.array([np.nan, 0, 0, 0]), z)
    same = all(np.array_equal(clean.act(x, z), c.act(x, z)) for _ in range(5))
    return f"next 5 actions {'equal' if same else 'SHIFTED from'} the clean sequence", same


for be in ("numpy", "numba"):
    probe("controller", f"act(NaN) refused: the noise stream is not advanced [{be}]")(lambda be=be: _refused_act_draws_no_noise(be))


@probe("controller", "divergence_weights = nan in replace()")
def _dw():
    return refused(lambda: get_preset("stable").replace(divergence_weights=float("nan")), "divergence_weights")


@probe("controller", "noise_per_task = 'false' in replace()")
def _npt():
    return refused(lambda: get_preset("stable").replace(noise_per_task="false"), "noise_per_task")


# ----------------------------------------------------------------------------- checkpoints
def _tampered(*needles, **changes):
    c, p = _ctrl()
    s = c.state_dict()
    s.update({k: (v(c) if callable(v) else v) for k, v in changes.items()})
    path = TMP / f"ck{len(list(TMP.iterdir()))}.npz"
    np.savez(path, **{k: np.asarray(v) for k, v in s.items() if v is not None})
    return refused(lambda: LHLController.load(path, p), "checkpoint", *needles)


for what, ch in [("wrong shape W_a", {"W_a": np.zeros((3, 2))}), ("NaN weights", {"w_c": lambda c: np.full(c.w_c.shape, np.nan)}),
                 ("k = -5", {"k": -5}), ("weights past the threshold (1e13)", {"W_a": lambda c: np.full(c.W_a.shape, 1e13)}),
                 ("another format version", {"format_version": 1}), ("tampered config", {"config": lambda c: c.state_dict()["config"].replace("0.99", "0.5")})]:
    probe("checkpoint", what)(lambda ch=ch: _tampered(**ch))
# issue 20 item 10: every array's shape / dtype / finiteness and every scalar's range, against the config
for what, ch, needle in [("sums/Sff a 1-element array", {"sums/Sff": np.zeros(1)}, "sums/Sff"),
                         ("noise_rng = '{not json'", {"noise_rng": "{not json"}, "noise_rng"),
                         ("k = 2**62", {"k": 2**62}, "k = "), ("rank = [1e300, -5]", {"rank": np.array([1e300, -5.0])}, "rank"),
                         ("sums/rscale = -1", {"sums/rscale": -1.0}, "sums/rscale"),
                         ("sums/chol of float32 NaN", {"sums/chol": lambda c: np.full(c.sums.chol.shape, np.nan, np.float32)}, "sums/chol")]:
    probe("checkpoint", what)(lambda ch=ch, needle=needle: _tampered(needle, **ch))


@probe("checkpoint", "truncated file")
def _trunc():
    c, p = _ctrl()
    good = c.save(TMP / "good")
    cut = TMP / "cut.npz"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    return refused(lambda: LHLController.load(cut, p), "checkpoint")


@probe("checkpoint", "a state of another configuration")
def _other():
    c, p = _ctrl()
    other = LHLController(get_preset("stable").replace(gamma=0.9), p, 0)
    return refused(lambda: other.load_state_dict(c.state_dict()), "another configuration")


@probe("checkpoint", "save('ck/noext') returns the path written")
def _noext():
    c, _ = _ctrl()
    path = c.save(TMP / "ck" / "noext")
    return f"returned {path.name}, exists {path.is_file()}", path.name == "noext.npz" and path.is_file()


# ----------------------------------------------------------------------------- run directories, plant
@probe("run-dir", "a second run into a --out locked by a live run (with --overwrite)")
def _lock():
    import subprocess
    import time

    path = TMP / "locked"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from lhl_mujoco.runs.rundir import RunDirectory; "
                               f"RunDirectory.open({str(path)!r}); print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        holder.stdout.readline()
        rc, err = cli(["run", str(scenario()), "--out", str(path), "--no-video", "--overwrite"])
    finally:
        holder.kill()
        holder.wait()
        time.sleep(0)
    return f"exit {rc}: {err[:120]}", rc == 2 and "in use" in err


@probe("run-dir", "file name with '..' inside a run directory")
def _escape():
    rd = RunDirectory.open(TMP / "esc")
    try:
        return refused(lambda: rd.write_text("../x.txt", "x"), "leave")
    finally:
        rd.release()


@probe("plant", "ctrlrange = -5 5: record holds the applied torque")
def _ctrlrange():
    from lhl_mujoco.runs.baselines import PDController
    from lhl_mujoco.runs.rollout import rollout
    from lhl_mujoco.runs.schedule import single_task_schedule

    xml = (ROOT / "models" / "two_link_arm.xml").read_text()
    lim = TMP / "lim.xml"
    lim.write_text(xml.replace('<motor ctrllimited="false" gear="1"/>', '<motor ctrllimited="true" ctrlrange="-5 5" gear="1"/>'))
    plant = MujocoPlant(lim)
    rec = rollout(plant, PDController(4, 2, 100, 20, np.eye(4), 0.01 * np.eye(2)), single_task_schedule(30), callback_route=True)
    mx = float(np.nanmax(np.abs(rec.u)))
    return f"max |u| recorded {mx:g}, {plant.clipped} clipped samples", mx <= 5 and plant.clipped > 0


@probe("plant", "a model with contacts")
def _contacts():
    xml = (ROOT / "models" / "two_link_arm.xml").read_text()
    c = TMP / "contact.xml"
    c.write_text(xml.replace('<flag contact="disable"/>', "").replace('<geom contype="0" conaffinity="0" mass="0"/>',
                                                                       '<geom contype="1" conaffinity="1" mass="0"/>'))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        MujocoPlant(c)
    msgs = [str(x.message) for x in w if "contact" in str(x.message)]
    return (f"warning: {msgs[0][:100]}" if msgs else "**no warning**"), len(msgs) == 1 and "\n" not in msgs[0]


ARENA_ARM = """<mujoco model="contact_arm"><size memory="5K"/><option timestep="0.01" gravity="0 0 -9.8"/><worldbody>
<geom type="plane" size="5 5 0.1" pos="0 0 -0.6"/><body name="l1"><joint name="j1" type="hinge" axis="0 -1 0"/>
<geom type="capsule" fromto="0 0 0 1 0 0" size="0.05" mass="1"/><body name="l2" pos="1 0 0"><joint name="j2" type="hinge" axis="0 -1 0"/>
<geom type="capsule" fromto="0 0 0 1 0 0" size="0.05" mass="1"/><geom type="box" pos="1 0 0" size="0.1 0.3 0.1" mass="0.1"/></body></body>
</worldbody><actuator><motor joint="j1"/><motor joint="j2"/></actuator></mujoco>"""


def _arena(workers):
    """A model whose arena overflows at its first contacts: MuJoCo's fatal error inside the compiled loop."""
    import subprocess

    d = TMP / f"arena-{workers}"
    d.mkdir()
    (d / "arm.xml").write_text(ARENA_ARM)
    (d / "s.toml").write_text('name = "arena"\nseeds = [0]\n[controller]\npreset = "stable"\n[plant]\nmodel = "arm.xml"\n'
                              '[[task]]\nreference = "setpoint"\nposition = [-0.9, 0.0]\nsteps = 600\n')
    r = subprocess.run([sys.executable, "-m", "lhl_mujoco", "run", "s.toml", "--out", "o", "--no-video", "--no-figures", "--quiet",
                        "--workers", str(workers)], capture_output=True, text=True, cwd=d, timeout=600,
                       env={**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"})
    logged = (d / "MUJOCO_LOG.TXT").exists()
    return r, d / "o", logged


@probe("crash", "MuJoCo's arena overflows mid-run in the compiled loop (--workers 2)")
def _arena_pool():
    r, out, logged = _arena(2)
    runs = {x["label"]: x for x in json.loads((out / "metrics.json").read_text())["runs"]} if (out / "metrics.json").is_file() else {}
    why = (runs.get("u0") or {}).get("divergence_reason") or ""
    ok = r.returncode == 0 and why.startswith("MuJoCo fatal error: mj_stackAlloc") and not logged
    return f"exit {r.returncode}; u0 rerun on the Python route, diverged: {why.splitlines()[0][:70] if why else '**none**'}" + (
        "; **MUJOCO_LOG.TXT written**" if logged else ""), ok


@probe("crash", "MuJoCo's arena overflows mid-run in the compiled loop (--workers 1, in process)")
def _arena_inprocess():
    r, out, logged = _arena(1)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("lhl-mujoco: error:")]
    ok = r.returncode == 86 and len(lines) == 1 and "mj_stackAlloc" in lines[0] and (out / "INCOMPLETE").is_file() and not logged
    return f"exit {r.returncode}: {lines[0][:110] if lines else '**no error line**'}", ok


# ----------------------------------------------------------------------------- issue 20: data loss, escapes, crashes
# One function per probe.  A complete run to overwrite, made once and copied for each probe.
ARM = ROOT / "models" / "two_link_arm.xml"


def _good_run() -> Path:
    good = TMP / "good-run"
    if not good.exists():
        rc, err = cli(["run", str(scenario()), "--out", str(good), "--no-video", "--quiet", "--workers", "1"])
        assert rc == 0, err
    return good


def _copy_run(name) -> Path:
    import shutil

    dst = TMP / name
    shutil.copytree(_good_run(), dst)
    return dst


def _intact(out) -> bool:
    from lhl_mujoco.runs.rundir import verify

    ok, _ = verify(out)
    return ok


def _model(name, edit_from, edit_to) -> Path:
    p = TMP / name
    p.write_text(ARM.read_text().replace(edit_from, edit_to, 1))
    return p


def _mujoco_scenario(model) -> Path:
    return scenario(edit_from='engine = "analytic"', edit_to=f'engine = "mujoco"\nmodel = "{model}"')


@probe("run-dir", "--overwrite on a directory lhl-mujoco did not write (src/.git, important.txt)")
def _ow_foreign():
    d = TMP / "project"
    (d / "src" / ".git").mkdir(parents=True)
    (d / "important.txt").write_text("x")
    rc, err = cli(["run", str(scenario()), "--out", str(d), "--no-video", "--quiet", "--overwrite"])
    kept = (d / "important.txt").read_text() == "x" and (d / "src" / ".git").is_dir() and sorted(os.listdir(d)) == ["important.txt", "src"]
    return f"exit {rc}: {err[-110:]}; {'untouched' if kept else '**changed**'}", rc == 2 and kept and "important.txt" in err


@probe("run-dir", "--overwrite a complete run with a model of timestep 0.02")
def _ow_timestep():
    out = _copy_run("ow-timestep")
    model = _model("ts.xml", 'timestep="0.01"', 'timestep="0.02"')
    rc, err = cli(["run", str(_mujoco_scenario(model)), "--out", str(out), "--no-video", "--quiet", "--overwrite"])
    return f"exit {rc}: {err[-100:]}; old run {'intact' if _intact(out) else '**damaged**'}", rc == 2 and _intact(out)


@probe("run-dir", "--overwrite a complete run with an activation-dynamics actuator")
def _ow_actuator():
    out = _copy_run("ow-act")
    model = _model("act.xml", '<motor name="shoulder" joint="shoulder"/>', '<general name="shoulder" joint="shoulder" dyntype="filter" dynprm="0.1"/>')
    rc, err = cli(["run", str(_mujoco_scenario(model)), "--out", str(out), "--no-video", "--quiet", "--overwrite"])
    return f"exit {rc}: {err[-100:]}; old run {'intact' if _intact(out) else '**damaged**'}", rc == 2 and _intact(out)


@probe("run-dir", "reproduce lifelong --steps 1000000000 --overwrite on a complete run")
def _ow_steps():
    out = _copy_run("ow-steps")
    rc, err = cli(["reproduce", "lifelong", "--steps", "1000000000", "--out", str(out), "--overwrite", "--no-video", "--quiet"])
    return f"exit {rc}: {err[-100:]}; old run {'intact' if _intact(out) else '**damaged**'}", rc == 2 and _intact(out)


@probe("run-dir", "--overwrite a run that holds a file lhl-mujoco did not write")
def _ow_user_file():
    out = _copy_run("ow-user")
    (out / "notes.txt").write_text("mine")
    rc, err = cli(["run", str(scenario()), "--out", str(out), "--no-video", "--quiet", "--overwrite"])
    return f"exit {rc}: {err[-110:]}", rc == 2 and "notes.txt" in err and (out / "notes.txt").read_text() == "mine"


@probe("run-dir", "an --overwrite run that fails puts the old run back")
def _ow_fails():
    import lhl_mujoco.cli.run as run_cmd

    out = _copy_run("ow-fail")
    real = run_cmd.run_many

    def broken(*a, **k):
        raise RuntimeError("a bug after the run directory was opened")

    run_cmd.run_many = broken
    try:
        rc, err = cli(["run", str(scenario()), "--out", str(out), "--no-video", "--quiet", "--overwrite"])
    finally:
        run_cmd.run_many = real
    return f"exit {rc}; old run {'intact' if _intact(out) else '**damaged**'}", rc == 1 and _intact(out) and not (out / "previous-run").exists()


@probe("run-dir", "sweep --out a finished run directory")
def _sweep_into_run():
    out = _copy_run("sweep-into-run")
    sw = TMP / "sw-into.toml"
    sw.write_text('name = "x"\nseeds = 1\nsteps = [20]\nplant = "analytic"\nbackend = "numpy"\n')
    rc, err = cli(["sweep", str(sw), "--out", str(out), "--quiet", "--workers", "1"])
    return f"exit {rc}: {err[-90:]}; run {'intact' if _intact(out) else '**damaged**'}", rc == 2 and "holds a run" in err and _intact(out)


@probe("run-dir", "run --overwrite into a sweep directory")
def _run_into_sweep():
    out = TMP / "a-sweep"
    sw = TMP / "sw-a.toml"
    sw.write_text('name = "a"\nseeds = 1\nsteps = [20]\nplant = "analytic"\nbackend = "numpy"\n')
    rc0, _ = cli(["sweep", str(sw), "--out", str(out), "--quiet", "--workers", "1"])
    rc, err = cli(["run", str(scenario()), "--out", str(out), "--no-video", "--quiet", "--overwrite"])
    return f"exit {rc}: {err[-90:]}", rc0 == 0 and rc == 2 and "holds a sweep" in err and _intact(out)


@probe("run-dir", "lhl-mujoco verify: an intact run, then one with a changed file")
def _verify():
    out = _copy_run("verify")
    rc0, _ = cli(["verify", str(out)])
    with open(out / "report.md", "a") as fh:
        fh.write("edited\n")
    out_text = io.StringIO()
    with contextlib.redirect_stdout(out_text):
        rc1 = main(["verify", str(out)])
    said = out_text.getvalue().strip().splitlines()
    return f"intact: exit {rc0}; edited: exit {rc1}: {said[0][-70:] if said else ''}", rc0 == 0 and rc1 == 1 and "report.md" in said[0]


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
        q.put(f"crash {type(exc).__name__}")
        return
    q.put("held")
    barrier.wait()  # both have tried while the winner still holds the lock
    rd.release()

if __name__ == "__main__":
    ctx = mp.get_context("fork")
    both = crashes = 0
    for t in range(int(sys.argv[2])):
        path = os.path.join(sys.argv[1], f"t{t}")
        barrier, q = ctx.Barrier(2), ctx.Queue()
        ps = [ctx.Process(target=contend, args=(path, barrier, q)) for _ in range(2)]
        [p.start() for p in ps]
        got = [q.get(timeout=30) for _ in ps]
        if got.count("held") < 2:
            barrier.abort()
        [p.join() for p in ps]
        both += got.count("held") == 2
        crashes += sum(g.startswith("crash") for g in got)
    print(both, crashes)
"""


@probe("run-dir", "two processes open one directory at the same instant (100 trials)")
def _lock_race():
    import subprocess

    d = TMP / "race"
    d.mkdir()
    r = subprocess.run([sys.executable, "-c", LOCK_RACE, str(d), "100"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    both, crashes = (int(v) for v in r.stdout.split()) if r.returncode == 0 else (-1, -1)
    return f"both held the lock in {both} of 100 trials, {crashes} crashed", both == 0 and crashes == 0


@probe("run-dir", "a second identical sweep into a directory a sweep is writing")
def _sweep_lock():
    import subprocess

    out = TMP / "sw-locked"
    sw = TMP / "sw-l.toml"
    sw.write_text('name = "l"\nseeds = 1\nsteps = [20]\nplant = "analytic"\nbackend = "numpy"\n')
    holder = subprocess.Popen([sys.executable, "-c", "import time; from lhl_mujoco.runs.rundir import RunDirectory; "
                               f"RunDirectory.open({str(out)!r}, kind='sweep', resume=True); print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        holder.stdout.readline()
        rc, err = cli(["sweep", str(sw), "--out", str(out), "--quiet", "--workers", "1"])
    finally:
        holder.kill()
        holder.wait()
    return f"exit {rc}: {err[-90:]}", rc == 2 and "in use" in err


def _self_kill(x):
    if x == 2:
        os.kill(os.getpid(), 9)
    return x


@probe("executor", "a worker killed by SIGKILL loses only its own item")
def _executor_kill():
    from lhl_mujoco.runs.executor import run_all

    out, lost = run_all(_self_kill, range(6), 2)
    return f"results {out}, lost {[(x.index, x.why[-18:]) for x in lost]}", out == [0, 1, None, 3, 4, 5] and [x.index for x in lost] == [2]


def _dies_on_seed_1(spec):
    """run_spec, but the worker that runs the learner's seed 1 is killed (SIGKILL) on the spot."""
    from lhl_mujoco.runs.spec import run_spec

    if spec.seed == 1 and spec.controller != "u0":
        os.kill(os.getpid(), 9)
    return run_spec(spec)


@probe("executor", "run --workers 2, one worker killed: the rest kept, the lost one named, --resume finishes")
def _run_kill_resume():
    import lhl_mujoco.runs.studies as studies

    out = TMP / "killed"
    scen = scenario(edit_from="seeds = [0]", edit_to="seeds = [0, 1]")
    real = studies.run_spec
    studies.run_spec = _dies_on_seed_1  # the forked workers inherit it
    try:
        rc, err = cli(["run", str(scen), "--out", str(out), "--no-video", "--quiet", "--workers", "2"])
    finally:
        studies.run_spec = real
    kept = len(list((out / "rollouts").glob("*.npz"))) if (out / "rollouts").is_dir() else 0
    named = "stable seed 1" in (out / "INCOMPLETE").read_text() if (out / "INCOMPLETE").is_file() else False
    rc2, _ = cli(["run", str(scen), "--out", str(out), "--no-video", "--quiet", "--workers", "2", "--resume"])
    return (f"exit {rc}, {kept} of 4 rollouts kept, lost one named: {named}; --resume: exit {rc2}, "
            f"{'complete' if _intact(out) else '**incomplete**'}"), rc == 1 and kept == 3 and named and rc2 == 0 and _intact(out)


@probe("sweep", "the model's masses change between two runs of a sweep (same path)")
def _stale_model():
    from lhl_mujoco.analysis.sweep import run_sweep

    model = _model("stale.xml", "", "")
    sc = TMP / "stale-scen.toml"
    sc.write_text(f'name = "st"\n[plant]\nmodel = "{model}"\n[[task]]\nreference = "sinusoid"\nsteps = 20\n')
    sw = TMP / "sw-stale.toml"
    sw.write_text(f'name = "stale"\nseeds = 1\nscenarios = ["{sc}"]\nbackend = "numpy"\n')
    first = run_sweep(sw, TMP / "sw-stale", workers=1, progress=False)
    model.write_text(model.read_text().replace('mass="1"', 'mass="2"'))
    again = run_sweep(sw, TMP / "sw-stale", workers=1, progress=False)
    return f"first: {first['ran']} ran; after the edit: {again['ran']} ran, {again['skipped']} reused", first["ran"] == 1 and again["ran"] == 1


def _sweep_refused(name, body, needle, limit_s=2.0):
    import time

    sw = TMP / f"sw-{name}.toml"
    sw.write_text(body)
    t0 = time.perf_counter()
    rc, err = cli(["sweep", str(sw), "--out", str(TMP / f"sw-{name}"), "--quiet"])
    dt = time.perf_counter() - t0
    return f"exit {rc} in {dt:.1f} s: {err[-100:]}", rc == 2 and needle in err and dt < limit_s and not (TMP / f"sw-{name}").exists()


probe("sweep", "seeds = 1000000000")(lambda: _sweep_refused("seeds", 'name = "s"\nseeds = 1000000000\n', "seeds"))
probe("sweep", "a grid of 8 keys x 20 values")(lambda: _sweep_refused(
    "grid", 'name = "g"\n[grid]\n' + "".join(f'"{k}" = [{", ".join(str(0.01 + i / 100) for i in range(20))}]\n' for k in
                                                ("gamma", "kp", "kd", "noise_std", "actor.lambda_a", "actor.alpha_u", "actor.k_v", "critic.k_v")),
    "runs; more than"))
probe("sweep", "steps = [1000000000000]")(lambda: _sweep_refused("steps", 'name = "t"\nsteps = [1000000000000]\n', "GiB"))
cli_probe("--seeds 0-1000000000", lambda: ["reproduce", "lifelong", "--seeds", "0-1000000000"], "--seeds")
cli_probe("bench --steps 1000000000000", lambda: ["bench", "--steps", "1000000000000"], "--steps")


@probe("names", "a scenario named 'a $x^{$ b' with a task 't $\\foo{$': the run draws its figures")
def _dollar_name():
    out = TMP / "dollar"
    scen = scenario(edit_from='name = "probe"', edit_to='name = "a $x^{$ b"', suffix='name = "t $\\\\foo{$"\n')
    rc, err = cli(["run", str(scen), "--out", str(out), "--no-video", "--quiet", "--workers", "1"])
    pngs = len(list(out.glob("*.png")))
    return f"exit {rc}: {err[-80:] if err else ''}{pngs} figures", rc == 0 and pngs > 3


scen_probe("a 300-character name", "name", edit_from='name = "probe"', edit_to=f'name = "{"n" * 300}"')
scen_probe("a 300-character task name", "task[1].name", suffix=f'name = "{"t" * 300}"\n')


@probe("report", "Markdown in a scenario name: no live link or image in report.html")
def _md_injection():
    import re

    out = TMP / "md"
    name = "x` [click](javascript:alert(1)) ![t](http:evil.example.com) <b>bold `y"
    rc, err = cli(["run", str(scenario(edit_from='name = "probe"', edit_to=f"name = '{name}'")), "--out", str(out),
                   "--no-video", "--quiet", "--workers", "1"])
    page = (out / "report.html").read_text() if rc == 0 else ""
    links = re.findall(r"<a [^>]*href=\"(?:javascript|http)[^\"]*\"", page, re.I)
    imgs = re.findall(r"<img [^>]*src=\"http[^\"]*\"", page, re.I)
    return f"exit {rc}: {len(links)} live links, {len(imgs)} external images, <b> live: {'<b>bold' in page}", \
        rc == 0 and not links and not imgs and "<b>bold" not in page


@probe("report", "a --out path with a newline stays inside the 'Reproduce with' code block")
def _newline_path():
    import markdown

    out = TMP / "new\nline"
    rc, err = cli(["run", str(scenario()), "--out", str(out), "--no-video", "--quiet", "--workers", "1"])
    html = markdown.markdown((out / "report.md").read_text()) if rc == 0 else ""
    block = html.split("<pre><code>", 1)[1].split("</code></pre>", 1)[0] if "<pre><code>" in html else ""
    return f"exit {rc}: the code block {'holds' if 'line' in block else '**lost**'} the path's second line", rc == 0 and "line" in block and "--out" in block


def _gym(**kw):
    from lhl_mujoco.envs.gym import ArmTrackEnv

    env = ArmTrackEnv(schedule="single", steps=3, **kw)
    env.reset(seed=0)
    return env


@probe("envs", "Gymnasium: an action of 1e200")
def _gym_huge():
    env = _gym()
    _, r, *_ = env.step(np.full(2, 1e200))
    return f"reward {r:.4g}", np.isfinite(r)


@probe("envs", "Gymnasium: the bare env truncates at the schedule's end and refuses a step after it")
def _gym_truncate():
    env = _gym()
    flags = [env.step(np.zeros(2))[3] for _ in range(3)]
    try:
        env.step(np.zeros(2))
        after = "**stepped on**"
    except RuntimeError as exc:
        after = f"refused: {str(exc)[:60]}"
    return f"truncated {flags}; 4th step {after}", flags == [False, False, True] and after.startswith("refused")


@probe("envs", "Gymnasium: an action of shape (1, 2)")
def _gym_shape():
    env = _gym()
    return refused(lambda: env.step(np.zeros((1, 2))), "action")


@probe("envs", "dm_control: finite action bounds, the Gymnasium env's, and 300 uniform random actions")
def _dmc_bounds():
    from lhl_mujoco.envs.dmc import PhysicsError, load

    env = load("track", seed=0, steps=300)
    spec = env.action_spec()
    same = np.array_equal(spec.minimum, _gym().action_space.low) and np.array_equal(spec.maximum, _gym().action_space.high)
    rng = np.random.default_rng(0)
    env.reset()
    try:
        for _ in range(300):
            env.step(rng.uniform(spec.minimum, spec.maximum))
        outcome = "300 steps, no PhysicsError"
    except PhysicsError as exc:
        outcome = f"**PhysicsError**: {str(exc)[:50]}"
    return f"bounds {spec.minimum} .. {spec.maximum}, same as Gymnasium: {same}; {outcome}", \
        bool(np.all(np.isfinite(spec.minimum)) and same and outcome.startswith("300"))


# ----------------------------------------------------------------------------- model checks (issue 20 item 8, issue 19)
def _arm_variant(tag, old, new):
    """A scenario on a copy of the paper arm with one edit (``old`` -> ``new`` in its XML)."""
    xml = (ROOT / "models" / "two_link_arm.xml").read_text()
    assert old in xml, old
    model = TMP / f"arm_{tag}.xml"
    model.write_text(xml.replace(old, new))
    p = TMP / f"arm_{tag}.toml"
    p.write_text(f'name = "{tag}"\n[plant]\nmodel = "{model}"\n[[task]]\nreference = "sinusoid"\nsteps = 30\n')
    return ["run", str(p), "--out", str(TMP / f"out_{tag}"), "--no-video", "--quiet", "--workers", "1"]


for what, tag, old, new, needle in [
        ('timestep="0"', "ts0", 'timestep="0.01"', 'timestep="0"', "timestep"),
        ('timestep="1e-7" (1e5 substeps per sample)', "ts1e7", 'timestep="0.01"', 'timestep="1e-7"', "timestep"),
        ("two motors on one joint (elbow unactuated)", "twomotors", '<motor name="elbow" joint="elbow"/>',
         '<motor name="elbow" joint="shoulder"/>', "'shoulder' is driven by 2 actuators"),
        ("a joint with no actuator", "noact", '<motor name="elbow" joint="elbow"/>', "", "'elbow' has no actuator"),
        ("a ball joint", "ball", '<joint name="elbow"/>', '<joint name="elbow" type="ball"/>', "'elbow' is a ball joint"),
        ("a free joint", "free", '<joint name="shoulder"/>', '<freejoint name="shoulder"/>', "'shoulder' is a free joint")]:
    cli_probe(f"model: {what}", lambda tag=tag, old=old, new=new: _arm_variant(tag, old, new), needle)
    probe("cli", f"model: {what}: --out untouched")(
        lambda tag=tag: (f"--out {'absent' if not (TMP / f'out_{tag}').exists() else 'CREATED'}", not (TMP / f"out_{tag}").exists()))


def run_all(only: str = ""):
    rows = []
    for i, (area, what, fn) in enumerate(PROBES, 1):
        if only and only not in area and only not in what:
            continue
        try:
            outcome, ok = fn()
        except Exception as exc:  # noqa: BLE001
            outcome, ok = f"**probe crashed: {type(exc).__name__}: {exc}**", False
        outcome = outcome.replace(str(TMP), "$TMP").replace(str(ROOT), ".")
        rows.append((i, area, what, outcome.replace("|", "\\|").replace("\n", " "), ok))
    return rows


def table(rows) -> str:
    n_ok = sum(r[4] for r in rows)
    areas = {}
    for r in rows:
        areas.setdefault(r[1], [0, 0])
        areas[r[1]][0] += 1
        areas[r[1]][1] += r[4]
    head = [f"{len(rows)} probes, {n_ok} behave as issues 10 and 20 ask, {len(rows) - n_ok} do not. "
            + "By area: " + ", ".join(f"{a} {ok}/{n}" for a, (n, ok) in areas.items()) + ".", "",
            "| # | area | probe | outcome | as asked |", "|---|---|---|---|---|"]
    return "\n".join(head + [f"| {i} | {a} | `{w}` | {o} | {'yes' if ok else '**no**'} |" for i, a, w, o, ok in rows]) + "\n"


DOC = """# Reliability: what hostile or careless input gets

The probes of issues 10 and 20, rerun by `python docs/tools/probes.py --write` (which rewrites
this file; `--only TEXT` runs the probes whose area or name holds TEXT).  Each probe passes when
the outcome is a valid run, or a one-line error (exit status 2 from the CLI) that names the key;
never a traceback, a silent coercion, a run directory that mixes two runs, a file removed that
lhl-mujoco did not write, or user text that becomes markup.  Issue 20's probes (from
`--overwrite on a directory lhl-mujoco did not write` on) cover data loss (overwrite, kinds,
the lock, a killed worker, stale sweeps), sizes counted before anything is built, names drawn
and rendered literally, and the environments' action bounds.  Ctrl-C and kill -9 are tested in
tests/cli/test_reliability.py and tests/runs/test_rundir.py (they need subprocesses; the lock race
there runs 300 trials); the hypothesis tests in tests/core/test_properties.py generate scenarios
and controller inputs beyond this table.

"""

if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    only = sys.argv[sys.argv.index("--only") + 1] if "--only" in sys.argv else ""  # e.g. --only run-dir (never with --write)
    rows = run_all(only)
    text = table(rows)
    print(text)
    if "--write" in sys.argv and not only:
        (ROOT / "docs" / "reliability.md").write_text(DOC + text)
    sys.exit(0 if all(r[4] for r in rows) else 1)
