"""Content keys of runs: what a finished rollout or sweep unit is stored under, so that a resumed
run or sweep reuses a result only when everything that shaped it is the same.

A key hashes the package version, every field of the :class:`~lhl_mujoco.runs.spec.RunSpec`,
and the bytes of the MJCF model with every file it pulls in (``<include>`` files, recursively,
and mesh / texture / height-field / skin assets), plus any input files the caller names (a
sweep's scenario files).  A model edited in place (new masses, the same path) is a new key:
never a stale result.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import xml.etree.ElementTree as ET
from pathlib import Path

from lhl_mujoco import __version__
from lhl_mujoco.plants.model import ARM_XML

__all__ = ["model_files", "files_digest", "spec_key"]

_ASSET_DIRS = {"mesh": "meshdir", "skin": "meshdir", "hfield": "assetdir", "texture": "texturedir"}


def model_files(path) -> list[Path]:
    """The MJCF file ``path`` and every file it includes or loads, in a stable order.

    ``<include file>`` is followed recursively (relative to the main model's directory, as
    MuJoCo resolves it); ``file`` attributes of meshes, skins, height fields and textures are
    resolved with ``<compiler meshdir / texturedir / assetdir>``.  Files that do not exist or do
    not parse are listed as they are (MuJoCo itself refuses such a model).

    Parameters
    ----------
    path : str or path-like
        The main MJCF file.

    Returns
    -------
    list of pathlib.Path
        Resolved paths, the main file first.
    """
    main = Path(path).resolve()
    base = main.parent
    seen: list[Path] = []
    dirs: dict = {}

    def visit(f: Path):
        if f in seen:
            return
        seen.append(f)
        try:
            root = ET.parse(f).getroot()
        except (OSError, ET.ParseError):
            return
        for comp in root.iter("compiler"):
            for k in ("meshdir", "texturedir", "assetdir"):
                if comp.get(k):
                    dirs[k] = comp.get(k)
        for el in root.iter():
            file = el.get("file")
            if not file:
                continue
            if el.tag == "include":
                visit((base / file).resolve())
            elif el.tag in _ASSET_DIRS:
                d = dirs.get(_ASSET_DIRS[el.tag]) or dirs.get("assetdir") or ""
                p = (base / d / file).resolve()
                if p not in seen:
                    seen.append(p)

    visit(main)
    return seen


def files_digest(paths) -> str:
    """SHA-256 over the names and bytes of ``paths`` (a missing file counts as missing).

    Parameters
    ----------
    paths : iterable of path-like
        The files, in the order hashed.

    Returns
    -------
    str
        The hex digest.
    """
    h = hashlib.sha256()
    for p in paths:
        p = Path(p)
        h.update(str(p).encode() + b"\0")
        try:
            h.update(hashlib.sha256(p.read_bytes()).digest())
        except OSError:
            h.update(b"<missing>")
    return h.hexdigest()


def spec_key(spec, inputs=()) -> str:
    """The content key of a RunSpec: version, every field, the model's bytes and ``inputs``' bytes.

    Parameters
    ----------
    spec : RunSpec
        The run.
    inputs : sequence of path
        Further files whose content shaped the run (e.g. the scenario files of a sweep).

    Returns
    -------
    str
        16 hexadecimal digits.
    """
    fields = dataclasses.asdict(spec)
    files = [] if spec.plant == "analytic" else model_files(spec.model_path or ARM_XML)
    blob = json.dumps(fields, sort_keys=True, default=str)
    h = hashlib.sha256(f"{__version__}\n{blob}\n".encode())
    h.update(files_digest(files).encode())
    if inputs:
        h.update(files_digest(sorted(Path(p).resolve() for p in inputs)).encode())
    return h.hexdigest()[:16]
