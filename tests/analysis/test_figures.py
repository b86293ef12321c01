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


@pytest.mark.slow
def test_seed_bars_from_summary_and_records(records, tmp_path):
    summary = M.seed_summary(records)
    check_png(F.plot_seed_bars(summary, tmp_path / "bars.png"))
    check_png(F.plot_seed_bars({"lhl": records[:2], "no-lhl": records[2:]}, tmp_path / "bars2.png"))


@pytest.mark.slow
def test_make_all_skips_empty_traces(tmp_path):
    a = synth("a", 0, traces=False)
    a.td = np.full(a.n_steps, np.nan)  # recorded but all NaN
    b = synth("b", 0, traces=False)
    paths = F.make_all([a, b], tmp_path, prefix="run_")
    names = sorted(p.name for p in paths)
    assert names == ["run_controls.png", "run_cumulative_cost.png", "run_errors.png", "run_states.png"]
    for p in paths:
        check_png(p)


@pytest.fixture(scope="module")
def every_figure(records, tmp_path_factory):
    """make_all of the synthetic records, drawn once for the tests that read it."""
    out = tmp_path_factory.mktemp("every-figure")
    return out, F.make_all(records, out, prefix="x_")


@pytest.mark.slow
def test_make_all_full(every_figure):
    out, paths = every_figure
    assert {p.name for p in paths} == {
        f"x_{name}.png" for name in ("states", "errors", "controls", "td", "cumulative_cost", "u_tilde", "weight_norms",
                                     "replay_rank", "feedforward", "seed_bars")}
    assert all(p.parent == out for p in paths)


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
    td, yd = F.style.decimate(t, y, max_points=1000)
    assert len(td) <= 1100 and np.all(np.diff(td) > 0)
    assert yd.max() == 50.0 and yd.min() == -50.0
    tt, yy = F.style.decimate(t[:10], y[:10])
    assert len(tt) == 10


# ---------------------------------------------------------------------------- what a reader sees
from lhl_mujoco.core.presets import get_preset  # noqa: E402
from lhl_mujoco.plants.dynamics import gravity_torque  # noqa: E402


@pytest.fixture
def figs(monkeypatch):
    """The Figure objects the plot functions save, in order."""
    out = []
    save = F.style.save

    def keep(fig, path):
        out.append(fig)
        return save(fig, path)

    for mod in (F.timeseries, F.seeds, F.continual):
        monkeypatch.setattr(mod, "save", keep)
    return out


def context(kind="computed-torque", seed=0, spike=None):
    r = synth(f"{kind} [lhl]", seed, traces=False)
    r.meta["controller"] = kind
    if spike is not None:
        r.u[150, 0] = spike
    return r


def legend_texts(fig):
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def gid_artists(fig, prefix):
    return [a for ax in fig.axes for a in ax.get_children() if (a.get_gid() or "").startswith(prefix)]


def main_axes(fig, T):
    return [ax for ax in fig.axes if ax.get_xlim()[1] == pytest.approx(T)]


def test_legend_lists_only_what_is_drawn(figs, tmp_path):
    lhl, ctx = synth("lhl", 0), context("u0")
    F.plot_td([lhl, ctx], tmp_path / "td.png")  # u0 has no TD error
    texts = legend_texts(figs[-1])
    assert "lhl" in texts and not any(t.startswith("u0") for t in texts)
    F.plot_controls([lhl, ctx], tmp_path / "u.png")
    texts = legend_texts(figs[-1])
    assert "lhl" in texts and "u0 [lhl]" in texts
    assert not any("off-scale" in t for t in texts)  # nothing was clipped
    nan = synth("nan", 0)
    nan.feedforward[:] = np.nan
    F.plot_feedforward([lhl, nan], tmp_path / "ff.png", gravity=False)
    assert not any(t.startswith("nan") for t in legend_texts(figs[-1]))


def test_legends_stay_off_the_data(records, figs, tmp_path):
    F.plot_states(records, tmp_path / "s.png")
    F.plot_seed_bars(records, tmp_path / "b.png")
    for fig in figs:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        assert fig.legends and not any(ax.get_legend() for ax in fig.axes)
        for leg in fig.legends:
            box = leg.get_window_extent(renderer)
            for ax in fig.axes:
                assert not box.overlaps(ax.get_window_extent(renderer)), "a legend covers an axes"


def test_diverged_run_gets_a_marked_zoom_panel(figs, tmp_path):
    ok, bad = synth("lhl", 0), synth("no-lhl", 1, diverged_at=20)
    T = ok.n_steps * ok.dt
    F.plot_errors([ok, bad], tmp_path / "e.png")
    fig = figs[-1]
    mains = main_axes(fig, T)
    zooms = [ax for ax in fig.axes if ax not in mains]
    assert len(mains) == 2 and len(zooms) == 2  # one zoom per panel
    for z in zooms:
        assert 20 * bad.dt < z.get_xlim()[1] < 0.2 * T
        assert any(a.get_gid() == "divergence:no-lhl" for a in z.get_children())
    assert any("diverged at step 20" in t for t in legend_texts(fig))
    for ax in mains:  # the whole schedule, every task label inside it
        assert ax.get_xlim() == pytest.approx((0.0, T))
    labels = gid_artists(fig, "task-label")
    assert len(labels) == 3 and all(0 < lab.get_position()[0] < T for lab in labels)
    F.plot_errors([ok, synth("lhl", 1)], tmp_path / "e2.png")  # nobody diverged: no zoom
    assert len(figs[-1].axes) == 2


def test_when_every_run_diverged_early_only_the_zoom_is_drawn(figs, tmp_path):
    """No empty frames: with nothing left to draw after the first moments, the figure is the zoom."""
    a, b = synth("lhl", 0, diverged_at=18), synth("no-lhl", 1, diverged_at=25)
    T = a.n_steps * a.dt
    F.plot_errors([a, b], tmp_path / "e.png")
    fig = figs[-1]
    assert len(fig.axes) == 2  # one axes per panel, no zoom beside an empty main panel
    for ax in fig.axes:
        lo, hi = ax.get_xlim()
        assert lo == 0.0 and 25 * a.dt < hi < 0.2 * T
        assert "all diverged by" in ax.get_title() and "shown" in ax.get_title()
    labels = gid_artists(fig, "task-label")
    assert all(lab.get_position()[0] < fig.axes[0].get_xlim()[1] for lab in labels)


def test_late_divergence_is_marked_without_zoom(figs, tmp_path):
    ok, bad = synth("lhl", 0), synth("no-lhl", 1, diverged_at=250)
    F.plot_controls([ok, bad], tmp_path / "u.png")
    fig = figs[-1]
    assert len(fig.axes) == 2
    assert all(any(a.get_gid() == "divergence:no-lhl" for a in ax.get_children()) for ax in fig.axes)


def test_learners_set_the_scale_and_spikes_are_marked(figs, tmp_path):
    lhl, ct = synth("lhl", 0), context("computed-torque", spike=400.0)
    F.plot_controls([lhl, ct], tmp_path / "u.png")
    fig = figs[-1]
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert hi < 50 and lo <= np.nanmin(lhl.u[:, 0]) and hi >= np.nanmax(lhl.u[:, 0])
    values = [a.get_text() for a in gid_artists(fig, "peak-value")]
    assert any(v.startswith("400") for v in values)
    assert any("off-scale" in t for t in legend_texts(fig))


def test_feedforward_has_the_true_gravity_line(figs, tmp_path):
    r = synth("lhl", 0)
    F.plot_feedforward(r, tmp_path / "ff.png", gravity=True)
    fig = figs[-1]
    lines = gid_artists(fig, "gravity")
    lines = [ln for ln in lines if isinstance(ln, matplotlib.lines.Line2D)]
    assert len(lines) == 2  # one per joint
    want = gravity_torque(r.xd[:, :2])
    for j, ln in enumerate(lines):
        t, y = ln.get_data()
        assert np.allclose(y, np.interp(t, r.time, want[:, j]))
        lo, hi = fig.axes[j].get_ylim()
        assert lo <= y.min() and y.max() <= hi  # in view
    assert any("gravity" in t for t in legend_texts(fig))
    for gravity, meta, n in ((False, {"plant": "mujoco"}, 0), (None, {"plant": "mujoco"}, 2), (None, {}, 0),
                             (None, {"plant": "mujoco", "model_path": "my_arm.xml"}, 0)):
        r.meta = dict(meta)
        F.plot_feedforward(r, tmp_path / "ff.png", gravity=gravity)
        assert len([a for a in gid_artists(figs[-1], "gravity") if isinstance(a, matplotlib.lines.Line2D)]) == n


def test_u_tilde_shows_the_clip_band(figs, tmp_path):
    r = synth("lhl", 0)
    cfg = get_preset("stable").replace(**{"actor.error_clip": 0.2, "actor.error_clip_mode": "elementwise"})
    F.plot_u_tilde(r, tmp_path / "ut.png", configs={"lhl": cfg})
    fig = figs[-1]
    assert len(fig.axes) == 2
    for ax in fig.axes:
        bands = [a for a in ax.get_children() if a.get_gid() == "clip-band"]
        assert len(bands) == 1
        ys = bands[0].get_path().vertices[:, 1]
        assert bands[0].get_transform().transform((0, ys.min()))[1] == pytest.approx(ax.transData.transform((0, -0.2))[1])
        assert bands[0].get_transform().transform((0, ys.max()))[1] == pytest.approx(ax.transData.transform((0, 0.2))[1])
        assert "\\tilde u" in ax.get_ylabel() and "N m" in ax.get_ylabel()
    F.plot_u_tilde(r, tmp_path / "ut.png", configs={"lhl": cfg.replace(**{"actor.error_clip_mode": "norm"}).to_dict()})
    fig = figs[-1]
    assert len(fig.axes) == 3 and "\\|\\tilde u\\|" in fig.axes[0].get_ylabel()
    assert [a.get_gid() for a in fig.axes[0].get_children()].count("clip-band") == 1
    assert "clip-band" not in [a.get_gid() for a in fig.axes[1].get_children()]
    F.plot_u_tilde(r, tmp_path / "ut.png")  # no configuration: no band
    assert not gid_artists(figs[-1], "clip-band")


def test_replay_diagnostics_are_readable(figs, tmp_path):
    r = synth("lhl", 0)
    r.replay_sigma_min[:200] = 0.0  # rank below p at first
    r.inner_iterations = np.where(np.arange(r.n_steps) % 2, 11.0, 1.0)  # the old 'solid block'
    F.plot_replay_rank(r, tmp_path / "rr.png", configs={"lhl": get_preset("stable")})
    fig = figs[-1]
    rank_ax, sig_ax, it_ax = fig.axes
    rank_line = next(a for a in rank_ax.get_lines() if a.get_gid() == "data:lhl")
    assert rank_line.get_drawstyle() == "steps-post"
    p = next(a for a in rank_ax.get_lines() if a.get_gid() == "feature-dim")
    assert p.get_ydata()[0] == 45
    assert sig_ax.get_yscale() == "log" and gid_artists(fig, "sigma-zero-band")
    lo, hi = sig_ax.get_ylim()
    pos = r.replay_sigma_min[200:]
    assert lo < pos.min() and pos.max() < hi and hi / lo < 1e8  # the meaningful range, not 1e-300
    y = next(a for a in it_ax.get_lines() if a.get_gid() == "data:lhl").get_ydata()
    assert np.nanstd(y[100:]) < 0.5 and np.nanmean(y[100:]) == pytest.approx(6.0, abs=0.1)


@pytest.mark.slow
def test_every_figure_is_also_written_as_svg(every_figure, records, tmp_path):
    out, paths = every_figure
    for p in paths:
        assert p.suffix == ".png"
        svg = p.with_suffix(".svg").read_text()
        assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    assert not list(out.glob(".*"))  # no temporary files left (atomic writes)
    F.plot_errors(records, tmp_path / "x_errors.png")
    assert (tmp_path / "x_errors.svg").read_bytes() == (out / "x_errors.svg").read_bytes()  # reproducible bytes


def test_seed_bars_leave_out_all_diverged_controllers(figs, tmp_path):
    recs = [synth("lhl", 0), synth("lhl", 1), synth("dead", 0, diverged_at=5), synth("dead", 1, diverged_at=5)]
    F.plot_seed_bars(recs, tmp_path / "b.png")
    fig = figs[-1]
    texts = legend_texts(fig)
    assert any(t.startswith("lhl") for t in texts) and not any(t.startswith("dead") for t in texts)
    assert "dead" in fig.legends[0].get_title().get_text()


def test_same_label_and_seed_twice_is_drawn(figs, tmp_path):
    # Records compare by value; the figure code must tell two equal-keyed runs apart by identity
    a, b = synth("lhl", 0), synth("lhl", 0, diverged_at=20)
    F.plot_errors([a, b], tmp_path / "e.png")
    assert any("1 of 2 diverged at step 20" in t for t in legend_texts(figs[-1]))


# ---------------------------------------------------------------------------- the probe figures
from lhl_mujoco.runs.record import Probes  # noqa: E402


def probed(label="lhl", seed=0, steps=(100, 100, 150), diverged_at=None, context=False):
    """A synthetic record with probes: task 1's error rises while task 2 is learned."""
    r = synth(label, seed, steps, diverged_at=diverged_at)
    K = sum(steps)
    ck = np.arange(0, K + 1, 25)
    rng = np.random.default_rng(seed)
    rms = np.stack([0.3 - 0.1 * np.tanh(ck / 100) + 0.1 * (ck > 100) * (ck < 200),
                    0.2 - 0.05 * np.tanh(np.maximum(ck - 100, 0) / 50)], axis=1) + 0.01 * rng.random((ck.size, 2))
    if context:
        rms[:] = [0.36, 0.18]
        r.meta["controller"] = "u0"
    if diverged_at is not None:
        keep = ck <= diverged_at
        ck, rms = ck[keep], rms[keep]
        rms[-1, 0] = np.nan  # that probe diverged too
    s = np.linspace(-0.25, 1.25, 13)
    pts = np.array([[0.3, -0.3], [1.6, 1.2]])
    q = pts[0] + s[:, None] * (pts[1] - pts[0])
    G = gravity_torque(q)
    ends = np.array([100, 200, K])
    ends = ends[ends <= (diverged_at if diverged_at is not None else K)]
    ff = np.stack([G * (0.5 + 0.2 * i) + 0.5 * rng.standard_normal(G.shape) for i in range(ends.size)])
    r.probes = Probes(steps=ck, tasks=[0, 1], names=["task 1 (A)", "task 2 (B)"], same_as=[0, 1, 0], window=[30, 60],
                      rms=rms, ff_steps=ends, ff_s=s, ff_q=q, ff_points=pts, ff=ff, gravity=G)
    r.meta["task_names"] = ["task 1 (A)", "task 2 (B)", "task 3 (A again)"]
    return r.validate()


@pytest.fixture(scope="module")
def probe_records():
    return ([probed("lhl", s) for s in range(3)] + [probed("no-lhl", s) for s in range(2)]
            + [probed("no-lhl", 2, diverged_at=180), probed("u0 [lhl]", 0, context=True)])


@pytest.mark.parametrize("fn", [F.plot_forgetting, F.plot_workspace_feedforward])
@pytest.mark.parametrize("band", ["sd", "iqr"])
def test_probe_figures_write_png_and_svg(fn, band, probe_records, tmp_path):
    out = fn(probe_records, tmp_path / f"{fn.__name__}.png", band=band)
    check_png(out)
    assert out.with_suffix(".svg").is_file()
    check_png(fn(probe_records[0], tmp_path / "one.png"))  # a lone record: no band


def test_forgetting_figure_reads_as_described(probe_records, figs, tmp_path):
    F.plot_forgetting(probe_records, tmp_path / "f.png")
    fig = figs[-1]
    texts = legend_texts(fig)
    assert "lhl (n = 3 seeds)" in texts
    assert any(t.startswith("no-lhl (n = 3 seeds)") and "1 probes diverged" in t for t in texts)
    assert "u0 [lhl] (n = 1 seed)" in texts
    assert any("band" in t and "sd" in t for t in texts)
    axes = [a for a in fig.axes if a.get_title()]
    assert len(axes) == 2  # one panel per distinct task
    assert "task 1 (A) = task 3" in axes[0].get_title() and "task 2 (B)" in axes[1].get_title()
    assert len(gid_artists(fig, "band:")) == 4  # lhl and no-lhl in each panel; the context has none
    assert len(gid_artists(fig, "trained-on-this-task")) == 3  # tasks 1 and 3 on top, task 2 below
    legend_off_the_data(fig)


def test_forgetting_figure_names_identical_rows_together(probe_records, figs, tmp_path):
    """A row whose probes equal another's on every seed (no-LHL and hybrid-only under D34) is drawn
    once, its legend naming both; a row that differs keeps its own line."""
    import copy

    twins = [copy.deepcopy(r) for r in probe_records if r.label == "lhl"]
    for r in twins:
        r.label = "twin"
    F.plot_forgetting(probe_records + twins, tmp_path / "f.png")
    texts = legend_texts(figs[-1])
    assert "lhl = twin (n = 3 seeds)" in texts and not any(t.startswith("twin") for t in texts)
    assert any(t.startswith("no-lhl (n = 3 seeds)") for t in texts)


def test_workspace_feedforward_figure_reads_as_described(probe_records, figs, tmp_path):
    F.plot_workspace_feedforward(probe_records, tmp_path / "w.png")
    fig = figs[-1]
    texts = legend_texts(fig)
    assert [t for t in texts if t.startswith("end of")] == ["end of task 1 (A) (step 100)", "end of task 2 (B) (step 200)",
                                                            "end of task 3 (A again) (step 350)"]
    assert any("gravity" in t for t in texts)
    titles = [a.get_title() for a in fig.axes]
    assert titles == ["lhl (n = 3 seeds): joint 1", "lhl (n = 3 seeds): joint 2",
                      "no-lhl (n = 3 seeds): joint 1", "no-lhl (n = 3 seeds): joint 2"]  # u0 is left out
    assert len(gid_artists(fig, "gravity")) == 4
    legend_off_the_data(fig)


def legend_off_the_data(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    assert fig.legends and not any(ax.get_legend() for ax in fig.axes)
    for ax in fig.axes:
        assert not fig.legends[0].get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))


def test_probe_figures_need_probes(tmp_path):
    with pytest.raises(ValueError, match="probes"):
        F.plot_forgetting([synth("a", 0)], tmp_path / "x.png")
    with pytest.raises(ValueError, match="probes"):
        F.plot_workspace_feedforward([probed("u0 [x]", 0, context=True)], tmp_path / "x.png")
    with pytest.raises(ValueError, match="band"):
        F.plot_forgetting([probed()], tmp_path / "x.png", band="minmax")
