"""Off-screen videos of the two-link arm: the arm, a translucent "ghost" at the reference
pose, and a caption per frame.

Everything goes through one ``mujoco.Renderer`` per call (created, reused for every frame,
closed).  Frames are streamed into the encoder, so long runs do not sit in memory as a
(T, H, W, 3) array; only :func:`render_frames` returns the whole stack.

Conventions: a *state* array is (T, 2 nq) = [qpos, qvel] sampled every ``dt`` (0.01 s);
step ``k`` of it lies at time ``k * dt``.  A reference may be given as states (T, 2 nq) or
as joint positions (T, nq); only its positions are drawn.

Speed: on a CPU (Mesa llvmpipe) the arm renders at a few dozen frames per second (see
:func:`benchmark`); ``stride`` (render every stride-th sample) is the main knob, and
``fast=True`` drops shadows and floor reflections.

ffmpeg: mediapy is pointed at the ffmpeg binary of ``imageio-ffmpeg`` by
:func:`configure_ffmpeg`, which the writers call themselves (once); importing this module
configures nothing.
"""
from __future__ import annotations

import functools
import os
import time
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence, Union

import mujoco  # the package __init__ has chosen MUJOCO_GL before this
import numpy as np

from lhl_mujoco.core.problem import DT
from lhl_mujoco.errors import ConfigError, RenderError
from lhl_mujoco.plants.model import ARM_XML, load_model

__all__ = [
    "caption_size",
    "GHOST_RGBA",
    "configure_ffmpeg",
    "render_frames",
    "render_video",
    "render_side_by_side",
    "switch_windows",
    "window_steps",
    "step_captions",
    "render_switch_clip",
    "draw_caption",
    "check_rendering",
    "framing_camera",
    "default_camera",
    "benchmark",
]

GHOST_RGBA = (0.6, 0.9, 0.6, 0.35)
# The ghost's radii are inflated so that a perfectly tracking arm shows as a coloured arm
# inside a translucent green sleeve instead of z-fighting with it.
GHOST_INFLATE = 1.6
VIDEO_SUFFIXES = (".mp4", ".gif")

ModelLike = Union[mujoco.MjModel, str, os.PathLike]
Captions = Union[Sequence[Union[str, None]], Callable[[int], str], None]


# --------------------------------------------------------------------------- set-up


@functools.lru_cache(maxsize=1)
def configure_ffmpeg() -> str:
    """Point mediapy at imageio-ffmpeg's bundled ffmpeg (once); return its path.

    Falls back to an ``ffmpeg`` on PATH if imageio-ffmpeg is missing."""
    import mediapy

    try:
        import imageio_ffmpeg

        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except Exception as exc:  # pragma: no cover - depends on the install
        import shutil

        exe = shutil.which("ffmpeg")
        if exe is None:
            raise RenderError(
                "no ffmpeg found: install imageio-ffmpeg (pip install imageio-ffmpeg) or put ffmpeg on PATH"
            ) from exc
    mediapy.set_ffmpeg(exe)
    return exe


def _as_model(model: ModelLike = ARM_XML) -> mujoco.MjModel:
    """An MjModel as given, or compiled from an MJCF path (:func:`~lhl_mujoco.plants.model.load_model`)."""
    return model if isinstance(model, mujoco.MjModel) else load_model(model)


def check_rendering(model: ModelLike = ARM_XML) -> None:
    """Open an off-screen renderer and draw one small frame, so a machine without usable
    OpenGL is found before any computing, not after it.

    Parameters
    ----------
    model : mujoco.MjModel or path
        The model to draw.

    Raises
    ------
    RenderError
        Naming ``MUJOCO_GL`` and the backend's message.
    """
    try:
        m = _as_model(model)
        with mujoco.Renderer(m, height=48, width=64) as r:
            r.update_scene(mujoco.MjData(m))
            r.render()
    except Exception as exc:  # mujoco.FatalError, RuntimeError from the GL backend
        gl = os.environ.get("MUJOCO_GL", "(unset)")
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RenderError(f"off-screen rendering is not available (MUJOCO_GL={gl}): {msg}; pass --no-video, "
                          "or set MUJOCO_GL to a backend this machine has (egl, osmesa)") from None


@functools.lru_cache(maxsize=8)
def _font(size: int):
    from PIL import ImageFont

    candidates = [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf",
        "/usr/share/fonts/TTF/DejaVuSans-Bold.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans-Bold.ttf",
    ]
    try:  # matplotlib ships DejaVu; find it without importing matplotlib
        import importlib.util

        spec = importlib.util.find_spec("matplotlib")
        if spec is not None and spec.origin:
            ttf = Path(spec.origin).parent / "mpl-data" / "fonts" / "ttf"
            candidates += [str(ttf / "DejaVuSans-Bold.ttf"), str(ttf / "DejaVuSans.ttf")]
    except Exception:  # pragma: no cover
        pass
    for c in candidates:
        if os.path.isfile(c):
            try:
                return ImageFont.truetype(c, size)
            except OSError:  # pragma: no cover
                continue
    try:  # Pillow >= 10.1 scales its built-in font
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover
        return ImageFont.load_default()


def caption_size(texts, width: int, height: int, start: int | None = None) -> int:
    """The one font size (px) at which every caption of ``texts`` fits a ``width`` x ``height`` frame:
    ``start`` (default :func:`draw_caption`'s, 5 % of the height), or smaller (to 7 px) for the
    longest; one size for a whole video, so the captions do not change size from frame to frame.

    Parameters
    ----------
    texts : iterable of str
    width, height : int
        The frame (panel) size, px.
    start : int, optional
        The size to start from, px.

    Returns
    -------
    int
    """
    from PIL import Image, ImageDraw

    draw = ImageDraw.Draw(Image.new("RGBA", (8, 8)))
    unique = {t for t in texts if t}
    size = start or max(9, int(round(height * 0.05)))
    while size > 7 and unique:
        pad, font = max(2, size // 3), _font(size)
        right = max(draw.multiline_textbbox((2 * pad, 2 * pad), t, font=font, spacing=pad // 2)[2] for t in unique)
        if right + 2 * pad <= width:
            break
        size -= 1
    return size


def draw_caption(frame: np.ndarray, text: str | None, *, font_size: int | None = None, where: str = "top") -> np.ndarray:
    """Draw ``text`` on a frame, white on a dark translucent box.

    Parameters
    ----------
    frame : numpy.ndarray
        An (H, W, 3) uint8 image; it is not modified.
    text : str or None
        The caption (may contain newlines); nothing is drawn for None or ''.
    font_size : int, optional
        Pixels; default 5 % of the frame height; smaller (to 7 px) where the text would not fit the
        frame's width.
    where : {'top', 'bottom'}
        The left corner the box sits in.

    Returns
    -------
    numpy.ndarray
        A new (H, W, 3) uint8 image.
    """
    if where not in ("top", "bottom"):
        raise ConfigError(f"where must be 'top' or 'bottom', got {where!r}")
    if not text:
        return frame
    from PIL import Image, ImageDraw

    h, w = frame.shape[:2]
    size = caption_size([text], w, h, start=font_size)  # a long label shrinks to fit the frame, not cut
    font = _font(size)
    pad = max(2, size // 3)
    img = Image.fromarray(frame).convert("RGBA")
    overlay = Image.new("RGBA", img.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    x0 = y0 = pad
    left, top, right, bottom = draw.multiline_textbbox((x0 + pad, y0 + pad), text, font=font, spacing=pad // 2)
    if where == "bottom":
        shift = h - (bottom + 2 * pad)
        y0, top, bottom = y0 + shift, top + shift, bottom + shift
    draw.rectangle((x0, y0, right + pad, bottom + pad), fill=(0, 0, 0, 150))
    draw.multiline_text((x0 + pad, y0 + pad), text, font=font, fill=(255, 255, 255, 255), spacing=pad // 2)
    return np.asarray(Image.alpha_composite(img, overlay).convert("RGB"))


# --------------------------------------------------------------------------- framing


def framing_camera(model: ModelLike, qpos, *, azimuth: float = 135.0, elevation: float = -20.0, margin: float = 1.1,
                   aspect: float = 4 / 3, samples: int = 60) -> mujoco.MjvCamera:
    """A free camera that keeps the whole arm in view at every pose of ``qpos``.

    Every geom of a body other than the world (planes left out) is bounded by a sphere of MuJoCo's
    ``geom_rbound`` around its position, at up to ``samples`` poses.  Seen from the direction
    (``azimuth``, ``elevation``), the camera looks at the middle of their extent across the view and
    stands back until that extent fits the field of view (``vis.global_.fovy`` high, ``aspect`` times
    as wide), times ``margin``.

    Parameters
    ----------
    model : mujoco.MjModel or path
        The arm.
    qpos : array_like, shape (T, nq) or (nq,)
        The poses to frame (a (T, 2 nq) state array is accepted; velocities are ignored).
    azimuth, elevation : float
        The view direction, degrees (MuJoCo's free-camera convention).
    margin : float
        Room around the arm (1: the outermost geom touches the frame's edge).
    aspect : float
        The frame's width over its height.
    samples : int
        Most poses used, evenly spaced.

    Returns
    -------
    mujoco.MjvCamera
    """
    m = _as_model(model)
    q = _as_qpos("qpos", np.atleast_2d(np.asarray(qpos, dtype=float)), m.nq, allow_state=True)
    q = q[np.unique(np.linspace(0, len(q) - 1, min(len(q), max(1, int(samples)))).astype(int))]
    d = mujoco.MjData(m)
    keep = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0 and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
    keep = keep or list(range(m.ngeom))
    centres = []
    for pose in q:
        d.qpos[:] = pose
        mujoco.mj_kinematics(m, d)
        centres.append(d.geom_xpos[keep].copy())
    x = np.concatenate(centres)
    rb = np.tile(m.geom_rbound[keep], len(q))
    az, el = np.radians(azimuth), np.radians(elevation)
    fwd = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])  # from the camera towards lookat
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= max(np.linalg.norm(right), 1e-12)
    up = np.cross(right, fwd)
    r_lo, r_hi = (x @ right - rb).min(), (x @ right + rb).max()
    u_lo, u_hi = (x @ up - rb).min(), (x @ up + rb).max()
    f_lo, f_hi = (x @ fwd - rb).min(), (x @ fwd + rb).max()
    centre = right * (r_lo + r_hi) / 2 + up * (u_lo + u_hi) / 2 + fwd * (f_lo + f_hi) / 2
    half_y = np.tan(np.radians(float(m.vis.global_.fovy)) / 2)
    need = max((u_hi - u_lo) / 2 / half_y, (r_hi - r_lo) / 2 / (half_y * aspect))
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = centre
    cam.distance = float(margin * need + (f_hi - f_lo) / 2)  # the nearest geom's depth fits too
    cam.azimuth, cam.elevation = float(azimuth), float(elevation)
    return cam


def default_camera(model: ModelLike, qpos) -> Union[str, mujoco.MjvCamera]:
    """The model's ``front`` camera where it has one (the packaged arms), else
    :func:`framing_camera` over ``qpos``.

    Parameters
    ----------
    model : mujoco.MjModel, str or path-like
    qpos : array_like of shape (T, nq)
        The poses to keep in view.

    Returns
    -------
    str or mujoco.MjvCamera
    """
    m = _as_model(model)
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "front") >= 0:
        return "front"
    return framing_camera(m, qpos)


# --------------------------------------------------------------------------- checks


def _as_qpos(name: str, arr, nq: int, *, allow_state: bool) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    ok = a.ndim == 2 and (a.shape[1] == nq or (allow_state and a.shape[1] == 2 * nq))
    if not ok:
        want = f"(T, {nq}) or (T, {2 * nq})" if allow_state else f"(T, {nq})"
        raise ConfigError(f"{name} must have shape {want}, got {a.shape}")
    if a.shape[0] == 0:
        raise ConfigError(f"{name} is empty (0 samples)")
    bad = ~np.isfinite(a)
    if bad.any():
        k = int(np.argwhere(bad)[0, 0])
        raise ConfigError(f"{name} contains NaN/inf ({int(bad.sum())} entries, first at sample {k})")
    return np.ascontiguousarray(a[:, :nq])


def _as_states(name: str, states, nq: int) -> np.ndarray:
    if states is None:
        raise ConfigError(f"{name} is required: a (T, {2 * nq}) array of [qpos, qvel] samples")
    a = np.asarray(states, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 * nq:
        raise ConfigError(f"{name} must have shape (T, {2 * nq}) = [qpos, qvel] per sample, got {a.shape}")
    return _as_qpos(name, a, nq, allow_state=True)


def _check_size(width, height, *, even: bool):
    for n, v in (("width", width), ("height", height)):
        if int(v) != v or v < 16:
            raise ConfigError(f"{n} must be an integer >= 16, got {v!r}")
        if even and int(v) % 2:
            raise ConfigError(f"{n} must be even for MP4 (H.264 yuv420p), got {v}")


def _check_path(path) -> Path:
    p = Path(path)
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise ConfigError(f"video path must end in {' or '.join(VIDEO_SUFFIXES)}, got {str(p)!r}")
    if p.is_dir():
        raise IsADirectoryError(f"cannot write video to {p}: it is a directory")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot write video to {p}: cannot create directory {p.parent} ({exc})") from exc
    if not os.access(p.parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise PermissionError(f"cannot write video to {p}: no write permission")
    return p


def _select_steps(n: int, stride: int, steps) -> np.ndarray:
    if steps is not None:
        s = np.asarray(steps)
        if s.ndim != 1 or s.size == 0 or not np.issubdtype(s.dtype, np.integer):
            raise ConfigError(f"steps must be a non-empty 1-D integer array, got shape {s.shape} dtype {s.dtype}")
        if s.min() < 0 or s.max() >= n:
            raise ConfigError(f"steps must lie in [0, {n}), got range [{s.min()}, {s.max()}]")
        return s.astype(int)
    if int(stride) != stride or stride < 1:
        raise ConfigError(f"stride must be a positive integer, got {stride!r}")
    return np.arange(0, n, int(stride))


def _frame_captions(captions: Captions, steps: np.ndarray, n_samples: int) -> list:
    """Per-frame captions from: None; a callable of the sample index; a sequence with one
    entry per rendered frame; or a sequence with one entry per sample (indexed by step)."""
    if captions is None:
        return [None] * len(steps)
    if callable(captions):
        return [captions(int(k)) for k in steps]
    if isinstance(captions, str):
        raise ConfigError("captions must be a sequence of strings (one per frame or per sample), not a single string")
    captions = list(captions)
    if len(captions) == len(steps):
        return captions
    if len(captions) == n_samples:
        return [captions[int(k)] for k in steps]
    raise ConfigError(
        f"captions has {len(captions)} entries; expected one per frame ({len(steps)}) or per sample ({n_samples})"
    )


# --------------------------------------------------------------------------- rendering core


class _ArmScene:
    """One Renderer plus the MjData for the arm and for its ghost."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera, *, fast: bool = False,
                 ghost_rgba=GHOST_RGBA, ghost_inflate: float = GHOST_INFLATE):
        vis = model.vis.global_
        # The off-screen buffer must hold the frame; enlarge it on the (caller's) model if not.
        if width > vis.offwidth:
            vis.offwidth = int(width)
        if height > vis.offheight:
            vis.offheight = int(height)
        if model.nlight == 0:  # a model with no light of its own (e.g. dm_control's Jaco): a brighter headlight
            model.vis.headlight.ambient[:] = np.maximum(model.vis.headlight.ambient, 0.45)
            model.vis.headlight.diffuse[:] = np.maximum(model.vis.headlight.diffuse, 0.75)
        if isinstance(camera, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ConfigError(f"camera {camera!r} not in the model (cameras: {names})")
        self.model = model
        self.camera = camera
        self.data = mujoco.MjData(model)
        self.ghost = mujoco.MjData(model)
        self.opt = mujoco.MjvOption()
        self.opt.sitegroup[:] = 0  # the tip site hides inside the mass sphere anyway
        self.pert = mujoco.MjvPerturb()
        self.ghost_rgba = np.asarray(ghost_rgba, dtype=np.float32)
        self.ghost_inflate = float(ghost_inflate)
        self.renderer = mujoco.Renderer(model, height=int(height), width=int(width))
        self.fast = fast
        # prime the camera/light poses (static cameras; still recomputed every frame)
        mujoco.mj_kinematics(model, self.data)
        mujoco.mj_camlight(model, self.data)

    def close(self):
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def render(self, qpos: np.ndarray, ghost_qpos: np.ndarray | None = None) -> np.ndarray:
        m, d, r = self.model, self.data, self.renderer
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)  # camera and light poses: not part of mj_kinematics
        r.update_scene(d, self.camera, scene_option=self.opt)
        scn = r.scene
        if ghost_qpos is not None:
            g = self.ghost
            g.qpos[:] = ghost_qpos
            mujoco.mj_kinematics(m, g)
            n0 = scn.ngeom
            # dynamic category only: the world body's floor/backdrop/base are not repeated
            mujoco.mjv_addGeoms(m, g, self.opt, self.pert, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
            for i in range(n0, scn.ngeom):
                geom = scn.geoms[i]
                geom.rgba[:] = self.ghost_rgba
                geom.emission = 0.25
                geom.specular = 0.0
                geom.reflectance = 0.0
                geom.matid = -1  # material off: rgba (not the link colour) decides
                geom.texid = -1
                geom.segid = -1
                geom.transparent = 1  # rgba changed after mjv_addGeoms set this flag
                geom.castshadow = 0
                if geom.type == mujoco.mjtGeom.mjGEOM_SPHERE:
                    geom.size[:] = np.asarray(geom.size) * self.ghost_inflate
                elif geom.type in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
                    geom.size[0] *= self.ghost_inflate  # radii only, not the half-length
                    geom.size[1] *= self.ghost_inflate
        if self.fast:
            scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        return r.render()


def _iter_frames(model, panels, steps, *, camera, width, height, fast, ghost_rgba, legend=None) -> Iterator[np.ndarray]:
    """Yield hstacked frames; ``panels`` is a list of (qpos, ghost_qpos or None, captions).

    ``legend``: a line drawn at the bottom left of the first panel of every frame."""
    scene = _ArmScene(model, width, height, camera, fast=fast, ghost_rgba=ghost_rgba)
    size = caption_size([c for _, _, caps in panels for c in caps], width, height)
    try:
        for i, k in enumerate(steps):
            tiles = []
            for j, (q, g, caps) in enumerate(panels):
                img = scene.render(q[k], None if g is None else g[k])
                img = draw_caption(img, caps[i], font_size=size)
                if legend and j == 0:
                    img = draw_caption(img, legend, where="bottom", font_size=max(9, int(round(height * 0.04))))
                if j > 0:  # thin divider inside the panel: widths still add up
                    img = img.copy()
                    img[:, :2] = (10, 10, 12)
                tiles.append(img)
            yield tiles[0] if len(tiles) == 1 else np.concatenate(tiles, axis=1)
    finally:
        scene.close()


def render_frames(
    model: ModelLike,
    qpos_traj,
    *,
    reference_qpos=None,
    camera: str | int = "front",
    width: int = 640,
    height: int = 360,
    captions: Captions = None,
    fast: bool = False,
    ghost_rgba=GHOST_RGBA,
) -> np.ndarray:
    """Render each joint configuration; returns (T, H, W, 3) uint8.

    ``qpos_traj`` is (T, nq) (a (T, 2 nq) state array is accepted too; velocities are
    ignored).  ``reference_qpos`` (same length) adds a translucent ghost of the arm at the
    reference pose.  ``captions``: one string per frame (None or '' for none), drawn top
    left.

    Parameters
    ----------
    model : mujoco.MjModel, str or path-like
        The arm, compiled or as an MJCF path.
    qpos_traj : array_like of shape (T, nq) or (T, 2 nq)
        Joint positions per frame.
    reference_qpos : array_like of shape (T, nq) or (T, 2 nq), optional
        The reference pose per frame, drawn as a ghost.
    camera : str or int
        The MJCF camera, by name or id (default 'front', on the packaged arms).
    width, height : int
        Frame size, px (even, at least 16, for MP4).
    captions : sequence of str or None, or callable, optional
        One caption per frame, or a function of the frame index.
    fast : bool
        Turn shadows and reflections off, about 2-4x faster to render (default False).
    ghost_rgba : tuple of 4 float
        Colour and opacity of the reference ghost (default translucent green).

    Returns
    -------
    numpy.ndarray of uint8, shape (T, height, width, 3)
    """
    model = _as_model(model)
    nq = model.nq
    q = _as_qpos("qpos_traj", qpos_traj, nq, allow_state=True)
    g = None
    if reference_qpos is not None:
        g = _as_qpos("reference_qpos", reference_qpos, nq, allow_state=True)
        if len(g) != len(q):
            raise ConfigError(f"reference_qpos has {len(g)} samples but qpos_traj has {len(q)}")
    _check_size(width, height, even=False)
    steps = np.arange(len(q))
    caps = _frame_captions(captions, steps, len(q))
    frames = np.empty((len(q), int(height), int(width), 3), dtype=np.uint8)
    for i, f in enumerate(_iter_frames(model, [(q, g, caps)], steps, camera=camera, width=width,
                                       height=height, fast=fast, ghost_rgba=ghost_rgba)):
        frames[i] = f
    return frames


def _write(path: Path, frames: Iterable[np.ndarray], fps: float, *, qp: int | None = 20) -> Path:
    configure_ffmpeg()
    import mediapy

    kwargs = {"fps": float(fps)}
    if path.suffix.lower() == ".gif":
        kwargs["codec"] = "gif"
    elif qp is not None:
        kwargs["qp"] = int(qp)  # constant quality (mediapy would use 28 above 640x480)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        mediapy.write_video(tmp, frames, **kwargs)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _fps(fps, dt, stride):
    if not (dt > 0 and np.isfinite(dt)):
        raise ConfigError(f"dt must be positive, got {dt}")
    fps = 1.0 / (dt * stride) if fps is None else fps
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps must be positive, got {fps}")
    return float(fps)


def render_video(
    path,
    model_path: ModelLike = ARM_XML,
    states=None,
    reference=None,
    *,
    fps: float | None = None,
    stride: int = 1,
    steps=None,
    dt: float = DT,
    camera: str | int = "front",
    width: int = 640,
    height: int = 360,
    captions: Captions = None,
    fast: bool = False,
    ghost_rgba=GHOST_RGBA,
    qp: int | None = 20,
) -> Path:
    """Render a (T, 2 nq) state trajectory to an MP4 (or GIF if ``path`` ends in .gif).

    Samples ``0, stride, 2 stride, ...`` are drawn (or exactly ``steps``, indices into
    ``states``, if given); ``fps`` defaults to real time, 1 / (dt * stride).  ``reference``
    (T, 2 nq) or (T, nq) draws the ghost.  ``captions``: a callable of the sample index,
    or a list with one string per rendered frame or per sample.  Returns the path.

    GIF note: browsers slow down GIFs faster than 50 fps; use stride >= 2 for GIFs.

    Parameters
    ----------
    path : str or path-like
        The video file, ``.mp4`` or ``.gif``; its folder is created.
    model_path : mujoco.MjModel, str or path-like
        The arm (default the paper arm).
    states : array_like of shape (T, 2 nq)
        The trajectory [qpos, qvel] per sample (required).
    reference : array_like of shape (T, 2 nq) or (T, nq), optional
        The reference, drawn as a ghost.
    fps : float, optional
        Frames per second; default real time, 1 / (dt * stride).
    stride : int
        Draw every ``stride``-th sample (default 1).
    steps : array_like of int, optional
        Exactly these sample indices instead (overrides ``stride``).
    dt : float
        Sample time of the states, s (default 0.01).
    camera : str or int
        The MJCF camera, by name or id (default 'front', on the packaged arms).
    width, height : int
        Frame size, px (even, at least 16, for MP4).
    captions : sequence of str, or callable, optional
        Per rendered frame or per sample, or a function of the sample index.
    fast : bool
        Turn shadows and reflections off, about 2-4x faster to render (default False).
    ghost_rgba : tuple of 4 float
        Colour and opacity of the reference ghost (default translucent green).
    qp : int or None
        H.264 constant-quality parameter, lower is better (default 20); None: mediapy's default. Ignored for GIFs.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    model = _as_model(model_path)
    nq = model.nq
    q = _as_states("states", states, nq)
    g = None
    if reference is not None:
        g = _as_qpos("reference", reference, nq, allow_state=True)
        if len(g) != len(q):
            raise ConfigError(f"reference has {len(g)} samples but states has {len(q)}")
    p = Path(path)
    _check_size(width, height, even=p.suffix.lower() == ".mp4")
    sel = _select_steps(len(q), stride, steps)
    fps = _fps(fps, dt, stride)
    caps = _frame_captions(captions, sel, len(q))
    p = _check_path(p)
    frames = _iter_frames(model, [(q, g, caps)], sel, camera=camera, width=width, height=height,
                          fast=fast, ghost_rgba=ghost_rgba)
    return _write(p, frames, fps, qp=qp)


def render_side_by_side(
    path,
    panels: Sequence[tuple],
    *,
    model_path: ModelLike = ARM_XML,
    fps: float | None = None,
    stride: int = 1,
    steps=None,
    dt: float = DT,
    camera: str | int = "front",
    width: int = 480,
    height: int = 360,
    captions: Captions = None,
    fast: bool = False,
    ghost_rgba=GHOST_RGBA,
    qp: int | None = 20,
    legend: str | None = None,
) -> Path:
    """Several trajectories next to each other (e.g. LHL vs no-LHL), one video.

    ``panels``: ``[(label, states, reference), ...]`` (reference may be None or left
    out); all states must have the same length.  ``width``/``height`` are per panel, so the
    video is ``len(panels) * width`` wide.  Each panel's caption is its label followed by
    the shared per-frame ``captions`` (e.g. "LHL  task 2  t = 31.20 s").  ``legend``: one line
    at the bottom of the first panel (e.g. what the ghost shows).  ``fast=True`` turns shadows
    and reflections off, about 2-4x faster to render.

    Parameters
    ----------
    path : str or path-like
        The video file, ``.mp4`` or ``.gif``.
    panels : sequence of tuple
        ``(label, states)`` or ``(label, states, reference)`` per panel, states (T, 2 nq).
    model_path : mujoco.MjModel, str or path-like
        The arm (default the paper arm).
    fps : float, optional
        Frames per second; default real time, 1 / (dt * stride).
    stride : int
        Draw every ``stride``-th sample (default 1).
    steps : array_like of int, optional
        Exactly these sample indices instead (overrides ``stride``).
    dt : float
        Sample time of the states, s (default 0.01).
    camera : str or int
        The MJCF camera, by name or id (default 'front', on the packaged arms).
    width, height : int
        Size of one panel, px (default 480 x 360).
    captions : sequence of str, or callable, optional
        The shared per-frame captions (after each panel's label).
    fast : bool
        Turn shadows and reflections off, about 2-4x faster to render (default False).
    ghost_rgba : tuple of 4 float
        Colour and opacity of the reference ghost (default translucent green).
    qp : int or None
        H.264 constant-quality parameter, lower is better (default 20); None: mediapy's default. Ignored for GIFs.
    legend : str, optional
        One line at the bottom of the first panel.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    if isinstance(panels, (str, bytes)) or not isinstance(panels, Sequence) or len(panels) == 0:
        raise ConfigError("panels must be a non-empty list of (label, states, reference) tuples")
    model = _as_model(model_path)
    nq = model.nq
    parsed = []
    n = None
    for j, panel in enumerate(panels):
        if not isinstance(panel, (tuple, list)) or len(panel) not in (2, 3):
            raise ConfigError(f"panels[{j}] must be (label, states) or (label, states, reference), got {type(panel).__name__}")
        label, states = panel[0], panel[1]
        ref = panel[2] if len(panel) == 3 else None
        q = _as_states(f"panels[{j}] ({label}) states", states, nq)
        if n is None:
            n = len(q)
        elif len(q) != n:
            raise ConfigError(f"panels[{j}] ({label}) has {len(q)} samples but panels[0] has {n}")
        g = None
        if ref is not None:
            g = _as_qpos(f"panels[{j}] ({label}) reference", ref, nq, allow_state=True)
            if len(g) != n:
                raise ConfigError(f"panels[{j}] ({label}) reference has {len(g)} samples but its states have {n}")
        parsed.append((str(label) if label is not None else "", q, g))
    p = Path(path)
    _check_size(width, height, even=p.suffix.lower() == ".mp4")
    sel = _select_steps(n, stride, steps)
    fps = _fps(fps, dt, stride)
    shared = _frame_captions(captions, sel, n)
    items = []
    for label, q, g in parsed:
        caps = ["  ".join(s for s in (label, c) if s) or None for c in shared]
        items.append((q, g, caps))
    p = _check_path(p)
    frames = _iter_frames(model, items, sel, camera=camera, width=width, height=height, fast=fast,
                          ghost_rgba=ghost_rgba, legend=legend)
    return _write(p, frames, fps, qp=qp)


# --------------------------------------------------------------------------- task-switch clips


def switch_windows(switch_steps, total_steps: int, before_s: float = 3.0, after_s: float = 3.0,
                   dt: float = DT) -> list[tuple[int, int]]:
    """[start, stop) sample windows from ``before_s`` before to ``after_s`` after each task
    switch, clipped to [0, total_steps) and merged where they overlap or touch.

    Parameters
    ----------
    switch_steps : sequence of int
        The switch samples.
    total_steps : int
        Samples in the run.
    before_s, after_s : float
        Seconds before and after each switch (default 3 each).
    dt : float
        Sample time, s (default 0.01).

    Returns
    -------
    list of (int, int)
    """
    if int(total_steps) != total_steps or total_steps <= 0:
        raise ConfigError(f"total_steps must be a positive integer, got {total_steps!r}")
    if before_s < 0 or after_s < 0 or not (dt > 0):
        raise ConfigError(f"before_s, after_s must be >= 0 and dt > 0, got {before_s}, {after_s}, {dt}")
    total_steps = int(total_steps)
    b, a = int(round(before_s / dt)), int(round(after_s / dt))
    out: list[list[int]] = []
    for s in sorted(int(x) for x in switch_steps):
        if not 0 <= s <= total_steps:
            raise ConfigError(f"switch step {s} outside [0, {total_steps}]")
        lo, hi = max(0, s - b), min(total_steps, s + a)
        if hi <= lo:
            continue
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(lo, hi) for lo, hi in out]


def window_steps(windows: Sequence[tuple[int, int]], stride: int = 1) -> np.ndarray:
    """The sample indices of the windows, one after another, every ``stride``-th.

    Parameters
    ----------
    windows : sequence of (int, int)
        [start, stop) sample windows, as :func:`switch_windows` gives.
    stride : int
        Keep every ``stride``-th sample (default 1).

    Returns
    -------
    numpy.ndarray of int
    """
    if int(stride) != stride or stride < 1:
        raise ConfigError(f"stride must be a positive integer, got {stride!r}")
    if not windows:
        raise ConfigError("no windows given")
    return np.concatenate([np.arange(lo, hi, int(stride)) for lo, hi in windows]).astype(int)


def step_captions(steps, *, dt: float = DT, switch_steps=None, label: str | None = None,
                  mark_switch_s: float = 1.0) -> list[str]:
    """Captions "label  task i  t = 12.34 s" for sample indices ``steps``; the task number
    (from 1) follows ``switch_steps``, and the first ``mark_switch_s`` seconds after a switch
    are marked "[switch]".

    Parameters
    ----------
    steps : array_like of int
        Sample indices.
    dt : float
        Sample time, s (default 0.01).
    switch_steps : sequence of int, optional
        The switch samples; None: one task.
    label : str, optional
        Put in front of each caption.
    mark_switch_s : float
        Seconds after a switch marked "[switch]" (default 1).

    Returns
    -------
    list of str
    """
    steps = np.asarray(steps, dtype=int)
    sw = np.sort(np.asarray([] if switch_steps is None else list(switch_steps), dtype=int))
    out = []
    mark = int(round(mark_switch_s / dt))
    for k in steps:
        parts = [label] if label else []
        if switch_steps is not None:
            i = int(np.searchsorted(sw, k, side="right"))
            parts.append(f"task {i + 1}")
        parts.append(f"t = {k * dt:.2f} s")
        if switch_steps is not None and i > 0 and k - sw[i - 1] < mark:
            parts.append("[switch]")
        out.append("  ".join(parts))
    return out


def render_switch_clip(
    path,
    panels,
    switch_steps,
    *,
    before_s: float = 3.0,
    after_s: float = 3.0,
    dt: float = DT,
    stride: int = 2,
    fps: float | None = None,
    model_path: ModelLike = ARM_XML,
    **kwargs,
) -> Path:
    """One clip of the windows around each task switch, captioned with task and time.

    ``panels`` is a (T, 2 nq) state array (one arm; no ghost) or ``[(label, states,
    reference), ...]`` (side by side).  Extra keywords go to :func:`render_side_by_side`.

    Parameters
    ----------
    path : str or path-like
        The video file, ``.mp4`` or ``.gif``.
    panels : array_like or sequence of tuple
        A (T, 2 nq) state array, or ``[(label, states, reference), ...]``.
    switch_steps : sequence of int
        The switch samples.
    before_s, after_s : float
        Seconds before and after each switch (default 3 each).
    dt : float
        Sample time, s (default 0.01).
    stride : int
        Draw every ``stride``-th sample (default 2).
    fps : float, optional
        Default real time, 1 / (dt * stride).
    model_path : mujoco.MjModel, str or path-like
        The arm (default the paper arm).
    **kwargs
        Passed to :func:`render_side_by_side` (camera, width, height, fast, ...).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    if isinstance(panels, np.ndarray):
        panels = [("", panels, None)]
    if not panels:
        raise ConfigError("panels must be a state array or a non-empty list of (label, states, reference)")
    n = len(np.asarray(panels[0][1]))
    wins = switch_windows(switch_steps, n, before_s, after_s, dt)
    if not wins:
        raise ConfigError(f"no switch windows: switch_steps {list(switch_steps)} with {n} samples")
    sel = window_steps(wins, stride)
    caps = step_captions(sel, dt=dt, switch_steps=switch_steps)
    return render_side_by_side(path, panels, model_path=model_path, steps=sel, dt=dt, stride=stride,
                               fps=fps, captions=caps, **kwargs)


# --------------------------------------------------------------------------- timing


def benchmark(sizes=((320, 240), (640, 360)), n_frames: int = 60, *, camera="front", ghost: bool = True,
              fast: bool = False, model_path: ModelLike = ARM_XML) -> dict:
    """Frames per second of render (+ ghost + caption) at each (width, height).

    Parameters
    ----------
    sizes : sequence of (int, int)
        Frame sizes (width, height) to time, px.
    n_frames : int
        Frames per size (default 60, after one warm-up frame).
    camera : str or int
        The MJCF camera, by name or id (default 'front', on the packaged arms).
    ghost : bool
        Draw a reference ghost too (default True).
    fast : bool
        Turn shadows and reflections off, about 2-4x faster to render (default False).
    model_path : mujoco.MjModel, str or path-like
        The arm (default the paper arm).

    Returns
    -------
    dict
        {(width, height): frames per second}.
    """
    model = _as_model(model_path)
    t = np.arange(n_frames) * DT * 5
    q = np.stack([np.sin(t), np.cos(t)], axis=1)
    g = q + 0.3 if ghost else None
    caps = [f"t = {x:6.2f} s" for x in t]
    out = {}
    for w, h in sizes:
        steps = np.arange(n_frames)
        it = _iter_frames(model, [(q, g, caps)], steps, camera=camera, width=w, height=h, fast=fast,
                          ghost_rgba=GHOST_RGBA)
        next(it)  # warm-up: context creation, first frame
        t0 = time.perf_counter()
        k = 1
        for _ in it:
            k += 1
        out[(w, h)] = (k - 1) / (time.perf_counter() - t0)
    return out
