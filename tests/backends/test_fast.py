"""The compiled step (backend 'numba') against the reference (backend 'numpy'): the same kernels of
lhl_mujoco.core, compiled or run as Python: the compiled path's coverage over every shipped preset, the
per-step parity over every preset, the closed loop, checkpoints and the well-conditioned parity over the
presets' pairwise cover of options (tests/preset_cover.py; ``LHL_TEST_EVERY_PRESET=1`` runs every preset).

No timing assertions here: speed is measured by ``lhl-mujoco bench``."""
import copy
import functools
import warnings

import numpy as np
import pytest
from preset_cover import presets_to_test

from lhl_mujoco import backends
from lhl_mujoco.core import kernel, linalg
from lhl_mujoco.core.continual import ContinualController, wrap
from lhl_mujoco.core.controller import NOISE_BLOCK, LHLController
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.plants.plant import AnalyticPlant
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task, paper_reference, paper_schedule

EPS = np.finfo(float).eps
#: the presets the per-preset parity runs: every pair of option choices that a shipped preset combines
#: (tests/preset_cover.py; LHL_TEST_EVERY_PRESET=1 for all)
COVER = presets_to_test()
#: a well-conditioned LSPE preconditioner for random data (delta 1e-3, the 'stable-ridge' value):
#: the shipped presets' delta 1e-5 gives cond(M) up to ~1e7 on the first random samples, where two
#: backward-stable solvers differ by ~cond * eps
WELL = {"critic.lspe_delta": 1e-3, "critic.replay_rho": 0.995, "critic.lspe_eta": 0.5}


def _pair(cfg, seed=3, plant=None):
    plant = plant or AnalyticPlant()
    return LHLController(cfg, plant, seed, backend="numpy"), LHLController(cfg, plant, seed, backend="numba")


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    if a.size == 0:
        return 0.0
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


def _state_close(c0, c1, rtol, what=""):
    s0, s1 = c0.state_dict(), c1.state_dict()
    assert s0.keys() == s1.keys()
    for k, v in s0.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            err = _rel(v, s1[k])
            assert err <= rtol, f"{what}{k}: relative difference {err:.3g} > {rtol:.3g}"
        elif k not in ("config", "config_fingerprint"):
            assert (v == s1[k]) if not isinstance(v, np.ndarray) else np.array_equal(v, s1[k]), f"{what}{k}"


def _preconditioner_cond(c):
    """cond of the exact LSPE preconditioner of the reference's sums (1 for the gradient law)."""
    S = c.sums
    if S is None or S.n_eff == 0:
        return 1.0
    M = S.S_phiphi() + c.config.critic.lspe_delta * S.n_eff * np.eye(len(S.SfL))
    return float(np.linalg.cond(M))


def _random_transitions(cfg, steps=60, tol=1e-9, sync=True):
    """Random transitions through both backends; with ``sync`` the compiled controller starts each
    step from the reference's state, so the comparison is per step (no accumulated rounding)."""
    c0, c1 = _pair(cfg)
    rng = np.random.default_rng(7)
    for k in range(steps):
        if k == steps // 2:
            c0.task_switch()
            c1.task_switch()
            if cfg.actor.learn_window:  # the actor inside its learning window for the second half
                c0.task_k = c1.task_k = cfg.actor.learn_window[0]
        if sync:
            c1.load_state_dict(c0.state_dict())
        x, xd, x1, xd1 = (rng.uniform(-1, 1, 4) for _ in range(4))
        u = rng.uniform(-3, 3, 2)
        try:
            a0 = c0.act(x, xd)
            d0 = c0.learn(x, xd, u, x1, xd1)
        except Exception as exc:  # the literal laws diverge within a few steps: on both backends
            with pytest.raises(type(exc)):
                c1.act(x, xd)
                c1.learn(x, xd, u, x1, xd1)
            return k
        a1 = c1.act(x, xd)
        d1 = c1.learn(x, xd, u, x1, xd1)
        bound = max(tol, 100 * EPS * _preconditioner_cond(c0))  # what the conditioning of this step allows
        assert _rel(a0, a1) <= bound, f"act at step {k}"
        assert d0.keys() == d1.keys()
        assert d0["inner_iterations"] == d1["inner_iterations"], f"inner iterations at step {k}"
        cost = float(np.sum(cfg.Q * (x - xd) ** 2) + np.sum(cfg.R * u ** 2))
        # E = L + gamma J(k+1) - J(k) cancels: its error scales with its terms, not with E
        assert abs(d0["td"] - d1["td"]) <= bound * max(abs(d0["td"]), cost, 1.0), f"td at step {k}"
        # u~ = u_hat - u* cancels (|u*| ~ 1e2 against |u~| <= clip)
        assert _rel(d0["u_tilde"], d1["u_tilde"]) <= 10 * bound, f"u_tilde at step {k}"
        for key in ("critic_norm", "actor_norm", "feedforward"):
            assert _rel(d0[key], d1[key]) <= bound, f"{key} at step {k}"
        _state_close(c0, c1, bound, f"step {k}: ")
    return steps


def test_the_compiled_path_covers_every_shipped_preset():
    for name, cfg in PRESETS.items():
        assert backends.unsupported("numba", cfg) == [], name
        assert LHLController(cfg, AnalyticPlant(), 0).backend == "numba", name


@pytest.mark.parametrize("name", list(PRESETS))
def test_random_transitions_per_step(name):
    """Every shipped preset as it is: one step from the same state agrees to 1e-9 relative (or
    100 cond(M) eps where the LSPE preconditioner's conditioning allows no better)."""
    # the literal laws diverge within a few steps, and on random data the LSPE presets' short memory
    # (rho 0.98) lets w_c pass divergence_weights after 35-50: on both backends at the same step
    steps = _random_transitions(PRESETS[name])
    assert steps >= (2 if name.startswith(("paper", "aotc", "no-lhl")) else 30)


@pytest.mark.parametrize("name", [n for n in COVER if PRESETS[n].critic.law == "lspe"])
def test_random_transitions_well_conditioned_to_1e9(name):
    """The LSPE presets with a well-conditioned preconditioner: 1e-9 per step, flat."""
    cfg = PRESETS[name].replace(**WELL)
    c0 = LHLController(cfg, AnalyticPlant(), 3, backend="numpy")
    assert _preconditioner_cond(c0) == 1.0
    _random_transitions(cfg, tol=1e-9)


@pytest.mark.parametrize("name", ["stable", "lifelong-rbf", "lifelong-rbf-qrbf", "paper-hybrid", "paper-lifelong", "stable-pi"])
def test_random_transitions_accumulated(name):
    """Without re-synchronising: 60 steps of accumulated rounding stay at the conditioning's level."""
    cfg = PRESETS[name]
    if cfg.critic.law == "lspe":
        cfg = cfg.replace(**WELL)
    if name.startswith("paper"):
        cfg = cfg.replace(**{"critic.hidden_law": "normalized", "actor.hidden_law": "normalized"})
    _random_transitions(cfg, tol=1e-7, sync=False)


def _closed_loop_schedule():
    # the stable family's actor learns from task-local step 1000 on: a 1200-step task 1 reaches it.
    # Tasks 2-3 need only the switches: the detectors (holdoff 500) flag the first at step 1201 and
    # hold off the second, for 100- and 200-step tasks alike; the actor does not learn in them
    return paper_schedule((1200, 100, 100))


def _every_preset_case(cfg):
    """The closed loop of every preset, 800 samples where the preset's actor learns from task-local step
    1000 (all but a few): its window moved to start at 400, so task 1 (600 samples, past the detectors'
    500-sample holdoff) holds the same 200 learning steps and the same code paths as 1200 samples of
    :func:`_closed_loop_schedule` (the window's stop is reached in neither); others run that schedule."""
    w = cfg.actor.learn_window
    if w and w[0] == 1000:
        return cfg.replace(**{"actor.learn_window": (400, w[1])}), paper_schedule((600, 100, 100))
    return cfg, _closed_loop_schedule()


@pytest.mark.slow
@pytest.mark.parametrize("name", COVER)
def test_closed_loop_every_preset(name):
    """Both backends in the closed loop (analytic arm, two task switches, the actor learning in task 1):
    the states, controls and every diagnostic agree to the accuracy the conditioning allows."""
    _closed_loop(*_every_preset_case(PRESETS[name]))


@pytest.mark.parametrize("name", ["stable", "lifelong-rbf-qrbf", "paper-lifelong", "aotc"])
def test_closed_loop(name):
    cfg = PRESETS[name]
    if name in ("paper-lifelong", "aotc"):
        # the literal laws diverge within a few steps.  The repaired MLP learners are chaotic: a
        # rounding difference grows ~1e3-fold per 50 samples (1e-16 at step 50, 1e-13 at 100, 1e-7
        # at 150, measured), so two correct implementations agree for ~100 samples, not for a run
        cfg = cfg.replace(**{"critic.hidden_law": "normalized", "actor.hidden_law": "normalized"})
        _closed_loop(cfg, paper_schedule((240, 30, 30)), compare=100)
    else:
        _closed_loop(cfg, paper_schedule((1050, 100, 100)))


def test_closed_loop_with_rehearsal_and_switch_detection():
    """The continual wrapper's rehearsal steps rebind the actor's weights between compiled steps, and
    its detector acts on the compiled step's E_TD: task 2's learning window (task-local 1000-1050)
    rehearses task 1's memory, and the detector (not the schedule) switches."""
    cfg = PRESETS["lifelong-cl-rehearsal-detect-td"]
    assert cfg.actor.rehearsal > 0 and cfg.switch_detect == "td"
    _closed_loop(cfg, paper_schedule((1100, 1050, 20)))


def _closed_loop(cfg, sched, compare=None):
    """Both backends through ``continual.wrap`` (as a run builds them: switch detection and rehearsal
    around the controller when the config asks)."""
    recs, ctrls = [], []
    for be in ("numpy", "numba"):
        plant = AnalyticPlant()
        ctrls.append(wrap(LHLController(cfg, plant, 0, backend=be)))
        recs.append(rollout(plant, ctrls[-1], sched))
    a, b = recs
    if isinstance(ctrls[0], ContinualController):  # the same switches acted on, the same memory
        assert ctrls[0].switch_log() == ctrls[1].switch_log()
    if compare is None:
        assert a.diverged_at == b.diverged_at
    n = min(a.valid_steps, b.valid_steps, compare or sched.total_steps)
    assert n >= 2
    for key in ("x", "u", "td", "u_tilde", "critic_norm", "actor_norm", "feedforward"):
        va, vb = getattr(a, key)[:n], getattr(b, key)[:n]
        assert _rel(va, vb) <= 1e-6, f"{key}: {_rel(va, vb):.3g}"
    assert np.array_equal(a.inner_iterations[:n], b.inner_iterations[:n])


@pytest.mark.parametrize("name", COVER)
def test_checkpoint_crosses_backends(tmp_path, name):
    """Every shipped preset's options (the pairwise cover): a state saved by one backend continues on the other exactly as on the first."""
    cfg = PRESETS[name]
    if cfg.critic.law == "gradient":  # the literal MLP laws diverge on random data within a few steps
        cfg = cfg.replace(**{"critic.hidden_law": "normalized", "actor.hidden_law": "normalized"})
    if cfg.critic.law == "lspe":  # random data: the shipped rho 0.98 lets w_c pass the bound by step ~40
        cfg = cfg.replace(**WELL)
    plant = AnalyticPlant()
    rng = np.random.default_rng(1)
    data = [tuple(rng.uniform(-1, 1, 4) for _ in range(4)) + (rng.uniform(-2, 2, 2),) for _ in range(40)]
    for save_be, load_be in (("numpy", "numba"), ("numba", "numpy")):
        a = LHLController(cfg, plant, 2, backend=save_be)
        for i, (x, xd, x1, xd1, u) in enumerate(data[:20]):
            if i == 10:
                a.task_switch()
            a.act(x, xd)
            a.learn(x, xd, u, x1, xd1)
        b = LHLController.load(a.save(tmp_path / f"{save_be}.npz"), plant, backend=load_be)
        assert b.backend == load_be and "backend" not in b.config.to_dict()  # the backend is not saved
        for x, xd, x1, xd1, u in data[20:]:
            assert _rel(a.act(x, xd), b.act(x, xd)) <= 1e-8
            da, db = a.learn(x, xd, u, x1, xd1), b.learn(x, xd, u, x1, xd1)
            assert abs(da["td"] - db["td"]) <= 1e-8 * max(abs(da["td"]), 1.0)
        _state_close(a, b, 1e-8)
        # and the other way round: the compiled controller's state, continued on the same backend, is bit-identical
        c = LHLController.load(a.save(tmp_path / "again.npz"), plant, backend=save_be)
        x, xd, x1, xd1, u = data[0]
        assert np.array_equal(a.act(x, xd), c.act(x, xd)) and a.learn(x, xd, u, x1, xd1)["td"] == c.learn(x, xd, u, x1, xd1)["td"]


# ----------------------------------------------------------------------------- primitives and the cache
def _spd(rng, n):
    A = rng.standard_normal((n, n + 2))
    return A @ A.T + 0.1 * np.eye(n)


@functools.cache
def _compiled_primitive(name):
    """Primitive ``name`` called from compiled code (its hand-written form), compiled once per session:
    the sizes below share the argument types, so one compilation serves them all."""
    from numba import njit

    fn = kernel.PRIMITIVES[name]
    return njit(lambda *a: fn(*a))


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 45, 46, 63, 64, 91])  # 64 on: LAPACK's factor
def test_each_compiled_primitive_matches_its_reference(n):
    """core.linalg's primitives (numpy / LAPACK) against their hand-written compiled forms."""
    rng = np.random.default_rng(n)
    A, B, M = rng.standard_normal((n, n + 1)), rng.standard_normal((n, 3)), _spd(rng, n)
    x, b = rng.standard_normal(n + 1), rng.standard_normal(n)
    R = np.ascontiguousarray(np.linalg.cholesky(M).T)  # C order, as the step holds its factor

    def pair(name, make):
        """(reference result, compiled result) of primitive ``name`` on fresh copies of the arguments."""
        out = []
        for f in (kernel.PRIMITIVES[name], _compiled_primitive(name)):
            args = make()
            r = f(*args)
            out.append(np.array(r, float) if r is not None else None)
        return out

    cases = {
        "quad": lambda: (M, b.copy()),
        "matvec": lambda: (A, x.copy(), np.zeros(n)),
        "vecmat": lambda: (b.copy(), A, np.zeros(n + 1)),
        "gemv": lambda: (A, x.copy(), b.copy(), np.zeros(n)),
        "matmul": lambda: (A[:, :n].copy(), B, np.zeros((n, 3))),
        "matmul_tn": lambda: (A[:, :n].copy(), B, np.zeros((n, 3))),
        "rank1": lambda: (A.copy(), 0.98, b.copy(), x.copy()),
        "rank1_sym": lambda: (M.copy(), 0.98, b.copy()),
        "cholesky": lambda: (M, 0.5, np.full((n, n), np.nan)),
        "cho_solve": lambda: (R, b.copy(), np.zeros(n)),
        "chol_update": lambda: (R.copy(), b.copy()),
        "axpy": lambda: (0.75, b.copy(), x[:n].copy()),
        "chol_update_scaled": lambda: (R.copy(), np.sqrt(0.98), b.copy()),
    }
    assert set(cases) == set(kernel.PRIMITIVES)  # every primitive is checked
    for name, make in cases.items():
        ref, comp = pair(name, make)
        if name == "rank1_sym":  # the upper triangle is the result (the compiled form leaves the lower)
            ref, comp = np.triu(ref), np.triu(comp)
        assert _rel(ref, comp) <= 1e-12 * (np.linalg.cond(M) if name in ("cho_solve",) else 1.0), name
    # the symmetric update: rank1's upper triangle to the bit, the strict lower triangle left as it was
    for rho in (0.98, 1.0):
        S = _compiled_primitive("rank1_sym")(M.copy(), rho, b.copy())
        F = _compiled_primitive("rank1")(M.copy(), rho, b.copy(), b.copy())
        assert np.array_equal(np.triu(S), np.triu(F)) and np.array_equal(np.tril(S, -1), np.tril(M, -1))
        assert np.array_equal(linalg.upper_to_symmetric(S), np.triu(F) + np.triu(F, 1).T)
    # the factor's strict lower triangle is zero on both; a pivot that fails is reported as dpotrf does
    chol = _compiled_primitive("cholesky")
    Rn = np.full((n, n), np.nan)
    assert chol(M, 0.0, Rn) == 0 and np.all(np.tril(Rn, -1) == 0.0)
    if n >= 3:
        bad = M.copy()
        bad[2, 2] = -1.0
        assert chol(bad, 0.0, np.zeros((n, n))) == linalg.cholesky(bad, 0.0, np.zeros((n, n))) == 3
    # the rank-one update is the factor of R^T R + x x^T
    Ru = linalg.chol_update(R.copy(), b.copy())
    assert np.allclose(Ru.T @ Ru, M + np.outer(b, b), rtol=1e-11, atol=1e-11 * np.abs(M).max())
    # the scaled update is the factor of s^2 R^T R + x x^T, and the compiled one is the two calls to the bit
    Rs = _compiled_primitive("chol_update_scaled")(R.copy(), 0.9, b.copy())
    assert np.allclose(Rs.T @ Rs, 0.81 * M + np.outer(b, b), rtol=1e-11, atol=1e-11 * np.abs(M).max())
    assert np.all(np.tril(Rs, -1) == 0.0)
    R2 = R.copy()
    R2 *= 0.9
    assert np.array_equal(Rs, _compiled_primitive("chol_update")(R2, b.copy()))
    # axpy rounds the product before the sum, as numpy's y += a * x (no fused multiply-add)
    y = x[:n].copy()
    assert np.array_equal(_compiled_primitive("axpy")(0.1, b, y.copy()), y + 0.1 * b)


def test_the_cache_key_covers_every_source_of_the_compiled_step():
    from lhl_mujoco.backends import numba_step

    mods = set(numba_step._sources())
    assert {fn.__module__ for fn in kernel.KERNELS} <= mods
    assert {"lhl_mujoco.core.linalg", "lhl_mujoco.core.step", "lhl_mujoco.core.laws", "lhl_mujoco.core.networks",
            "lhl_mujoco.backends.numba_step"} <= mods
    assert len(numba_step.source_stamp()) == 64


# ----------------------------------------------------------------------------- the public contract
def test_backend_is_a_run_option_and_the_default_is_compiled():
    from lhl_mujoco.core.config import ControllerConfig
    from lhl_mujoco.runs.spec import RunSpec

    plant = AnalyticPlant()
    with pytest.raises(ValueError, match="run option"):
        get_preset("stable").replace(backend="numba")
    with pytest.raises(ValueError, match="unknown backend"):
        LHLController(get_preset("stable"), plant, backend="cuda")
    with pytest.raises(ValueError, match="unknown backend"):
        RunSpec(label="s", controller="stable", backend="cuda")
    assert RunSpec(label="s", controller="stable").backend == "numba"  # fast by default
    d = get_preset("stable").to_dict()
    assert "backend" not in d
    assert ControllerConfig.from_dict(dict(d, backend="numba")) == get_preset("stable")
    assert LHLController(get_preset("stable"), plant).backend == "numba"
    assert LHLController(get_preset("stable"), plant, backend="numpy").backend == "numpy"
    c = LHLController(get_preset("stable"), n=4, m=2, input_matrix=plant.input_matrix)  # no Plant object
    assert c.backend == "numba" and c.n == 4
    assert backends.attach(c, "numpy") is c and c.backend == "numpy"
    with pytest.warns(DeprecationWarning, match="deprecated"):  # the signature before the plant was passed
        old = LHLController(get_preset("stable"), 4, 2, plant.input_matrix, 5)
    assert old.seed == 5 and old.backend == "numba"
    with pytest.raises(TypeError, match="plant"):
        LHLController(get_preset("stable"))


def test_run_spec_records_the_backend_that_ran():
    from lhl_mujoco.runs.spec import RunSpec, run_spec

    for ctrl, be, ran in (("stable", "numba", "numba"), ("stable", "numpy", "numpy"), ("u0", "numba", "numpy"),
                          ("paper-lifelong", "numba", "numba"), ("lifelong-rbf-qrbf", "numba", "numba")):
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # no fallback warning: there is no fallback
            rec = run_spec(RunSpec(label="s", controller=ctrl, cost_preset="stable", plant="analytic", steps=(20,), backend=be))
        assert rec.meta["backend"] == ran


def test_divergence_and_bad_input_same_errors():
    from lhl_mujoco.errors import ControllerDiverged

    c0, c1 = _pair(get_preset("paper-hybrid"))  # literal laws: diverge fast
    msgs = []
    for c in (c0, c1):
        r = np.random.default_rng(0)
        with pytest.raises(ControllerDiverged) as ei:
            for _ in range(200):
                x, xd, x1, xd1 = (r.uniform(-1, 1, 4) for _ in range(4))
                c.learn(x, xd, c.act(x, xd), x1, xd1)
        msgs.append((ei.value.step, ei.value.what))
        with pytest.raises(ControllerDiverged, match="diverged earlier"):  # a diverged controller is not used again
            c.act(np.array([np.nan, 0, 0, 0]), np.zeros(4))
    assert msgs[0] == msgs[1]


def test_learn_at_another_state_than_act_matches():
    c0, c1 = _pair(get_preset("stable").replace(**WELL))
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
        assert _rel(d0["u_tilde"], d1["u_tilde"]) <= 1e-8
        _state_close(c0, c1, 1e-9)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_bad_shapes_and_types_are_named_and_converted(backend):
    c = LHLController(get_preset("stable"), AnalyticPlant(), backend=backend)
    x = np.zeros(4)
    with pytest.raises(ValueError, match="x_next must have shape"):
        c.learn(x, x, np.zeros(2), np.zeros(3), x)
    with pytest.raises(ValueError, match="u must have shape"):
        c.learn(x, x, np.zeros(3), x, x)
    with pytest.raises(ValueError, match="shape"):
        c.act(np.zeros((2, 2)), x)
    with pytest.raises(ValueError, match="x_d must have shape"):
        c.learn(x, np.zeros((4, 1)), np.zeros(2), x, x)
    assert c.k == 0  # nothing was learned
    # lists, float32, integers and strided views give the float64 result
    d = LHLController(get_preset("stable"), AnalyticPlant(), backend=backend)
    rng = np.random.default_rng(4)
    for _ in range(12):
        x, xd, x1, xd1 = (rng.uniform(-1, 1, 4).astype(np.float32).astype(np.float64) for _ in range(4))
        u = rng.uniform(-3, 3, 2)
        strided = np.repeat(x, 2)[::2]
        assert not strided.flags.c_contiguous
        assert np.array_equal(c.act(x, xd), d.act(strided, list(xd)))
        assert c.learn(x, xd, u, x1, xd1)["td"] == d.learn(list(x), xd.astype(np.float32), u.tolist(), x1, tuple(xd1))["td"]
    assert np.array_equal(c.act(np.zeros(4, int), np.zeros(4, int)), d.act(np.zeros(4), np.zeros(4)))
    _state_close(c, d, 0.0)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_noise_drawn_in_blocks_is_the_per_step_stream(tmp_path, backend):
    """The probing noise is drawn NOISE_BLOCK steps ahead: the actions, and the RNG state a checkpoint
    records, are those of one draw per step, across block boundaries; a refused act() uses no draw."""
    c = LHLController(get_preset("stable"), AnalyticPlant(), backend=backend)
    rng = np.random.default_rng([0, 1])  # the controller's noise stream (seed 0)
    x, xd = np.array([0.1, -0.2, 0.3, 0.0]), np.zeros(4)
    base = c.policy(x, xd)[0]
    for k in range(NOISE_BLOCK + 44):
        if k in (5, NOISE_BLOCK):
            with pytest.raises(ValueError, match="NaN"):
                c.act(np.array([np.nan, 0, 0, 0]), xd)
        assert np.allclose(c.act(x, xd), base + c.config.noise_std * rng.standard_normal(2), rtol=0, atol=1e-14), k
        if k in (3, NOISE_BLOCK - 1, NOISE_BLOCK):
            assert c.state_dict()["noise_rng"] == __import__("json").dumps(rng.bit_generator.state), k
    c2 = LHLController.load(c.save(tmp_path / "c.npz"), AnalyticPlant(), backend=backend)
    for k in range(NOISE_BLOCK):
        assert np.array_equal(c.act(x, xd), c2.act(x, xd)), k


@pytest.mark.parametrize("name", ["stable", "paper-lifelong"])
def test_deepcopy_of_a_compiled_controller_continues_identically(name):
    """copy.deepcopy forks a compiled controller mid-run (after a task switch, inside a noise
    block): the copy binds its own state and both continue bit for bit."""
    cfg = get_preset(name)
    if name == "paper-lifelong":
        cfg = cfg.replace(**{"critic.hidden_law": "normalized", "actor.hidden_law": "normalized"})
    a = LHLController(cfg, AnalyticPlant(), 3)
    rng = np.random.default_rng(9)
    data = [tuple(rng.uniform(-1, 1, 4) for _ in range(4)) + (rng.uniform(-2, 2, 2),) for _ in range(40)]
    for k, (x, xd, x1, xd1, u) in enumerate(data[:20]):
        if k == 10:
            a.task_switch()
        a.act(x, xd)
        a.learn(x, xd, u, x1, xd1)
    b = copy.deepcopy(a)
    assert b.backend == "numba" and b.w_c is not a.w_c
    for x, xd, x1, xd1, u in data[20:]:
        assert np.array_equal(a.act(x, xd), b.act(x, xd))
        assert a.learn(x, xd, u, x1, xd1)["td"] == b.learn(x, xd, u, x1, xd1)["td"]
    _state_close(a, b, 0.0)
    assert a.w_c is a.state.w_c and b.w_c is b.state.w_c


def _traces(ctrl, steps=45, seed=5):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        x, xd, x1, xd1 = (rng.uniform(-1, 1, 4) for _ in range(4))
        u = ctrl.act(x, xd)
        d = ctrl.learn(x, xd, u, x1, xd1)
        out.append((d["replay_rank"], d["replay_sigma_min"], d["td"]))
    return np.array(out)


@pytest.mark.parametrize("preset", ["stable", "paper-hybrid"], ids=["lspe", "gradient"])
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_rank_check_every_n_steps_holds_in_between(preset, backend):
    """critic.rank_every = N: the traced rank / sigma_min are the per-step check's values at the
    steps k % N == 0 and hold them in between; N = 1 is the per-step check."""
    ov = WELL if preset == "stable" else {"critic.hidden_law": "normalized", "actor.hidden_law": "normalized"}
    c1, cN = (LHLController(get_preset(preset).replace(**dict(ov, **{"critic.rank_every": N})), AnalyticPlant(), 3,
                            backend=backend) for N in (1, 7))
    t1, tN = _traces(c1), _traces(cN)
    assert np.array_equal(t1[:, 2], tN[:, 2])  # the check is a diagnostic: learning is unchanged
    assert np.array_equal(tN[:, :2], t1[(np.arange(len(t1)) // 7) * 7, :2])


def test_full_rank_gate_checks_every_step():
    gate = {"critic.hidden_law": "normalized", "actor.hidden_law": "normalized", "critic.replay_gate": "full-rank"}
    for be in ("numpy", "numba"):
        a, b = (LHLController(get_preset("paper-hybrid").replace(**dict(gate, **{"critic.rank_every": N})), AnalyticPlant(), 3,
                              backend=be) for N in (1, 100))
        assert a.rank_every == b.rank_every == 1
        assert np.array_equal(_traces(a), _traces(b))


# ----------------------------------------------------------------------------- the LSPE preconditioner (D32)
def test_the_factor_follows_the_sums_between_exact_refreshes():
    """R^T R = S_phiphi + delta rscale I at every sample (identity ridge, no consolidation): the sums
    by rank-one updates, the ridge inside decaying by rho; a refactorisation (at sqrt(tau) times the
    exact ridge) as soon as it falls below 1/sqrt(tau) of the exact delta n_eff I.  With
    lspe_tolerance = 1 every sample is exact (the law before issue 18)."""
    from lhl_mujoco.core.controller import factor_tolerance

    assert factor_tolerance(0.98, 45) == 1.21 and factor_tolerance(0.98, 435) == pytest.approx(0.98 ** -21.75)
    assert factor_tolerance(0.0, 45) == 1.0 and factor_tolerance(0.98, 45, 4.0) == 4.0
    cfg = get_preset("stable").replace(**WELL)
    for tol, be in ((0.0, "numpy"), (0.0, "numba"), (1.0, "numba"), (4.0, "numpy")):
        c = LHLController(cfg.replace(**{"critic.lspe_tolerance": tol}), AnalyticPlant(), backend=be)
        root = np.sqrt(c.tolerance)
        rng = np.random.default_rng(2)
        delta, rho = cfg.critic.lspe_delta, c.sums.rho
        refreshes, prev = 0, 0.0
        for _ in range(150):
            x, xd, x1, xd1 = (rng.uniform(-0.5, 0.5, 4) for _ in range(4))
            c.act(x, xd)
            c.learn(x, xd, rng.uniform(-2, 2, 2), x1, xd1)
            S = c.sums
            refreshed = not S.n_eff <= root * rho * prev
            refreshes += refreshed
            expect = root * S.n_eff if refreshed else rho * prev
            assert S.rscale == pytest.approx(expect, rel=1e-12)
            assert S.n_eff / root <= S.rscale * (1 + 1e-12) and S.rscale <= root * S.n_eff * (1 + 1e-12)  # within sqrt(tau)
            assert np.allclose(S.chol.T @ S.chol, S.S_phiphi() + delta * S.rscale * np.eye(len(S.SfL)), rtol=1e-9, atol=1e-12)
            prev = S.rscale
        if tol == 1.0:
            assert refreshes == 150
        elif tol == 0.0:  # rho 0.995: ~38 samples per refactorisation once n_eff has settled, every sample at first
            assert 5 < refreshes < 60


def test_the_fixed_point_does_not_depend_on_the_refresh():
    """LSPE iterated on fixed sums converges to the LSTD solution whatever the preconditioner."""
    from lhl_mujoco.core import laws

    rng = np.random.default_rng(6)
    p = 6
    Phi, Phi1, L = rng.normal(size=(200, p)), 0.3 * rng.normal(size=(200, p)), rng.normal(size=200) ** 2
    dphi = 0.9 * Phi1 - Phi
    S_ff, S_fd, S_fL = Phi.T @ Phi, Phi.T @ dphi, Phi.T @ L
    lstd = -np.linalg.solve(S_fd, S_fL)
    for M in (S_ff, S_ff + 10 * np.eye(p), 0.3 * S_ff + np.diag(np.diag(S_ff))):
        R = np.linalg.cholesky(M).T
        w = np.zeros(p)
        for _ in range(400):
            w, _ = laws.lspe_step(w, R, S_fL, S_fd, 1.0)
        assert np.allclose(w, lstd, atol=1e-7)


def test_core_imports_no_numba_and_the_backend_no_private_attribute():
    """No backend reads or writes a private attribute of the controller or its state, and core
    imports no numba (the reference runs without it; the one lazy import is of lhl_mujoco.backends)."""
    import ast
    from pathlib import Path

    import lhl_mujoco

    pkg = Path(lhl_mujoco.__file__).parent
    for path in (pkg / "backends").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                base = node.value
                owner = base.attr if isinstance(base, ast.Attribute) else getattr(base, "id", "")
                assert owner not in ("ctrl", "controller", "st", "state", "bag"), f"{path.name}:{node.lineno} uses {owner}.{node.attr}"
    for path in (pkg / "core").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                assert not any(n.split(".")[0] == "numba" for n in names), f"core/{path.name} imports numba"


def test_a_changed_kernel_changes_the_cache_key(monkeypatch):
    import inspect as _inspect

    from lhl_mujoco.backends import numba_step

    before = numba_step.source_stamp()
    real = _inspect.getsource

    def edited(obj):
        src = real(obj)
        return src + "\n# edited\n" if getattr(obj, "__name__", "") == "lhl_mujoco.core.laws" else src

    numba_step.source_stamp.cache_clear()
    monkeypatch.setattr(numba_step.inspect, "getsource", edited)
    try:
        assert numba_step.source_stamp() != before
    finally:
        monkeypatch.undo()
        numba_step.source_stamp.cache_clear()
    assert numba_step.source_stamp() == before


def test_a_long_schedule_on_both_backends_is_the_same_study():
    """Two tasks of the stable preset on the analytic arm: task RMS of the two backends agree to 1e-6."""
    sched = ReferenceSchedule((Task(paper_reference(1.0), 1100), Task(paper_reference(2.0), 300)))
    rms = []
    for be in ("numpy", "numba"):
        p = AnalyticPlant()
        rec = rollout(p, LHLController(get_preset("stable"), p, 0, backend=be), sched)
        e = rec.x[:-1] - rec.xd[:-1]
        rms.append([float(np.sqrt(np.mean(np.sum(e[rec.task == t] ** 2, 1)))) for t in (0, 1)])
    assert _rel(rms[0], rms[1]) <= 1e-6


def test_the_step_context_declares_exactly_the_fields_the_kernels_read():
    """core.step.FIELDS (the structref's fields) against every ``c.<name>`` the kernels use, and the
    controller builds a context with all of them."""
    import ast
    import inspect

    from lhl_mujoco.core import step

    used = {node.attr for node in ast.walk(ast.parse(inspect.getsource(step)))
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "c"}
    assert used <= set(step.FIELDS), sorted(used - set(step.FIELDS))
    unused = set(step.FIELDS) - used
    assert unused <= {"g"}, sorted(unused)  # g: the scratch the plant's or the paper arm's g(x) lands in
    for name in ("stable", "paper-lifelong", "lifelong-rbf-qrbf", "stable-pi"):
        bag = LHLController(PRESETS[name], AnalyticPlant(), backend="numpy")._context()
        assert set(vars(bag)) == set(step.FIELDS)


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
def test_scenario_backend_key_and_cli_option(tmp_path, no_figures):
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


def test_metrics_and_report_name_the_backend_that_ran():
    """metrics.json's options, each run's entry and the report's reproduce line carry the backend
    that ran the learning controllers (the context rows are plain numpy)."""
    from lhl_mujoco.analysis.report import build_metrics, build_report
    from lhl_mujoco.runs.studies import run_study

    res = run_study("hybrid", ["stable"], [0], 1, progress=False, plant="analytic", steps=(20,), L_values=(0,), backend="numba")
    m = build_metrics(res, command="lhl-mujoco reproduce hybrid --preset stable --backend numpy --out o")
    assert m["options"]["backend"] == "numba"
    assert "--backend numba" in m["command"] and "--backend numpy" not in m["command"]
    by = {r["label"]: r["backend"] for r in m["runs"]}
    assert by["stable L=0"] == "numba" and {b for lab, b in by.items() if lab != "stable L=0"} == {"numpy"}
    text = build_report(res, m, [], None)
    assert "--backend numba" in text and "controller step `numba`" in text
