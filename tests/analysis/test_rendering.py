"""Off-screen rendering: frames, ghost, captions, MP4/GIF writing, side by side, windows."""
from __future__ import annotations

import os

import numpy as np
import pytest

from lhl_mujoco.analysis import rendering as R
from lhl_mujoco.errors import RenderError
from lhl_mujoco.plants.model import ARM_XML, load_model

W, H, T = 160, 120, 20


def _states(T=T, phase=0.0):
    t = np.arange(T) * 0.01 * 10  # a visible swing over 20 frames
    q = np.stack([0.8 * np.sin(t + phase), 1.2 * np.cos(t + phase)], axis=1)
    qd = np.gradient(q, axis=0) / 0.01
    return np.concatenate([q, qd], axis=1)


@pytest.fixture(scope="module")
def model():
    return load_model(ARM_XML)


@pytest.fixture(scope="module")
def mediapy():
    R.configure_ffmpeg()
    import mediapy

    return mediapy


def test_model_loads_with_cameras(model):
    import mujoco

    assert model.nq == 2
    for cam in ("front", "perspective"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam) >= 0


def test_render_frames_shape_not_blank_and_moving(model):
    x = _states()
    f = R.render_frames(model, x[:, :2], width=W, height=H)
    assert f.shape == (T, H, W, 3) and f.dtype == np.uint8
    assert f[0].std() > 10  # not a blank image
    assert np.abs(f[0].astype(int) - f[-1].astype(int)).mean() > 0.5  # the arm moved
    # a static arm renders identically (deterministic, camera fixed)
    g = R.render_frames(model, np.repeat(x[:1, :2], 2, axis=0), width=W, height=H)
    assert np.array_equal(g[0], g[1])


def test_ghost_changes_the_image_but_not_the_static_world(model):
    q = np.array([[0.2, 0.4]] * 2)
    ref = q + np.array([0.9, -0.6])
    plain = R.render_frames(model, q, width=W, height=H)
    ghost = R.render_frames(model, q, reference_qpos=ref, width=W, height=H)
    diff = np.abs(plain.astype(int) - ghost.astype(int)).sum(axis=-1)
    assert diff.mean() > 0.5
    # the ghost is a local overlay: most pixels (backdrop, floor) are untouched
    assert (diff[0] > 30).mean() < 0.2
    # ghost geoms appended: one per dynamic geom, the world's floor/backdrop not repeated
    scene = R._ArmScene(model, W, H, "front")
    try:
        scene.render(q[0])
        n_plain = scene.renderer.scene.ngeom
        scene.render(q[0], ref[0])
        n_ghost = scene.renderer.scene.ngeom
    finally:
        scene.close()
    n_dynamic = int((model.geom_bodyid > 0).sum())
    assert n_ghost - n_plain == n_dynamic


def test_caption_draws_top_left(model):
    q = np.zeros((1, 2))
    a = R.render_frames(model, q, width=W, height=H)
    b = R.render_frames(model, q, width=W, height=H, captions=["LHL  task 2  t = 31.20 s"])
    d = np.abs(a.astype(int) - b.astype(int)).sum(axis=-1)[0]
    assert d[: H // 4, : W // 2].mean() > 5  # the caption box
    assert d[H // 2 :, :].max() == 0  # nothing drawn elsewhere
    with pytest.raises(ValueError, match="captions"):
        R.render_frames(model, np.zeros((3, 2)), width=W, height=H, captions=["a", "b"])


def test_mp4_roundtrip(tmp_path, mediapy):
    x = _states()
    out = R.render_video(tmp_path / "arm.mp4", ARM_XML, x, reference=x + 0.3, width=W, height=H,
                         captions=R.step_captions(range(T), label="LHL"))
    assert out.exists() and out.stat().st_size > 0
    v = mediapy.read_video(out)
    assert v.shape == (T, H, W, 3)
    assert v[0].std() > 10
    assert np.abs(v[0].astype(int) - v[-1].astype(int)).mean() > 0.5
    assert v.metadata.fps == pytest.approx(100.0)
    assert not list(tmp_path.glob(".*partial*"))  # the temporary file is gone


def test_stride_and_fps(tmp_path, mediapy):
    x = _states(T=40)
    out = R.render_video(tmp_path / "s.mp4", states=x, stride=4, width=W, height=H)
    v = mediapy.read_video(out)
    assert len(v) == 10
    assert v.metadata.fps == pytest.approx(25.0)


def test_gif_output(tmp_path, mediapy):
    x = _states(T=10)
    out = R.render_video(tmp_path / "arm.gif", states=x, stride=2, width=W, height=H)
    assert out.read_bytes()[:3] == b"GIF"
    v = mediapy.read_video(out)
    assert v.shape[1:] == (H, W, 3) and len(v) == 5


def test_side_by_side_width_is_the_sum(tmp_path, mediapy):
    x = _states()
    y = _states(phase=1.0)
    out = R.render_side_by_side(
        tmp_path / "sbs.mp4", [("LHL", x, x + 0.2), ("no LHL", y, x + 0.2), ("ref only", x)],
        width=W, height=H, stride=2, captions=R.step_captions(range(T)))
    v = mediapy.read_video(out)
    assert v.shape == (T // 2, H, 3 * W, 3)
    # panels differ (different trajectories)
    assert np.abs(v[0, :, :W].astype(int) - v[0, :, W : 2 * W].astype(int)).mean() > 0.5


def test_switch_windows():
    assert R.switch_windows([3000, 6000], 9001) == [(2700, 3300), (5700, 6300)]
    # overlapping windows merge; clipped to the run
    assert R.switch_windows([100, 400], 600, before_s=1, after_s=2) == [(0, 600)]
    assert R.switch_windows([50], 80, before_s=1, after_s=1) == [(0, 80)]
    assert R.switch_windows([], 100) == []
    with pytest.raises(ValueError, match="switch step"):
        R.switch_windows([200], 100)
    steps = R.window_steps([(0, 10), (50, 60)], stride=5)
    assert steps.tolist() == [0, 5, 50, 55]
    caps = R.step_captions([299, 300, 450], dt=0.01, switch_steps=[300], label="LHL")
    assert caps[0].startswith("LHL  task 1") and "2.99 s" in caps[0] and "[switch]" not in caps[0]
    assert "task 2" in caps[1] and "[switch]" in caps[1]
    assert "task 2" in caps[2] and "[switch]" not in caps[2]


def test_switch_clip(tmp_path, mediapy):
    x = _states(T=60)
    out = R.render_switch_clip(tmp_path / "clip.mp4", [("LHL", x, x), ("no LHL", x + 0.5, x)], [20, 45],
                               before_s=0.04, after_s=0.04, stride=2, width=W, height=H)
    v = mediapy.read_video(out)
    # windows [16, 24) and [41, 49) at stride 2 -> 8 frames
    assert v.shape == (8, H, 2 * W, 3)


@pytest.mark.parametrize(
    "states, match",
    [
        (np.zeros((5, 3)), r"states must have shape \(T, 4\)"),
        (np.zeros(8), r"states must have shape"),
        (np.zeros((0, 4)), r"states is empty"),
        (np.array([[0.0, np.nan, 0, 0]] * 3), r"states contains NaN"),
        (None, r"states is required"),
    ],
)
def test_bad_states_rejected(tmp_path, states, match):
    with pytest.raises(ValueError, match=match):
        R.render_video(tmp_path / "x.mp4", states=states, width=W, height=H)
    assert not (tmp_path / "x.mp4").exists()


def test_other_bad_inputs(tmp_path, model):
    x = _states(T=5)
    with pytest.raises(ValueError, match="reference has 4 samples"):
        R.render_video(tmp_path / "x.mp4", states=x, reference=x[:4], width=W, height=H)
    with pytest.raises(ValueError, match="reference contains NaN"):
        R.render_video(tmp_path / "x.mp4", states=x, reference=np.full_like(x, np.nan), width=W, height=H)
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        R.render_video(tmp_path / "x.avi", states=x, width=W, height=H)
    with pytest.raises(ValueError, match="even"):
        R.render_video(tmp_path / "x.mp4", states=x, width=161, height=H)
    with pytest.raises(ValueError, match="stride"):
        R.render_video(tmp_path / "x.mp4", states=x, stride=0, width=W, height=H)
    with pytest.raises(ValueError, match="camera 'nope'"):
        R.render_frames(model, x[:, :2], camera="nope", width=W, height=H)
    with pytest.raises(ValueError, match=r"panels\[1\] \(b\) has 4 samples"):
        R.render_side_by_side(tmp_path / "x.mp4", [("a", x), ("b", x[:4])], width=W, height=H)
    with pytest.raises(ValueError, match="qpos_traj must have shape"):
        R.render_frames(model, np.zeros((3, 3)), width=W, height=H)
    with pytest.raises(FileNotFoundError, match="model file"):
        R.render_video(tmp_path / "x.mp4", tmp_path / "missing.xml", x)


def test_unwritable_path(tmp_path):
    x = _states(T=3)
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(IsADirectoryError, match="is a directory"):
        R.render_video(tmp_path / "dir.mp4", states=x, width=W, height=H)
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(OSError, match="cannot write video"):
        R.render_video(blocker / "sub" / "x.mp4", states=x, width=W, height=H)
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(PermissionError, match="no write permission"):
                R.render_video(ro / "x.mp4", states=x, width=W, height=H)
        finally:
            ro.chmod(0o700)


def test_configure_ffmpeg_is_idempotent(mediapy):
    exe = R.configure_ffmpeg()
    assert os.path.isfile(exe)
    assert R.configure_ffmpeg() == exe
    assert mediapy.video_is_available()


def test_check_rendering_passes_here():
    R.check_rendering()


def test_check_rendering_names_the_backend(monkeypatch):
    def broken(*a, **k):
        raise RuntimeError("no OpenGL context")

    monkeypatch.setattr(R.mujoco, "Renderer", broken)
    with pytest.raises(RenderError, match=r"MUJOCO_GL=.*no OpenGL context; pass --no-video"):
        R.check_rendering()


def test_one_caption_size_fits_the_longest_label_of_a_video():
    """A long row label with '[switch]' would run off a 360 px panel at the default size: the video's one
    size is smaller, every caption then fits the panel, and a short caption keeps the default."""
    import numpy as np

    from lhl_mujoco.analysis.rendering import caption_size, draw_caption

    short = ["u0  task 1  t = 0.00 s"]
    long_ = short + ["lifelong-rbf-no-lhl  task 2  t = 12.34 s  [switch]"]
    default = caption_size(short, 360, 270)
    small = caption_size(long_, 360, 270)
    assert default == max(9, round(270 * 0.05)) and 7 <= small < default
    blank = np.zeros((270, 360, 3), np.uint8)
    lit = draw_caption(blank, long_[1], font_size=small).max(axis=2) > 40
    assert lit.any() and not lit[:, -1].any()
