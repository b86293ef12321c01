"""Figures of a 6-joint arm stay readable: the states figure takes three columns, task names that do
not fit a narrow panel are shortened, and no two labels or panel titles overlap."""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.analysis import figures as F
from lhl_mujoco.analysis import metrics as M
from lhl_mujoco.analysis.figures.timeseries import fit_labels, state_columns
from lhl_mujoco.runs.record import Record


def synth6(label="stable", seed=0, steps=(300, 300, 400), nq=6):
    rng = np.random.default_rng(seed)
    K = sum(steps)
    t = np.arange(K + 1) * 0.01
    xd = np.concatenate([np.sin(t[:, None] + np.arange(nq)), np.cos(t[:, None] + np.arange(nq))], axis=1)
    x = xd + 0.05 * rng.standard_normal((K + 1, 2 * nq))
    u = rng.standard_normal((K, nq))
    task = np.repeat(np.arange(len(steps)), steps)
    cost = M.utility(x[:K] - xd[:K], u, np.eye(2 * nq), np.eye(nq))
    r = Record(label, seed, 0.01, x, xd, u, cost, task, u_tilde=0.1 * rng.standard_normal((K, nq)),
               feedforward=np.ones((K, nq)), td=rng.standard_normal(K))
    r.meta["task_names"] = ["task 1 (A, the first point)", "task 2 (B, the second point)", "task 3 (A again, the return)"]
    return r.validate()


@pytest.fixture
def figs(monkeypatch):
    out = []
    save = F.style.save

    def keep(fig, path):
        out.append(fig)
        return save(fig, path)

    monkeypatch.setattr(F.timeseries, "save", keep)
    return out


def _boxes(fig, texts):
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    return [t.get_window_extent(r) for t in texts if t.get_text()]


def _overlaps(boxes):
    return [(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:] if a.overlaps(b)]


def test_state_columns_keep_angles_above_velocities():
    assert [state_columns(n) for n in (1, 2, 3, 4, 6, 7, 9)] == [1, 2, 3, 2, 3, 7, 3]


def test_fit_labels_shortens_what_does_not_fit():
    assert fit_labels(["task 1 (A)", "task 2 (B)"], [500, 500], 8.5) == ["task 1 (A)", "task 2 (B)"]
    assert fit_labels(["task 1 (A again, long)"], [40], 8.5) == ["task 1"]
    assert fit_labels(["task 1 (A)"], [10], 8.5) == ["1"]


@pytest.mark.parametrize("plot", [F.plot_states, F.plot_u_tilde])
def test_six_joint_figures_have_no_overlapping_labels(figs, tmp_path, plot):
    recs = [synth6("stable", 0), synth6("u0", 0)]
    recs[1].meta["controller"] = "u0"
    plot(recs, tmp_path / "f.png")
    fig = figs[-1]
    tasks = [a for ax in fig.axes for a in ax.texts if a.get_gid() == "task-label"]
    assert tasks and not _overlaps(_boxes(fig, tasks))
    ylabels = _boxes(fig, [ax.yaxis.label for ax in fig.axes])
    titles = _boxes(fig, [ax.title for ax in fig.axes])
    assert not _overlaps(ylabels) and not _overlaps(titles)
    if plot is F.plot_states:
        assert len(fig.axes) == 12 and len({round(ax.get_position().x0, 3) for ax in fig.axes}) == 3
