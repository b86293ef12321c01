"""Every figure writes a 1200 x 700 PNG from small synthetic records; make_all skips empty traces."""
from __future__ import annotations

import matplotlib
import matplotlib.image
import numpy as np
import pytest

from lhl_mujoco.analysis import figures as F
from lhl_mujoco.analysis import metrics as M
from lhl_mujoco.runs.record import Record

PNG = b"\x89PNG\r\n\x1a\n"


def synth(label="lhl", seed=0, steps=(100, 100, 150), diverged_at=None, traces=True):
    rng = np.random.default_rng(seed)
    K = sum(steps)
    t = np.arange(K + 1) * 0.01
    xd = np.stack([np.sin(t), np.cos(t), np.cos(t), -np.sin(t)], axis=1)
    x = xd + 0.2 * np.exp(-t)[:, None] * rng.standard_normal((K + 1, 4))
    u = rng.standard_normal((K, 2))
    task = np.repeat(np.arange(len(steps)), steps)
    cost = M.utility(x[:K] - xd[:K], u, np.eye(4), np.eye(2))
    kw = {}
    if traces:
        k = np.arange(K)
        kw = dict(
            td=np.exp(-k / 50) * rng.standard_normal(K),
            u_tilde=0.1 * rng.standard_normal((K, 2)),
            critic_norm=np.log1p(k),
            actor_norm=np.sqrt(k),
            replay_rank=np.minimum(k, 10).astype(float),
            replay_sigma_min=np.exp(-k / 100) + 1e-3,
            feedforward=0.5 * np.ones((K, 2)),
            inner_iterations=np.full(K, 3.0),
        )
    r = Record(label, seed, 0.01, x, xd, u, cost, task, diverged_at=diverged_at, **kw)
    if diverged_at is not None:
        for name in ("x", "xd"):
            getattr(r, name)[diverged_at + 1 :] = np.nan
        for name in ("u", "cost", *kw):
            a = getattr(r, name)
            a[diverged_at:] = np.nan
    return r.validate()


@pytest.fixture(scope="module")
def records():
    return [synth("lhl", 0), synth("lhl", 1), synth("no-lhl", 0), synth("no-lhl", 1, diverged_at=250)]


def check_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 5000
    assert matplotlib.image.imread(path).shape[:2] == (700, 1200)


@pytest.mark.parametrize(
    "fn",
    [
        F.plot_states,
        F.plot_errors,
        F.plot_controls,
        F.plot_td,
        F.plot_cumulative_cost,
        F.plot_u_tilde,
        F.plot_weight_norms,
        F.plot_replay_rank,
        F.plot_feedforward,
    ],
)
def test_each_figure_writes_png(fn, records, tmp_path):
    out = fn(records, tmp_path / "sub" / f"{fn.__name__}.png")
    assert out == tmp_path / "sub" / f"{fn.__name__}.png"
    check_png(out)
    check_png(fn(records[0], tmp_path / "single.png"))  # a lone Record works too


def test_seed_bars_from_summary_and_records(records, tmp_path):
    summary = M.seed_summary(records)
    check_png(F.plot_seed_bars(summary, tmp_path / "bars.png"))
    check_png(F.plot_seed_bars({"lhl": records[:2], "no-lhl": records[2:]}, tmp_path / "bars2.png"))


def test_make_all_skips_empty_traces(tmp_path):
    a = synth("a", 0, traces=False)
    a.td = np.full(a.n_steps, np.nan)  # recorded but all NaN
    b = synth("b", 0, traces=False)
    paths = F.make_all([a, b], tmp_path, prefix="run_")
    names = sorted(p.name for p in paths)
    assert names == ["run_controls.png", "run_cumulative_cost.png", "run_errors.png", "run_states.png"]
    for p in paths:
        check_png(p)


def test_make_all_full(records, tmp_path):
    names = {p.name for p in F.make_all(records, tmp_path)}
    assert names == {
        "states.png", "errors.png", "controls.png", "td.png", "cumulative_cost.png", "u_tilde.png",
        "weight_norms.png", "replay_rank.png", "feedforward.png", "seed_bars.png",
    }


def test_no_global_matplotlib_state_leaks(records, tmp_path):
    before = dict(matplotlib.rcParams)
    backend = matplotlib.get_backend()
    F.plot_errors(records, tmp_path / "e.png")
    assert matplotlib.get_backend() == backend
    assert dict(matplotlib.rcParams) == before


def test_decimate_keeps_extremes():
    t = np.arange(10001) * 0.01
    y = np.sin(t)
    y[1234] = 50.0
    y[7777] = -50.0
    td, yd = F._decimate(t, y, max_points=1000)
    assert len(td) <= 1100 and np.all(np.diff(td) > 0)
    assert yd.max() == 50.0 and yd.min() == -50.0
    tt, yy = F._decimate(t[:10], y[:10])
    assert len(tt) == 10
