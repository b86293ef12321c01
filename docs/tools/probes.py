"""Abuse probes of issue 10: hostile or careless input to scenarios, the CLI, checkpoints, the
controller and run directories.  Runs each probe and writes the table of docs/reliability.md.

    python docs/tools/probes.py            # prints the table
    python docs/tools/probes.py --write    # also rewrites docs/reliability.md

Each probe passes when its outcome is what issue 10 asks for: a valid run, or a one-line error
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
    out.mkdir()
    (out / "stale.npz").write_text("old")
    rc, _ = cli(["run", str(scenario()), "--out", str(out), "--no-video", "--quiet", "--workers", "1", "--overwrite"])
    return f"exit {rc}, stale file {'kept' if (out / 'stale.npz').exists() else 'removed'}", rc == 0 and not (out / "stale.npz").exists()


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
    from lhl_mujoco.runs.schedule import single_task

    xml = (ROOT / "models" / "two_link_arm.xml").read_text()
    lim = TMP / "lim.xml"
    lim.write_text(xml.replace('<motor ctrllimited="false" gear="1"/>', '<motor ctrllimited="true" ctrlrange="-5 5" gear="1"/>'))
    plant = MujocoPlant(lim)
    rec = rollout(plant, PDController(4, 2, 100, 20, np.eye(4), 0.01 * np.eye(2)), single_task(30), callback_route=True)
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


def run_all():
    rows = []
    for i, (area, what, fn) in enumerate(PROBES, 1):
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
    head = [f"{len(rows)} probes, {n_ok} behave as issue 10 asks, {len(rows) - n_ok} do not. "
            + "By area: " + ", ".join(f"{a} {ok}/{n}" for a, (n, ok) in areas.items()) + ".", "",
            "| # | area | probe | outcome | as asked |", "|---|---|---|---|---|"]
    return "\n".join(head + [f"| {i} | {a} | `{w}` | {o} | {'yes' if ok else '**no**'} |" for i, a, w, o, ok in rows]) + "\n"


DOC = """# Reliability: what hostile or careless input gets

Issue 10's probes, rerun by `python docs/tools/probes.py --write` (which rewrites this file).
Each probe passes when the outcome is a valid run, or a one-line error (exit status 2 from the
CLI) that names the key; never a traceback, a silent coercion, or a run directory that mixes
two runs.  Ctrl-C and kill -9 are tested in tests/cli/test_reliability.py and tests/runs/test_rundir.py
(they need subprocesses); the hypothesis tests in tests/core/test_properties.py generate scenarios
and controller inputs beyond this table.

"""

if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    rows = run_all()
    text = table(rows)
    print(text)
    if "--write" in sys.argv:
        (ROOT / "docs" / "reliability.md").write_text(DOC + text)
    sys.exit(0 if all(r[4] for r in rows) else 1)
