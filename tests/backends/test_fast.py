"""The numba backend (lhl_mujoco/backends/numba_step.py) against the numpy reference path.

No timing assertions here: speed is measured by ``lhl-mujoco bench``."""
import warnings

import numpy as np
import pytest

from lhl_mujoco import backends
from lhl_mujoco.backends import attach
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.replay import ReplayBuffer
from lhl_mujoco.plants.plant import AnalyticPlant
from lhl_mujoco.runs.bench import BENCH_OVERRIDES
from lhl_mujoco.runs.schedule import single_task

PH = BENCH_OVERRIDES["paper-hybrid"]

# The stable preset's lspe_delta = 1e-8 makes S_phiphi + delta I nearly singular on the first
# steps of random data (condition ~1e10): two correct Cholesky implementations then differ by
# ~cond * eps ~ 1e-6.  The exact-arithmetic checks use delta = 1e-3 (the 'stable-ridge' value);
# 'stable-delta-1e-8' checks the preset as it is (delta 1e-5 since issue 13), at a tolerance that conditioning allows.
# rho 0.995 (the value before issue 13): with stable's rho 0.98 the ~50-sample memory of *random*
# transitions lets w_c pass the divergence bound by step ~58 (numpy), which ends the comparison;
# likewise the LSPE step 0.5: with stable's 0.75 (round 7) w_c passes it by step ~40 on random data.
# The preset as it is runs through both backends on a closed loop (test_closed_loop_300_steps).
WELL = {"critic.lspe_delta": 1e-3, "critic.replay_rho": 0.995, "critic.lspe_eta": 0.5}
VARIANTS = {
    "stable": ("stable", WELL, 1e-10),
    "stable-delta-1e-8": ("stable", {}, 1e-4),
    "stable-L0": ("stable", dict(WELL, **{"critic.inner_iterations": 0}), 1e-10),
    "stable-ewc": ("stable-paper-ewc", WELL, 1e-10),
    "stable-explicit-measured": ("stable", dict(WELL, **{"actor.consolidation_form": "explicit", "actor.lambda_a": 0.5,
                                                         "actor.greedy": "measured", "actor.hidden_law": "normalized"}), 1e-10),
    "stable-replace-noclip": ("stable", dict(WELL, **{"policy": "replace", "u0_steps": 5, "actor.error_clip": float("inf")}), 1e-10),
    "stable-clip-norm": ("stable", dict(WELL, **{"actor.error_clip_mode": "norm", "actor.error_clip": 1.0}), 1e-10),
    "stable-clip-elementwise": ("stable", dict(WELL, **{"actor.error_clip_mode": "elementwise", "actor.error_clip": 1.0}), 1e-10),
    "stable-critic-stops": ("stable", dict(WELL, **{"noise_steps": 20, "critic.learn_only_with_noise": True}), 1e-10),
    "paper-hybrid-repaired": ("paper-hybrid", PH, 1e-10),
    "paper-hybrid-critic-stops": ("paper-hybrid", dict(PH, **{"noise_steps": 20, "critic.learn_only_with_noise": True}), 1e-10),
    "paper-hybrid-frozen-td": ("paper-hybrid", {"critic.hidden_law": "normalized", "actor.hidden_law": "normalized",
                                                "critic.inner_iterations": 3}, 1e-10),
    "paper-hybrid-literal": ("paper-hybrid", {}, 1e-10),
    "paper-hybrid-gate-bias": ("paper-hybrid", dict(PH, **{"critic.replay_gate": "full-rank", "critic.input_bias": True,
                                                           "actor.input_bias": True, "critic.activation": "tanh"}), 1e-10),
}


def _build(cfg, be, seed=0, plant=None):
    plant = plant or AnalyticPlant()
    return attach(LHLController(cfg, plant.n, plant.m, plant.input_matrix, seed), be)


def _pair(preset, ov, seed=3):
    cfg = get_preset(preset).replace(**ov)
    out = [_build(cfg, be, seed) for be in ("numpy", "numba")]
    assert out[0].backend_step is None and out[1].backend_step is not None and out[1].backend == "numba"
    return out


def _close(a, b, rtol, what):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.max(np.abs(a)), 1e-12) if a.size else 1.0
    err = np.max(np.abs(a - b)) / scale if a.size else 0.0
    assert err <= rtol, f"{what}: relative difference {err:.3g} > {rtol:g}"


def _state_close(c0, c1, rtol):
    s0, s1 = c0.state_dict(), c1.state_dict()
    assert s0.keys() == s1.keys()
    for k in s0:
        if k in ("config", "config_fingerprint"):  # the fingerprint is the config's
            continue
        v0, v1 = s0[k], s1[k]
        if v0 is None or isinstance(v0, str):
            assert v0 == v1, k
        else:
            _close(v0, v1, rtol, k)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_random_transitions_match_numpy(name):
    """The same random transitions through both backends: every state array and diagnostic agrees."""
    preset, ov, tol = VARIANTS[name]
    c0, c1 = _pair(preset, ov)
    rng = np.random.default_rng(7)
    # the literal laws diverge at k = 2; delta 1e-8 on random data at k = 42 (both backends)
    steps = {"paper-hybrid-literal": 2, "stable-delta-1e-8": 30}.get(name, 60)
    for k in range(steps):
        if k == steps // 2:
            c0.task_switch()
            c1.task_switch()
            # put the actor inside its learning window for the second half
            c0.task_k = c1.task_k = 1000 if c0.config.actor.learn_window else c0.task_k
        x, xd, x1, xd1 = (rng.uniform(-1, 1, 4) for _ in range(4))
        u0 = c0.act(x, xd)
        u1 = c1.act(x, xd)
        _close(u0, u1, tol, f"act at step {k}")
        u = rng.uniform(-3, 3, 2)
        d0 = c0.learn(x, xd, u, x1, xd1)
        d1 = c1.learn(x, xd, u, x1, xd1)
        assert d0.keys() == d1.keys()
        for key in d0:
            if key == "td":
                # E = L + gamma J(k+1) - J(k) cancels: its error scales with its terms, not with E
                cost = float(np.sum(c0.config.Q * (x - xd) ** 2) + np.sum(c0.config.R * u**2))
                err = abs(d0[key] - d1[key]) / max(abs(d0[key]), cost)
                assert err <= tol, f"td at step {k}: difference {err:.3g} of max(|E|, L(k)) > {tol:g}"
                continue
            if key == "replay_sigma_min" and c0.sums is not None:
                # one LAPACK call on sums that agree to tol: lambda = sigma^2 agrees to ~eps * lambda_max
                # (below that, a rank-deficient stack's smallest eigenvalue is rounding noise in both)
                lmax = float(np.linalg.eigvalsh(c0.sums.Sff / max(c0.sums.n_eff, 1e-300))[-1])
                err = abs(d0[key] ** 2 - d1[key] ** 2)
                assert err <= tol * d0[key] ** 2 + 1e3 * np.finfo(float).eps * lmax, f"sigma_min at step {k}"
                continue
            if key == "replay_sigma_min" and c0.buffer is not None and c0.buffer.size:
                # one LAPACK SVD on stacks that agree to tol: ~eps * s_max
                Xp, Xn, _ = c0.buffer.samples()
                stack = c0.config.gamma * c0.cfeat(Xn) - c0.cfeat(Xp)
                smax = float(np.linalg.svd(ReplayBuffer.normalized(stack), compute_uv=False)[0])
                err = abs(d0[key] - d1[key])
                assert err <= tol * d0[key] + 100 * np.finfo(float).eps * smax, f"sigma_min at step {k}"
                continue
            # u~ = u_hat - u* cancels (|u*| ~ 1e2 against |u~| <= clip): 1e-12 in w_c is ~1e-9 there
            _close(d0[key], d1[key], max(tol, 1e-8) if key == "u_tilde" else tol, f"{key} at step {k}")
        _state_close(c0, c1, tol)


@pytest.mark.parametrize("preset,ov", [("stable", {}), ("stable", WELL), ("paper-hybrid", PH)], ids=["stable", "stable-well", "paper-hybrid"])
def test_closed_loop_300_steps(preset, ov):
    xd = single_task(301).xd_array()
    traj = []
    for be in ("numpy", "numba"):
        plant = AnalyticPlant()
        ctrl = _build(get_preset(preset).replace(**ov), be, 0, plant)
        x = plant.reset(np.array([0.0, 1.0, 1.0, 0.0]))
        xs, us = [x], []
        for k in range(300):
            u = ctrl.act(x, xd[k])
            x1 = plant.step(u)
            ctrl.learn(x, xd[k], u, x1, xd[k + 1])
            xs.append(x1)
            us.append(u)
            x = x1
        traj.append((np.array(xs), np.array(us), ctrl))
    _close(traj[0][0], traj[1][0], 1e-8, "state trajectory")
    _close(traj[0][1], traj[1][1], 1e-8, "control trajectory")
    # Two backward-stable Cholesky solvers (numpy's LAPACK, fast.py's own) agree to ~cond * eps
    # per solve; with the preset's delta = 1e-8 the preconditioner has cond ~1e8 here
    tol = 1e-8
    c0 = traj[0][2]
    if c0.sums is not None:
        M = c0.sums.Sff + c0.config.critic.lspe_delta * c0.sums.n_eff * np.eye(len(c0.w_c))
        tol = max(tol, 100 * np.linalg.cond(M) * np.finfo(float).eps)
    _state_close(traj[0][2], traj[1][2], tol)


@pytest.mark.parametrize("preset,ov", [("stable", WELL), ("paper-hybrid", PH)])
def test_checkpoint_crosses_backends(tmp_path, preset, ov):
    plant = AnalyticPlant()
    rng = np.random.default_rng(1)
    data = [tuple(rng.uniform(-1, 1, 4) for _ in range(4)) + (rng.uniform(-2, 2, 2),) for _ in range(40)]
    for save_be, load_be in (("numpy", "numba"), ("numba", "numpy")):
        a = _build(get_preset(preset).replace(**ov), save_be, 2, plant)
        for x, xd, x1, xd1, u in data[:20]:
            a.act(x, xd)
            a.learn(x, xd, u, x1, xd1)
        path = a.save(tmp_path / f"{save_be}.npz")
        b = LHLController.load(path, plant.input_matrix)
        assert b.backend == "numpy" and "backend" not in b.config.to_dict()  # the backend is not saved
        # the same state, continued under the other backend
        c = _build(b.config, load_be, 2, plant)
        c.load_state_dict({**b.state_dict()})
        assert (c.backend_step is not None) == (load_be == "numba")
        for x, xd, x1, xd1, u in data[20:]:
            _close(a.act(x, xd), c.act(x, xd), 1e-10, "act after load")
            da, dc = a.learn(x, xd, u, x1, xd1), c.learn(x, xd, u, x1, xd1)
            _close(da["td"], dc["td"], 1e-10, "td after load")
        _state_close(a, c, 1e-10)


def test_unsupported_option_falls_back_with_warning():
    cfg = get_preset("paper-lifelong")  # MLP critic with EWC
    assert backends.unsupported("numba", cfg) == ["critic.ewc=True with critic.kind='mlp' (hidden-layer Fisher by backpropagation)"]
    assert backends.unsupported("numpy", cfg) == []
    backends._WARNED.clear()
    with pytest.warns(RuntimeWarning, match="critic.ewc"):
        c = _build(cfg, "numba")
    assert c.backend_step is None and c.backend == "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # one-time: no second warning
        _build(cfg, "numba")
    # every reason is named, from the one declaration (numba_step.unsupported)
    two = cfg.replace(**{"actor.pi_ridge": 2.0})
    assert len(backends.unsupported("numba", two)) == 2


def test_backend_is_a_run_option_not_a_config_key():
    from lhl_mujoco.core.config import ControllerConfig
    from lhl_mujoco.runs.spec import RunSpec

    with pytest.raises(ValueError, match="run option"):
        get_preset("stable").replace(backend="numba")
    with pytest.raises(ValueError, match="unknown backend"):
        attach(LHLController(get_preset("stable"), 4, 2, AnalyticPlant().input_matrix), "cuda")
    with pytest.raises(ValueError, match="unknown backend"):
        RunSpec(label="s", controller="stable", backend="cuda")
    assert RunSpec(label="s", controller="stable").backend == "numba"  # fast by default
    # a config saved with the old backend field still loads (the key is dropped)
    d = get_preset("stable").to_dict()
    assert "backend" not in d
    assert ControllerConfig.from_dict(dict(d, backend="numba")) == get_preset("stable")
    assert LHLController(get_preset("stable"), 4, 2, AnalyticPlant().input_matrix).backend == "numpy"


def test_run_spec_records_the_backend_that_ran():
    from lhl_mujoco.runs.spec import RunSpec, run_spec

    backends._WARNED.clear()
    for ctrl, be, ran in (("stable", "numba", "numba"), ("stable", "numpy", "numpy"), ("u0", "numba", "numpy")):
        rec = run_spec(RunSpec(label="s", controller=ctrl, cost_preset="stable", plant="analytic", steps=(20,), backend=be))
        assert rec.meta["backend"] == ran
    with pytest.warns(RuntimeWarning, match="critic.ewc"):
        rec = run_spec(RunSpec(label="s", controller="paper-lifelong", plant="analytic", steps=(5,), backend="numba"))
    assert rec.meta["backend"] == "numpy"


def test_divergence_and_bad_input_same_errors():
    from lhl_mujoco.errors import ControllerDiverged

    c0, c1 = _pair("paper-hybrid", {"critic.inner_iterations": 10})  # literal laws: diverge fast
    rng = np.random.default_rng(0)
    msgs = []
    for c in (c0, c1):
        r = np.random.default_rng(0)
        with pytest.raises(ControllerDiverged) as ei:
            for _ in range(200):
                x, xd, x1, xd1 = (r.uniform(-1, 1, 4) for _ in range(4))
                c.learn(x, xd, c.act(x, xd), x1, xd1)
        msgs.append((ei.value.step, ei.value.what.split(" reached")[0].split(" became")[0]))
        with pytest.raises(ControllerDiverged, match="diverged earlier"):  # a diverged controller is not used again
            c.act(np.array([np.nan, 0, 0, 0]), np.zeros(4))
    assert msgs[0] == msgs[1]
    del rng


def test_learn_at_another_state_than_act_matches_numpy():
    """learn() reuses act()'s actor layers only when it is called at the same X_a: a learn() at
    another state, or two acts before one learn, must still match the numpy path."""
    c0, c1 = _pair("stable", WELL)
    c0.task_k = c1.task_k = 1000  # inside the actor's learning window
    rng = np.random.default_rng(11)
    for k in range(30):
        x, xd, x1, xd1, xo = (rng.uniform(-1, 1, 4) for _ in range(5))
        for c in (c0, c1):
            c.act(xo, xd)  # act elsewhere
            if k % 2:
                c.act(x, xd)  # and, every other step, also at the learn state
        u = rng.uniform(-3, 3, 2)
        d0, d1 = c0.learn(x, xd, u, x1, xd1), c1.learn(x, xd, u, x1, xd1)
        _close(d0["u_tilde"], d1["u_tilde"], 1e-8, f"u_tilde at step {k}")
        _state_close(c0, c1, 1e-10)


def test_learn_rejects_wrong_shapes_on_both_backends():
    for c in _pair("stable", WELL):
        x = np.zeros(4)
        with pytest.raises(ValueError, match="x_next must have shape"):
            c.learn(x, x, np.zeros(2), np.zeros(3), x)
        with pytest.raises(ValueError, match="u must have shape"):
            c.learn(x, x, np.zeros(3), x, x)
        with pytest.raises(ValueError, match="shape"):
            c.act(np.zeros((2, 2)), x)
        assert c.k == 0  # nothing was learned


def test_noise_drawn_in_blocks_is_the_per_step_stream(tmp_path):
    """The compiled path draws the probing noise NOISE_BLOCK steps ahead: its actions, and the RNG
    state a checkpoint records, must be those of one draw per step, across block boundaries."""
    from lhl_mujoco.backends import numba_step as fast

    c0, c1 = _pair("stable", WELL)
    x, xd = np.array([0.1, -0.2, 0.3, 0.0]), np.zeros(4)
    n = fast.NOISE_BLOCK + 44
    for k in range(n):
        _close(c0.act(x, xd), c1.act(x, xd), 1e-12, f"act at step {k}")
        if k in (3, fast.NOISE_BLOCK - 1, fast.NOISE_BLOCK):
            assert c0.state_dict()["noise_rng"] == c1.state_dict()["noise_rng"], k
    c2 = LHLController.load(c1.save(tmp_path / "c1.npz"), AnalyticPlant().input_matrix)
    for k in range(fast.NOISE_BLOCK):
        u0 = c0.act(x, xd)
        _close(u0, c1.act(x, xd), 1e-12, f"act at step {n + k}")
        _close(u0, c2.act(x, xd), 1e-12, f"act after load at step {n + k}")


def test_bench_smoke():
    """``lhl-mujoco bench`` end to end on a few steps (its numbers are not checked: timings
    belong to the bench, not to tests)."""
    from lhl_mujoco.runs.bench import format_bench, run_bench

    res = run_bench(presets=("stable",), L_values=(0, 1), steps=20, backends=("numpy", "numba"), repeats=2)
    text = format_bench(res)
    assert len(res["controller"]) == 4 and len(res["controller_mujoco"]) == 2
    for r in res["controller"] + res["controller_mujoco"]:
        assert r["us_per_step"] > 0 and r["us_per_step_replay"] > 0 and r["restarts"] == 0
    assert "replay" in text and "MuJoCo arm" in text


@pytest.mark.parametrize("p", [1, 2, 3, 5, 8, 45, 46])
def test_cholesky_matches_numpy_and_reports_the_failing_pivot(p):
    """fast._chol_lower against np.linalg.cholesky (even and odd sizes, the 4-row tail), the
    diagonal shift, and LAPACK's info for a matrix that is not positive definite."""
    from lhl_mujoco.backends import numba_step as fast

    rng = np.random.default_rng(p)
    A = rng.standard_normal((p, p + 3))
    S = A @ A.T + 0.1 * np.eye(p)
    W = np.full((p, p), np.nan)  # the strict upper triangle stays untouched
    assert fast._chol_lower(S, 0.5, W) == 0
    L = np.linalg.cholesky(S + 0.5 * np.eye(p))
    assert np.max(np.abs(np.tril(np.nan_to_num(W)) - L)) <= 1e-13 * np.abs(L).max()
    assert np.all(np.isnan(W[np.triu_indices(p, 1)]))
    if p >= 3:
        S2 = S.copy()
        S2[2, 2] = -1.0  # the third pivot fails
        assert fast._chol_lower(S2, 0.0, np.zeros((p, p))) == 3


def test_compiled_path_converts_lists_float32_and_strided_inputs():
    """The compiled entry points trust their argument types, so act() / learn() must convert
    whatever they are given: lists, float32 and non-contiguous views give the float64 result."""
    c1 = _pair("stable", WELL)[1]
    c0 = _build(c1.config, "numba", 3)  # a second numba controller
    rng = np.random.default_rng(4)
    for k in range(12):
        x, xd, x1, xd1 = (rng.uniform(-1, 1, 4).astype(np.float32).astype(np.float64) for _ in range(4))
        u = rng.uniform(-3, 3, 2)
        strided = np.repeat(x, 2)[::2]  # a non-contiguous view holding x
        assert not strided.flags.c_contiguous
        _close(c0.act(x, xd), c1.act(strided, list(xd)), 0.0, f"act at step {k}")
        d0 = c0.learn(x, xd, u, x1, xd1)
        d1 = c1.learn(list(x), xd.astype(np.float32), u.tolist(), x1, tuple(xd1))
        _close(d0["td"], d1["td"], 0.0, f"td at step {k}")
    _state_close(c0, c1, 0.0)


@pytest.mark.parametrize("preset,ov", [("stable", WELL), ("paper-hybrid", PH)])
def test_deepcopy_of_a_compiled_controller_continues_identically(preset, ov):
    """copy.deepcopy forks a compiled controller mid-run (after a task switch, inside a noise
    block): the copy binds its own state and both continue bit for bit."""
    import copy

    a = _pair(preset, ov)[1]
    rng = np.random.default_rng(9)
    data = [tuple(rng.uniform(-1, 1, 4) for _ in range(4)) + (rng.uniform(-2, 2, 2),) for _ in range(40)]
    for k, (x, xd, x1, xd1, u) in enumerate(data[:20]):
        if k == 10:
            a.task_switch()
        a.act(x, xd)
        a.learn(x, xd, u, x1, xd1)
    b = copy.deepcopy(a)
    assert b.backend_step is not None and b.w_c is not a.w_c and b.backend_step.st is b.state
    for x, xd, x1, xd1, u in data[20:]:
        _close(a.act(x, xd), b.act(x, xd), 0.0, "act of the copy")
        _close(a.learn(x, xd, u, x1, xd1)["td"], b.learn(x, xd, u, x1, xd1)["td"], 0.0, "td of the copy")
    _state_close(a, b, 0.0)


def _traces(ctrl, steps=45, seed=5):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        x, xd, x1, xd1 = (rng.uniform(-1, 1, 4) for _ in range(4))
        u = ctrl.act(x, xd)
        d = ctrl.learn(x, xd, u, x1, xd1)
        out.append((d["replay_rank"], d["replay_sigma_min"], d["td"]))
    return np.array(out)


@pytest.mark.parametrize("preset,ov", [("stable", WELL), ("paper-hybrid", PH)], ids=["lspe", "gradient"])
def test_rank_check_every_n_steps_holds_in_between(preset, ov):
    """critic.rank_every = N: the traced rank / sigma_min are the per-step check's values at the
    steps k % N == 0 and hold them in between, on both backends; N = 1 is the per-step check."""
    ref = {}
    for be in ("numpy", "numba"):
        c1, cN = (_pair(preset, dict(ov, **{"critic.rank_every": N}))[be == "numba"] for N in (1, 7))
        t1, tN = _traces(c1), _traces(cN)
        assert np.array_equal(t1[:, 2], tN[:, 2])  # the check is a diagnostic: learning is unchanged
        held = t1[(np.arange(len(t1)) // 7) * 7, :2]
        assert np.array_equal(tN[:, :2], held)
        ref[be] = t1
    _close(ref["numpy"][:, 0], ref["numba"][:, 0], 0.0, "rank, N = 1")


def test_full_rank_gate_checks_every_step():
    """Under critic.replay_gate = 'full-rank' the rank decides whether to replay, so it is checked
    every step whatever rank_every says: the run is the one with rank_every = 1."""
    gate = dict(PH, **{"critic.replay_gate": "full-rank"})
    for be in (0, 1):
        a = _pair("paper-hybrid", dict(gate, **{"critic.rank_every": 1}))[be]
        b = _pair("paper-hybrid", dict(gate, **{"critic.rank_every": 100}))[be]
        assert a.rank_every == b.rank_every == 1
        ta, tb = _traces(a), _traces(b)
        assert np.array_equal(ta, tb)
        _state_close(a, b, 0.0)


SCENARIO = """
name = "be"
seeds = [0]
{top}
[plant]
engine = "analytic"
[controller]
preset = "stable"
{ctrl}
[[task]]
reference = "sinusoid"
steps = 30
"""


@pytest.mark.slow
def test_scenario_backend_key_and_cli_option(tmp_path):
    from lhl_mujoco.cli import main
    from lhl_mujoco.errors import ScenarioError
    from lhl_mujoco.runs.scenario import load_scenario, scenario_specs

    def load(top="", ctrl=""):
        p = tmp_path / "s.toml"
        p.write_text(SCENARIO.format(top=top, ctrl=ctrl))
        return p, load_scenario(p)

    _, sc = load()
    assert {s.backend for s in scenario_specs(sc)[0]} == {"numba"}  # fast by default
    _, sc = load(top='backend = "numpy"')
    assert {s.backend for s in scenario_specs(sc)[0]} == {"numpy"}
    p, sc = load(ctrl='backend = "numpy"')
    assert {s.backend for s in scenario_specs(sc)[0]} == {"numpy"}
    assert {s.backend for s in scenario_specs(sc, backend="numba")[0]} == {"numba"}  # --backend wins
    with pytest.raises(ScenarioError, match="controller.backend"):
        load(ctrl='backend = "cuda"')
    with pytest.raises(ScenarioError, match="twice"):
        load(top='backend = "numpy"', ctrl='backend = "numba"')
    p, _ = load(ctrl='backend = "numpy"')
    assert main(["run", str(p), "--out", str(tmp_path / "out"), "--no-video", "--quiet", "--workers", "1", "--backend", "numba"]) == 0


def test_studies_pass_the_backend_to_every_spec():
    from lhl_mujoco.runs.studies import build_specs

    for be in ("numpy", "numba"):
        specs, _ = build_specs("hybrid", ["stable"], [0], plant="analytic", steps=(10,), backend=be)
        assert {s.backend for s in specs} == {be}
        assert all("backend" not in dict(s.overrides) for s in specs)
    assert {s.backend for s in build_specs("lifelong", ["stable"], [0])[0]} == {"numba"}


def test_backends_use_only_the_public_contract():
    """No backend reads or writes a private attribute of the controller (or of its state): the
    contract is ControllerState's fields and the controller's public helpers.  And core imports
    no numba (the numpy reference runs without it)."""
    import ast
    from pathlib import Path

    import lhl_mujoco

    pkg = Path(lhl_mujoco.__file__).parent
    for path in (pkg / "backends").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                base = node.value
                owner = base.attr if isinstance(base, ast.Attribute) else getattr(base, "id", "")
                assert owner not in ("ctrl", "controller", "st", "state"), f"{path.name}:{node.lineno} uses {owner}.{node.attr}"
    for path in (pkg / "core").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                assert not any(n.split(".")[0] == "numba" for n in names), f"core/{path.name} imports numba"
