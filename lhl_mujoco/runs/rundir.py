"""Run directories that are all or nothing.

A run directory holds either a complete run (its ``manifest.json`` lists every file with its
SHA-256, the command and the versions), or an incomplete one that says so (``INCOMPLETE``
names the reason), never a mix of two runs:

* :meth:`RunDirectory.open` checks ``--out`` before any computation: not a file, writable, and
  empty unless ``overwrite`` (which then removes the old run's files);
* a lock file keeps a second run out while this one writes;
* every file is written under a temporary name in its own directory and renamed into place
  (:func:`atomic_path`), so a full disk or a kill leaves no truncated file;
* ``INCOMPLETE`` is written first and removed only after the manifest, which is written last.

File names are checked by :func:`check_name`: a label or scenario name can never place a file
outside the run directory.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import unicodedata
from pathlib import Path

from lhl_mujoco.errors import ConfigError

__all__ = ["RunDirectory", "atomic_path", "check_name", "safe_stem", "MANIFEST", "INCOMPLETE", "LOCK"]

MANIFEST = "manifest.json"
INCOMPLETE = "INCOMPLETE"
LOCK = ".lock"


def check_name(name: str, key: str) -> str:
    """Refuse a name that could leave the directory it is used in.

    Parameters
    ----------
    name : str
        A user-given name (scenario name, label) that becomes part of a file name.
    key : str
        How the error names the value (``name``, ``compare.presets[1]``, ...).

    Returns
    -------
    str
        ``name`` unchanged.

    Raises
    ------
    ConfigError
        Empty, a path separator, ``..``, an absolute path, or a control character.
    """
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{key} must be a non-empty string, got {name!r}")
    if any(unicodedata.category(c).startswith("C") for c in name):
        raise ConfigError(f"{key} contains a control character: {name!r}")
    if "/" in name or "\\" in name or name in (".", ".."):
        raise ConfigError(f"{key} must not contain a path separator or be '.' / '..': {name!r}")
    if os.path.isabs(name) or (len(name) > 1 and name[1] == ":"):
        raise ConfigError(f"{key} must not be an absolute path: {name!r}")
    return name


def safe_stem(text: str) -> str:
    """A file-name stem from a label: letters, digits, ``-``, ``_`` and ``.`` only."""
    out = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(text)).strip("._")
    return out or "run"


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    On any error (a full disk, an interrupt) the temporary file is removed and ``path`` keeps
    what it held before.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunDirectory:
    """One run's output directory, opened before computing and finished after writing.

    Parameters
    ----------
    path : str or os.PathLike
        The directory (``--out``).
    overwrite : bool
        Allow a non-empty directory; its old files are removed when the run starts.

    Examples
    --------
    >>> rd = RunDirectory.open("runs/x", overwrite=True)   # doctest: +SKIP
    >>> with rd.atomic("metrics.json") as tmp: tmp.write_text("{}")   # doctest: +SKIP
    >>> rd.finish(command="lhl-mujoco ...", versions={})   # doctest: +SKIP
    """

    def __init__(self, path, overwrite: bool = False):
        self.path = Path(path)
        self.overwrite = bool(overwrite)
        self._locked = False

    # ----------------------------------------------------------------------------- lifecycle
    @classmethod
    def open(cls, path, overwrite: bool = False) -> RunDirectory:
        """Check the directory, take its lock and mark it incomplete; see :meth:`check`."""
        rd = cls(path, overwrite)
        rd.check()
        rd._lock()
        try:
            rd._clear()
            rd.mark_incomplete("the run is in progress (or was killed before it finished)")
        except BaseException:
            rd.release()
            raise
        return rd

    def check(self) -> None:
        """Refuse a directory the run cannot use, before any computation.

        Raises
        ------
        ConfigError
            The path is a file, cannot be created or written, or is a non-empty directory
            without ``overwrite``, or is locked by another live run.
        """
        p = self.path
        if p.exists() and not p.is_dir():
            raise ConfigError(f"--out {p} is a file, not a directory")
        if p.is_dir():
            lock = p / LOCK
            if lock.exists():
                pid = self._lock_pid(lock)
                if pid is not None and pid != os.getpid() and _pid_alive(pid):
                    raise ConfigError(f"--out {p} is in use by another run (pid {pid}; lock {lock})")
            entries = [e for e in p.iterdir() if e.name != LOCK]
            if entries and not self.overwrite:
                raise ConfigError(f"--out {p} is not empty; pass --overwrite to replace the run in it, or choose another directory")
        try:
            p.mkdir(parents=True, exist_ok=True)
            probe = p / f".write-probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise ConfigError(f"--out {p} is not writable: {exc.strerror or exc}") from None

    @staticmethod
    def _lock_pid(lock: Path):
        try:
            return int(lock.read_text().strip() or "0") or None
        except (OSError, ValueError):
            return None

    def _lock(self) -> None:
        lock = self.path / LOCK
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = self._lock_pid(lock)
                if pid is not None and pid != os.getpid() and _pid_alive(pid):
                    raise ConfigError(f"--out {self.path} is in use by another run (pid {pid}; lock {lock})") from None
                lock.unlink(missing_ok=True)  # a stale lock of a run that was killed
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(str(os.getpid()))
            self._locked = True
            return
        raise ConfigError(f"--out {self.path}: cannot take the lock {lock}")

    def release(self) -> None:
        """Give the lock back (idempotent)."""
        if self._locked:
            (self.path / LOCK).unlink(missing_ok=True)
            self._locked = False

    def _clear(self) -> None:
        for e in self.path.iterdir():
            if e.name == LOCK:
                continue
            if e.is_dir() and not e.is_symlink():
                shutil.rmtree(e)
            else:
                e.unlink()

    def mark_incomplete(self, reason: str) -> None:
        """Say, in ``INCOMPLETE``, that the directory does not hold a complete run, and why."""
        with atomic_path(self.path / INCOMPLETE) as tmp:
            tmp.write_text(f"This run directory is incomplete: {reason}.\n"
                           "Files listed in manifest.json (if any) are complete; nothing else is guaranteed.\n")

    # ----------------------------------------------------------------------------- writing
    def file(self, name: str) -> Path:
        """The final path of ``name`` (``'records/x.npz'`` is allowed); refuses names that escape."""
        rel = Path(name)
        if rel.is_absolute() or any(part in ("", ".", "..") for part in rel.parts):
            raise ConfigError(f"file name {name!r} would leave the run directory")
        for part in rel.parts:
            check_name(part, f"file name {name!r}")
        out = self.path / rel
        if not out.resolve().is_relative_to(self.path.resolve()):
            raise ConfigError(f"file name {name!r} would leave the run directory")
        return out

    @contextlib.contextmanager
    def atomic(self, name: str):
        """Yield a temporary path for ``name``; it is renamed into place when the block succeeds."""
        with atomic_path(self.file(name)) as tmp:
            yield tmp

    def write_text(self, name: str, text: str) -> Path:
        """Write ``text`` to ``name`` atomically; returns the final path."""
        with self.atomic(name) as tmp:
            tmp.write_text(text)
        return self.file(name)

    def write_json(self, name: str, obj) -> Path:
        """Write ``obj`` as strict JSON (no NaN) atomically; returns the final path."""
        return self.write_text(name, json.dumps(obj, indent=2, allow_nan=False) + "\n")

    def finish(self, *, command: str = "", versions: dict | None = None, complete: bool = True, reason: str = "") -> Path:
        """Write the manifest last, then drop ``INCOMPLETE`` (if ``complete``) and the lock.

        Parameters
        ----------
        command : str
            The full command line that produced the run.
        versions : dict, optional
            Package versions.
        complete : bool
            False keeps ``INCOMPLETE`` (with ``reason``): a run that was interrupted but whose
            finished parts were written.
        reason : str
            Why the run is incomplete.

        Returns
        -------
        pathlib.Path
            The manifest's path.
        """
        files = {}
        for f in sorted(self.path.rglob("*")):
            rel = f.relative_to(self.path).as_posix()
            if f.is_file() and rel not in (MANIFEST, INCOMPLETE, LOCK) and not f.name.startswith("."):
                files[rel] = {"sha256": _sha256(f), "bytes": f.stat().st_size}
        manifest = {"complete": bool(complete), "command": command, "versions": versions or {}, "files": files}
        if not complete:
            manifest["incomplete_reason"] = reason
            self.mark_incomplete(reason or "interrupted")
        path = self.write_json(MANIFEST, manifest)
        if complete:
            (self.path / INCOMPLETE).unlink(missing_ok=True)
        self.release()
        return path

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and self._locked:
            why = "interrupted (Ctrl-C)" if exc_type is KeyboardInterrupt else f"failed: {exc_type.__name__}: {exc}"
            try:
                self.mark_incomplete(why)
            finally:
                self.release()
        return False
