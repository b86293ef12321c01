"""The compiled closed loop (lhl_mujoco.backends.numba_loop) against the Python callback route it replaces:
the same record, state and counters, and the Python route wherever it cannot run (with the reason).

No timing assertions here: speed is measured by ``lhl-mujoco bench``."""
import numpy as np
import pytest

from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.plants.plant import MujocoPlant
from lhl_mujoco.runs import rollout as rollout_mod
from lhl_mujoco.runs.baselines import PDController
from lhl_mujoco.runs.bench import arm_setup, bench_config, jaco_six_dof_xml
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task, paper_reference, single_task_schedule

TRACES = ("x", "u", "cost", "td", "u_tilde", "critic_norm", "actor_norm", "replay_rank", "replay_sigma_min",
          "feedforward", "inner_iterations")


def _both(monkeypatch, plant, make, sched, x0=None, **kw):
    """The rollout of a fresh ``make()`` on the Python callback route and on the compiled loop."""
    out = {}
    for native in (False, True):
        monkeypatch.setattr(rollout_mod, "NATIVE", native)
        plant.clipped = 0
        ctrl = make()
        rec = rollout_mod.rollout(plant, ctrl, sched, x0, callback_route=True, **kw)
        out[native] = (rec, ctrl, plant.clipped, plant.state.copy())
    return out


# The loop calls the same compiled act / learn entries as the Python route (bit for bit on the paper arm,
# measured), but what it computes itself (g(x) from MuJoCo, the clip) and numba's compile of a different
# overload can round differently, and a learning closed loop grows one rounding (1e-16) to ~1e-11 over
# these 260-600 steps (measured when the kernels were inlined into the loop).  "Up to rounding" is judged
# as the project's other closed-loop parity tests judge it, relative to each trace's largest value, at
# 1e-8: three orders above what rounding gave and seven below any change of the arithmetic.
TOL = 1e-8


def _rel(a, b) -> float:
    a, b = np.nan_to_num(np.asarray(a, float)), np.nan_to_num(np.asarray(b, float))
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300)) if a.size else 0.0


def _same_record(out, tol=TOL):
    (a, _, clip_a, xa), (b, _, clip_b, xb) = out[False], out[True]
    assert a.meta["native_loop"].startswith("off") and b.meta["native_loop"] == "on"
    for f in TRACES:
        A, B = getattr(a, f), getattr(b, f)
        assert np.array_equal(np.isnan(A), np.isnan(B)), f
        assert _rel(A, B) <= tol, f"{f}: relative difference {_rel(A, B):.3g} > {tol:g}"
    assert a.diverged_at == b.diverged_at and a.meta["divergence_reason"] == b.meta["divergence_reason"]
    assert clip_a == clip_b
    assert _rel(xa, xb) <= tol


def _same(out, tol=TOL):
    _same_record(out, tol)
    ca, cb = out[False][1], out[True][1]
    assert _rel(ca.w_c, cb.w_c) <= tol and _rel(ca.W_a, cb.W_a) <= tol
    assert (cb.state.k, cb.state.task_k, cb.task, cb._nz_i, cb.state.rank) == (ca.state.k, ca.state.task_k, ca.task, ca._nz_i,
                                                                           ca.state.rank)
    np.testing.assert_allclose(cb.state.feedforward, ca.state.feedforward, rtol=tol, atol=tol)


def test_paper_arm_stable_L10_same_record(monkeypatch):
    plant = MujocoPlant()
    sched = ReferenceSchedule((Task(single_task_schedule(1).tasks[0].reference, 600),))  # > 1 noise block, rank checks
    out = _both(monkeypatch, plant, lambda: LHLController(bench_config("stable", 10), plant, 0), sched)
    _same(out)


def test_window_types_resolved_once_per_loop(monkeypatch):
    """A rollout's windows (here 7: rank checks every 100 samples) resolve the compiled window for their
    argument types once, not at every window (numba's typeof of the 53 arguments costs ~0.5 ms), and the
    record is the one the per-window resolution gives (the Python route's, up to rounding)."""
    from lhl_mujoco.backends import numba_loop

    calls = []
    real = numba_loop.window_entry

    def counted(args, entry=numba_loop._entry):
        calls.append(entry)
        return real(args, entry)

    monkeypatch.setattr(numba_loop, "window_entry", counted)
    plant = MujocoPlant()
    sched = ReferenceSchedule((Task(single_task_schedule(1).tasks[0].reference, 600),))
    out = _both(monkeypatch, plant, lambda: LHLController(bench_config("stable", 10), plant, 0), sched)
    _same(out)
    assert calls == [numba_loop._entry]


def test_paper_arm_lifelong_switches_same_record(monkeypatch):
    """The suite's family on two tasks: a switch (consolidation in Python) between compiled stretches."""
    plant = MujocoPlant()
    ref = paper_reference()
    sched = ReferenceSchedule((Task(ref, 260), Task(ref, 260)))
    out = _both(monkeypatch, plant, lambda: LHLController(get_preset("lifelong-rbf"), plant, 2), sched)
    _same(out)
    assert out[True][1].task == 1


def test_six_dof_jaco_same_record(monkeypatch, tmp_path):
    """g(x) from MuJoCo (mj_fwdPosition + mj_solveM on the scratch data), computed in the compiled loop."""
    pytest.importorskip("dm_control")
    plant, cfg, ref, x0 = arm_setup("6-DoF Jaco", jaco_six_dof_xml(tmp_path), 10)
    sched = ReferenceSchedule((Task(ref, 150),))
    out = _both(monkeypatch, plant, lambda: LHLController(cfg, plant, 0), sched, x0)
    _same(out)


def test_divergence_bound_same_record(monkeypatch):
    """A sample beyond the rollout's bound: the plant is put back and the Python route words it, as before."""
    plant = MujocoPlant()
    sched = ReferenceSchedule((Task(single_task_schedule(1).tasks[0].reference, 300),))
    make = lambda: LHLController(bench_config("stable", 10), plant, 0)  # noqa: E731
    free = rollout_mod.rollout(plant, make(), sched, callback_route=True)
    bound = 0.999 * float(np.max(np.abs(free.x[1:])))  # crossed where |x| first comes within 0.1 % of its maximum
    out = _both(monkeypatch, plant, make, sched, divergence_state=bound)
    assert out[True][0].diverged_at is not None and "state left" in out[True][0].meta["divergence_reason"]
    _same(out)


def test_u0_pd_same_record(monkeypatch):
    """The u0 baseline (PDController): the fixed policy in the compiled loop."""
    plant = MujocoPlant()
    cfg = bench_config("stable", 1)
    sched = ReferenceSchedule((Task(single_task_schedule(1).tasks[0].reference, 400),))
    out = _both(monkeypatch, plant, lambda: PDController(plant.n, plant.m, cfg.kp, cfg.kd, np.diag(cfg.Q), np.diag(cfg.R)), sched)
    _same_record(out)


def test_fallbacks_say_why():
    plant = MujocoPlant()
    sched = ReferenceSchedule((Task(single_task_schedule(1).tasks[0].reference, 20),))
    cfg = bench_config("stable", 1)
    cases = [(LHLController(cfg, plant, 0, backend="numpy"), "'numpy' runs the step in Python"),
             (LHLController(get_preset("stable-pi"), plant, 0), "actor.pi_block")]
    for ctrl, why in cases:
        rec = rollout_mod.rollout(plant, ctrl, sched, callback_route=True)
        assert rec.meta["native_loop"].startswith("off: ") and why in rec.meta["native_loop"], rec.meta["native_loop"]
    rec = rollout_mod.rollout(plant, LHLController(cfg, plant, 0), sched)
    assert rec.meta["native_loop"] == "off: callback_route is off"
