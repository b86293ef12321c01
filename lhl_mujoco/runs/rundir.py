"""Run directories that are all or nothing, and that hold only what lhl-mujoco wrote.

A run directory holds either a complete run (its ``manifest.json`` lists every file with its
SHA-256, the command and the versions), or an incomplete one that says so (``INCOMPLETE``
names the reason), never a mix of two runs:

* :func:`inspect` reads a directory without touching it: which files lhl-mujoco wrote (those
  its manifest or its journal ``.lhl-written`` lists), of which kind (``run`` or ``sweep``),
  complete or not, and anything else in it;
* :meth:`RunDirectory.check` refuses, before any computation, a ``--out`` that is a file, not
  writable, of another kind, or non-empty without ``overwrite``; ``overwrite`` replaces only a
  directory that lhl-mujoco wrote, and refuses one holding anything else, naming it;
* an OS lock (``fcntl.flock`` on ``.lock``; the kernel drops it when the process dies) keeps a
  second run out while this one writes;
* with ``overwrite`` the old run is moved aside into ``previous-run/``: it is deleted only once
  the new run completes, put back if the new one fails before writing anything, and kept
  (``INCOMPLETE`` says where) if it fails after;
* every file is written under a temporary name beside its final one and renamed into place
  (:func:`atomic_path`), so a full disk or a kill leaves no truncated file;
* ``INCOMPLETE`` is written first and removed only after the manifest, which is written last.

File names are checked by :func:`check_name`: a label or scenario name can never place a file
outside the run directory.  :func:`verify` checks a finished directory against its manifest
(``lhl-mujoco verify DIR``).
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import unicodedata
from pathlib import Path

from lhl_mujoco import __version__
from lhl_mujoco.errors import ConfigError

__all__ = ["RunDirectory", "atomic_path", "check_name", "safe_stem", "inspect", "verify", "DirState",
           "MANIFEST", "INCOMPLETE", "LOCK", "JOURNAL", "PREVIOUS", "ROLLOUTS", "KINDS", "MAX_NAME"]

MANIFEST = "manifest.json"
INCOMPLETE = "INCOMPLETE"
LOCK = ".lock"
JOURNAL = ".lhl-written"  # one relative path a line: every file this run directory's runs wrote
PREVIOUS = "previous-run"  # the run an --overwrite replaces, until the new one completes
ROLLOUTS = "rollouts"  # a run's finished rollouts, kept for --resume until the run is written
KINDS = ("run", "sweep")
GENERATOR = "lhl-mujoco"
#: Longest user-given name (scenario, task, sweep): file names are built from it, and most file
#: systems stop at 255 bytes.
MAX_NAME = 100
_CONTROL = (MANIFEST, INCOMPLETE, LOCK, JOURNAL)


def check_name(name: str, key: str) -> str:
    """Refuse a name that could leave the directory it is used in, or that no file system takes.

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
        Empty, longer than :data:`MAX_NAME` characters, a path separator, ``..``, an absolute
        path, or a control character.
    """
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{key} must be a non-empty string, got {name!r}")
    if len(name) > MAX_NAME:
        raise ConfigError(f"{key} is {len(name)} characters long; at most {MAX_NAME} (it becomes part of file names): {name[:40]!r}...")
    if any(unicodedata.category(c).startswith("C") for c in name):
        raise ConfigError(f"{key} contains a control character: {name!r}")
    if "/" in name or "\\" in name or name in (".", ".."):
        raise ConfigError(f"{key} must not contain a path separator or be '.' / '..': {name!r}")
    if os.path.isabs(name) or (len(name) > 1 and name[1] == ":"):
        raise ConfigError(f"{key} must not be an absolute path: {name!r}")
    return name


def safe_stem(text: str) -> str:
    """A file-name stem from a label: letters, digits, ``-``, ``_`` and ``.`` only.

    Parameters
    ----------
    text : str
        The label.

    Returns
    -------
    str
        At most 120 characters; ``'run'`` when nothing is left.
    """
    out = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(text)).strip("._")
    return out[:120] or "run"


# ----------------------------------------------------------------------------- the journal
#: Run directories open in this process (and, after a fork, in its workers): their files are
#: journaled when :func:`atomic_path` renames one into place.
_OPEN: dict[Path, RunDirectory] = {}


def _journal(path: Path) -> None:
    """Append ``path`` to the journal of the open run directory that holds it (if any)."""
    path = Path(os.path.abspath(path))
    for root in _OPEN:
        if path.is_relative_to(root) and path != root:
            rel = path.relative_to(root).as_posix()
            if rel not in _CONTROL and not rel.startswith(PREVIOUS + "/"):
                fd = os.open(root / JOURNAL, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
                try:
                    os.write(fd, (rel + "\n").encode("utf-8"))  # one write, O_APPEND: whole lines from any process
                finally:
                    os.close(fd)
            return


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    On any error (a full disk, an interrupt) the temporary file is removed and ``path`` keeps
    what it held before.  A file renamed into an open run directory is entered in its journal.

    Parameters
    ----------
    path : str or path-like
        The final file; its folder is created.

    Yields
    ------
    pathlib.Path
        The temporary path to write.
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
    _journal(path)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _is_temporary(name: str) -> bool:
    """A temporary file of :func:`atomic_path`, the video writer or the write probe."""
    return name.startswith(".") and (".tmp-" in name or ".partial" in name or name.startswith(".write-probe-"))


# ----------------------------------------------------------------------------- reading a directory
class DirState:
    """What :func:`inspect` found in a directory (nothing is changed by looking).

    Attributes
    ----------
    exists, empty : bool
        The directory exists; it holds nothing but a lock file.
    kind : str or None
        ``'run'`` or ``'sweep'`` when lhl-mujoco's manifest or ``INCOMPLETE`` marks it, else None.
    complete : bool
        A manifest that says complete, and no ``INCOMPLETE``.
    ours : set of str
        Relative paths of the files lhl-mujoco wrote (manifest, journal, control files).
    foreign : list of str
        Top-level entries holding anything else (a ``/`` marks a directory).
    manifest : dict or None
        The parsed manifest.
    reason : str
        The first line of ``INCOMPLETE``.
    has_previous : bool
        ``previous-run/`` holds the run an interrupted ``--overwrite`` was replacing.
    """

    def __init__(self):
        self.exists = self.empty = self.complete = self.has_previous = False
        self.kind: str | None = None
        self.ours: set[str] = set()
        self.foreign: list[str] = []
        self.manifest: dict | None = None
        self.reason = ""

    @property
    def is_ours(self) -> bool:
        """lhl-mujoco wrote this directory: its manifest or ``INCOMPLETE`` says so."""
        return self.kind is not None


def _read_manifest(path: Path) -> dict | None:
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(m, dict) or not isinstance(m.get("files"), dict) or "complete" not in m:
        return None
    if m.get("generator", GENERATOR) != GENERATOR or not ("command" in m and "versions" in m):
        return None
    return m


def _read_incomplete(path: Path) -> tuple[str | None, str]:
    """(kind, reason) of an ``INCOMPLETE`` file lhl-mujoco wrote; (None, '') for anything else."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return None, ""
    first = text.splitlines()[0] if text else ""
    for kind in KINDS:
        head = f"This {kind} directory is incomplete: "
        if first.startswith(head):
            return kind, first[len(head):].rstrip(".")
    return None, ""


def _legacy_sweep(p: Path) -> list[str]:
    """The files of a sweep directory written before sweeps had a manifest (``sweep.json`` names
    it), or [] when ``p`` is no such directory."""
    try:
        ident = json.loads((p / "sweep.json").read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return []
    if not (isinstance(ident, dict) and set(ident) == {"sweep", "version"}):
        return []
    own = ["sweep.json", "metrics.json", "results.csv", "sweep_heatmap.png", "sweep_heatmap.svg"]
    return own + [f"units/{f.name}" for f in (p / "units").glob("*.json")]


def inspect(path) -> DirState:
    """Read what a directory holds and who wrote it, changing nothing (see :class:`DirState`).

    Parameters
    ----------
    path : str or path-like
        The directory (it need not exist).

    Returns
    -------
    DirState
    """
    p = Path(path)
    st = DirState()
    if not p.is_dir():
        return st
    st.exists = True
    entries = [e for e in p.iterdir() if e.name != LOCK]
    st.empty = not entries
    if st.empty:
        return st
    man = _read_manifest(p / MANIFEST) if (p / MANIFEST).is_file() else None
    ikind, st.reason = _read_incomplete(p / INCOMPLETE) if (p / INCOMPLETE).is_file() else (None, "")
    st.manifest = man
    st.kind = ikind or (man.get("kind", "run") if man is not None else None)
    legacy = st.kind is None and _legacy_sweep(p)
    if legacy:
        st.kind = "sweep"
    st.complete = man is not None and bool(man.get("complete")) and not (p / INCOMPLETE).exists()
    if st.kind is None:
        st.foreign = sorted(e.name + ("/" if e.is_dir() else "") for e in entries)
        return st
    ours = set(_CONTROL)
    if man is not None:
        ours |= set(man["files"])
    if (p / JOURNAL).is_file():
        with contextlib.suppress(OSError, UnicodeDecodeError):
            ours |= {ln for ln in (p / JOURNAL).read_text().splitlines() if ln}
    if legacy:
        ours |= set(legacy)
    st.ours = ours
    prev = p / PREVIOUS
    if prev.is_dir() and inspect(prev).is_ours and not inspect(prev).foreign:
        st.has_previous = True
    foreign = []
    for e in entries:
        if e.name == PREVIOUS and st.has_previous:
            continue
        if e.is_dir() and not e.is_symlink():
            bad = [f for f in e.rglob("*") if not f.is_dir() and f.relative_to(p).as_posix() not in ours and not _is_temporary(f.name)]
            if bad:
                foreign.append(bad[0].relative_to(p).as_posix())
        elif e.name not in ours and not _is_temporary(e.name):
            foreign.append(e.name)
    st.foreign = sorted(foreign)
    return st


def _names(items, k: int = 4) -> str:
    items = list(items)
    return ", ".join(items[:k]) + (f" and {len(items) - k} more" if len(items) > k else "")


def _writable(p: Path) -> str | None:
    """Why ``p`` (or the directory that would hold it) cannot be written, or None."""
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        return f"{probe} is a file"
    if not os.access(probe, os.W_OK | os.X_OK):
        return "permission denied"
    return None


# ----------------------------------------------------------------------------- the run directory
def _drop_locks_in_child() -> None:
    """After a fork: a worker must not hold its parent's locks (the parent's death must free them)."""
    for rd in list(_OPEN.values()):
        if rd._fd is not None:
            with contextlib.suppress(OSError):
                os.close(rd._fd)
            rd._fd = None


os.register_at_fork(after_in_child=_drop_locks_in_child)


class RunDirectory:
    """One run's output directory, opened before computing and finished after writing.

    Parameters
    ----------
    path : str or os.PathLike
        The directory (``--out``).
    overwrite : bool
        Replace the run (of the same kind) that lhl-mujoco wrote there: it is moved into
        ``previous-run/`` and deleted when the new run completes.
    kind : {'run', 'sweep'}
        What the directory holds; a directory of the other kind is refused.
    resume : bool
        Keep what an incomplete run of this kind finished (a sweep's units, a run's rollouts);
        a complete run is refused (nothing to resume) unless ``kind`` is ``'sweep'``.

    Examples
    --------
    >>> rd = RunDirectory.open("runs/x", overwrite=True)   # doctest: +SKIP
    >>> with rd.atomic("metrics.json") as tmp: tmp.write_text("{}")   # doctest: +SKIP
    >>> rd.finish(command="lhl-mujoco ...", versions={})   # doctest: +SKIP
    """

    def __init__(self, path, overwrite: bool = False, kind: str = "run", resume: bool = False):
        if kind not in KINDS:
            raise ConfigError(f"kind must be one of {KINDS}, got {kind!r}")
        self.path = Path(path)
        self.overwrite = bool(overwrite)
        self.resume = bool(resume)
        self.kind = kind
        self._fd: int | None = None
        self._created = False
        self._moved_aside = False

    @property
    def _locked(self) -> bool:
        return self._fd is not None

    # ----------------------------------------------------------------------------- lifecycle
    @classmethod
    def open(cls, path, overwrite: bool = False, *, kind: str = "run", resume: bool = False) -> RunDirectory:
        """Check the directory, take its lock, move an old run aside and mark it incomplete.

        Parameters
        ----------
        path : str or path-like
            The run directory (``--out``).
        overwrite : bool
            Replace a run that lhl-mujoco wrote there (it is moved to ``previous-run/`` until the new
            one completes); default False: refuse.  A folder that lhl-mujoco did not write is always refused.
        kind : str
            What the directory holds, one of ``KINDS`` (default 'run').
        resume : bool
            Continue an incomplete run of the same kind in place (default False).

        Returns
        -------
        RunDirectory
            Open and locked; :meth:`finish` or :meth:`abandon` ends it.

        Raises
        ------
        ConfigError
            The directory cannot be used (the message says why and what to do).
        """
        rd = cls(path, overwrite, kind, resume)
        state = rd.check()
        rd._created = not state.exists
        try:
            rd.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--out {rd.path} is not writable: {exc.strerror or exc}") from None
        rd._lock()
        try:
            state = rd.check()  # again, under the lock: another run may have written it meanwhile
            if not state.empty and not (rd.resume and state.kind == rd.kind):
                rd._move_aside(state)
            elif rd.resume and not state.empty:
                rd._journal_manifest(state)
                if kind == "run":  # what an interrupted write left is written again; the finished rollouts stay
                    for e in rd.path.iterdir():
                        if e.name not in (LOCK, JOURNAL, PREVIOUS, ROLLOUTS, INCOMPLETE):
                            _remove(e)
            _OPEN[Path(os.path.abspath(rd.path))] = rd
            rd.mark_incomplete(f"the {kind} is in progress (or was killed before it finished)")
        except BaseException:
            rd.release()
            raise
        return rd

    def check(self) -> DirState:
        """Refuse a directory this run cannot use, before any computation; changes nothing.

        Returns
        -------
        DirState
            What the directory holds.

        Raises
        ------
        ConfigError
            The path is a file or not writable; the directory is locked by another live run,
            holds a directory of another kind, or is non-empty without ``overwrite`` / ``resume``;
            or ``overwrite`` would have to remove something lhl-mujoco did not write.
        """
        p = self.path
        if p.exists() and not p.is_dir():
            raise ConfigError(f"--out {p} is a file, not a directory")
        why = _writable(p)
        if why:
            raise ConfigError(f"--out {p} is not writable: {why}")
        if not self._locked:
            self._check_lock()
        st = inspect(p)
        if not st.exists or st.empty:
            return st
        flag = "--overwrite" if self.kind == "run" else "a new --out"
        if not st.is_ours:
            raise ConfigError(f"--out {p} is not empty (it holds {_names(st.foreign)}) and is not a directory lhl-mujoco wrote "
                              f"(no manifest.json or INCOMPLETE of its own); {'--overwrite replaces only a run directory: ' if self.overwrite else ''}"
                              "choose an empty or new directory")
        if st.kind != self.kind:
            raise ConfigError(f"--out {p} holds a {st.kind}, not a {self.kind}; a {self.kind} is never written into a "
                              f"{st.kind}'s directory: choose another directory")
        if self.resume:
            if st.complete and self.kind == "run":
                raise ConfigError(f"--out {p} holds a complete run: nothing to resume (lhl-mujoco verify {p} checks it; "
                                  "--overwrite replaces it)")
            return st
        if not self.overwrite:
            raise ConfigError(f"--out {p} is not empty; pass {flag} to replace the {self.kind} in it"
                              + (", --resume to finish it" if not st.complete else "") + ", or choose another directory")
        if st.foreign:
            raise ConfigError(f"--out {p} holds {_names(st.foreign)}, which lhl-mujoco did not write; --overwrite removes only "
                              "a run's own files: move them out or choose another directory")
        return st

    def _check_lock(self) -> None:
        lock = self.path / LOCK
        if not lock.exists():
            return
        try:
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(self._in_use(fd)) from None
        finally:
            os.close(fd)

    def _in_use(self, fd: int) -> str:
        with contextlib.suppress(OSError, ValueError):
            pid = int(os.pread(fd, 32, 0).decode().strip() or "0")
            if pid:
                return f"--out {self.path} is in use by another run (pid {pid}; lock {self.path / LOCK})"
        return f"--out {self.path} is in use by another run (lock {self.path / LOCK})"

    def _lock(self) -> None:
        """Take the OS lock on ``.lock`` (non-blocking), retrying when its holder unlinked it meanwhile."""
        lock = self.path / LOCK
        for _ in range(100):
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                msg = self._in_use(fd)
                os.close(fd)
                raise ConfigError(msg) from None
            except OSError as exc:
                os.close(fd)
                raise ConfigError(f"--out {self.path}: cannot lock {lock}: {exc.strerror or exc}") from None
            mine = os.fstat(fd)
            try:
                now = os.stat(lock)
            except FileNotFoundError:
                now = None
            if now is None or (now.st_ino, now.st_dev) != (mine.st_ino, mine.st_dev):
                os.close(fd)  # the previous holder unlinked the file we locked: lock the new one
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, str(os.getpid()).encode(), 0)
            self._fd = fd
            return
        raise ConfigError(f"--out {self.path}: cannot take the lock {lock}")

    def release(self) -> None:
        """Give the lock back (idempotent); the lock file goes while it is still held."""
        _OPEN.pop(Path(os.path.abspath(self.path)), None)
        if self._fd is not None:
            with contextlib.suppress(OSError):
                (self.path / LOCK).unlink(missing_ok=True)
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None

    def _journal_manifest(self, state: DirState) -> None:
        """Resuming: the files of the old manifest stay this directory's own after it is replaced."""
        if state.manifest:
            with open(self.path / JOURNAL, "a", encoding="utf-8") as fh:
                fh.writelines(f"{f}\n" for f in state.manifest["files"])
        (self.path / MANIFEST).unlink(missing_ok=True)

    def _move_aside(self, state: DirState) -> None:
        """Move the old run into ``previous-run/`` (an earlier one kept there stays, and the
        incomplete run beside it, which this one replaces, is removed)."""
        prev = self.path / PREVIOUS
        entries = [e for e in self.path.iterdir() if e.name not in (LOCK, PREVIOUS)]
        if state.has_previous:
            for e in entries:
                _remove(e)
        else:
            if prev.exists():  # a stray previous-run/ that is not a run: check() refused foreign entries
                raise ConfigError(f"--out {self.path} holds {PREVIOUS}/, which is not a run of lhl-mujoco")
            prev.mkdir()
            for e in entries:
                os.replace(e, prev / e.name)
        self._moved_aside = True

    def _restore(self) -> None:
        """The new run wrote nothing: put the directory back as it was."""
        prev = self.path / PREVIOUS
        for name in (INCOMPLETE, JOURNAL, MANIFEST):
            (self.path / name).unlink(missing_ok=True)
        if self._moved_aside and prev.is_dir() and not any(e for e in self.path.iterdir() if e.name not in (LOCK, PREVIOUS)):
            for e in prev.iterdir():
                os.replace(e, self.path / e.name)
            prev.rmdir()
        self._moved_aside = False

    def _wrote_anything(self) -> bool:
        j = self.path / JOURNAL
        return j.is_file() and any(ln and (self.path / ln).exists() for ln in j.read_text().splitlines())

    def mark_incomplete(self, reason: str) -> None:
        """Say, in ``INCOMPLETE``, that the directory does not hold a complete run, and why.

        Parameters
        ----------
        reason : str
            Why, in words (it ends a sentence).
        """
        kept = (f"The {self.kind} this one replaces is kept, complete, in {PREVIOUS}/.\n"
                if (self.path / PREVIOUS).is_dir() else "")
        with atomic_path(self.path / INCOMPLETE) as tmp:
            tmp.write_text(f"This {self.kind} directory is incomplete: {reason}.\n"
                           "Files listed in manifest.json (if any) are complete; nothing else is guaranteed.\n"
                           f"{kept}Written by {GENERATOR} {__version__}.\n")

    # ----------------------------------------------------------------------------- writing
    def file(self, name: str) -> Path:
        """The final path of ``name`` (``'records/x.npz'`` is allowed); refuses names that escape.

        The name is entered in the directory's journal: the file is the run's own.

        Parameters
        ----------
        name : str
            A path relative to the run directory (``'records/x.npz'``); ``..``, absolute paths and the
            directory's own control files are refused.

        Returns
        -------
        pathlib.Path
        """
        rel = Path(name)
        if rel.is_absolute() or any(part in ("", ".", "..") for part in rel.parts):
            raise ConfigError(f"file name {name!r} would leave the run directory")
        for part in rel.parts:
            check_name(part, f"file name {name!r}")
        out = self.path / rel
        if not out.resolve().is_relative_to(self.path.resolve()) or rel.parts[0] == PREVIOUS or rel.as_posix() in _CONTROL:
            raise ConfigError(f"file name {name!r} would leave the run directory")
        if self._locked:
            _journal(out)
        return out

    @contextlib.contextmanager
    def atomic(self, name: str):
        """Yield a temporary path for ``name``; it is renamed into place when the block succeeds.

        Parameters
        ----------
        name : str
            A path relative to the run directory (``'records/x.npz'``); ``..``, absolute paths and the
            directory's own control files are refused.

        Yields
        ------
        pathlib.Path
            The temporary path to write.
        """
        with atomic_path(self.file(name)) as tmp:
            yield tmp

    def write_text(self, name: str, text: str) -> Path:
        """Write ``text`` to ``name`` atomically; returns the final path.

        Parameters
        ----------
        name : str
            A path relative to the run directory (``'records/x.npz'``); ``..``, absolute paths and the
            directory's own control files are refused.
        text : str
            The content.

        Returns
        -------
        pathlib.Path
        """
        with self.atomic(name) as tmp:
            tmp.write_text(text)
        return self.file(name)

    def write_json(self, name: str, obj) -> Path:
        """Write ``obj`` as strict JSON (no NaN) atomically; returns the final path.

        Parameters
        ----------
        name : str
            A path relative to the run directory (``'records/x.npz'``); ``..``, absolute paths and the
            directory's own control files are refused.
        obj : object
            JSON-able (see :func:`~lhl_mujoco.runs.record.jsonable`), with no NaN or infinity.

        Returns
        -------
        pathlib.Path
        """
        return self.write_text(name, json.dumps(obj, indent=2, allow_nan=False) + "\n")

    def remove(self, name: str) -> None:
        """Remove a file or folder of the run (e.g. the rollout checkpoints once the run is written).

        Parameters
        ----------
        name : str
            A path relative to the run directory (``'records/x.npz'``); ``..``, absolute paths and the
            directory's own control files are refused.
        """
        _remove(self.file(name))

    def finish(self, *, command: str = "", versions: dict | None = None, complete: bool = True, reason: str = "") -> Path:
        """Write the manifest last, then drop ``INCOMPLETE`` (if ``complete``) and the lock.

        A complete run also deletes ``previous-run/``, the run it replaced.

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
        if complete:  # the run is whole: the run it replaced and the rollouts kept for --resume go
            for name in (PREVIOUS, ROLLOUTS):
                _remove(self.path / name)
        files = {}
        for f in sorted(self.path.rglob("*")):
            rel = f.relative_to(self.path).as_posix()
            if (f.is_file() and rel not in _CONTROL and not _is_temporary(f.name) and not f.name.startswith(".")
                    and not rel.startswith(PREVIOUS + "/")):
                files[rel] = {"sha256": _sha256(f), "bytes": f.stat().st_size}
        manifest = {"generator": GENERATOR, "kind": self.kind, "complete": bool(complete), "command": command,
                    "versions": versions or {"lhl_mujoco": __version__}, "files": files}
        if not complete:
            manifest["incomplete_reason"] = reason
            self.mark_incomplete(reason or "interrupted")
        path = self._write_manifest(manifest)
        if complete:
            (self.path / INCOMPLETE).unlink(missing_ok=True)
            (self.path / JOURNAL).unlink(missing_ok=True)
        self.release()
        return path

    def _write_manifest(self, manifest: dict) -> Path:
        path = self.path / MANIFEST
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(manifest, indent=2, allow_nan=False) + "\n")
        return path

    def __enter__(self):
        return self

    def abandon(self) -> bool:
        """Give the directory back as it was, when this run wrote nothing into it (the old run
        back in place, a directory this run created removed) and release the lock.  Returns
        whether it could (False: something was written, nothing is changed)."""
        if not self._locked or self._wrote_anything() or self.resume:
            return False
        try:
            self._restore()
            if self._created:
                with contextlib.suppress(OSError):
                    (self.path / LOCK).unlink(missing_ok=True)
                    self.path.rmdir()
        finally:
            self.release()
        return True

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and self._locked:
            try:
                if self.abandon():  # nothing of the new run exists: the directory is as it was
                    pass
                else:
                    why = "interrupted (Ctrl-C)" if issubclass(exc_type, KeyboardInterrupt) else f"failed: {exc_type.__name__}: {exc}"
                    self.mark_incomplete(why)
            finally:
                self.release()
        return False


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    else:
        p.unlink(missing_ok=True)


# ----------------------------------------------------------------------------- verify
def verify(path) -> tuple[bool, list[str]]:
    """Check a run or sweep directory against its manifest.

    Parameters
    ----------
    path : str or os.PathLike
        The directory.

    Returns
    -------
    (bool, list of str)
        Whether it holds a complete run whose every file matches its SHA-256 and size, and one
        line per finding (missing, changed or unlisted files; why it is incomplete).

    Raises
    ------
    ConfigError
        Not a directory, or no manifest / ``INCOMPLETE`` of lhl-mujoco in it.
    """
    p = Path(path)
    if not p.is_dir():
        raise ConfigError(f"{p} is not a directory" if p.exists() else f"{p}: no such directory")
    st = inspect(p)
    if not st.is_ours:
        raise ConfigError(f"{p} is not a directory lhl-mujoco wrote: no manifest.json or INCOMPLETE of its own"
                          + (f" (it holds {_names(st.foreign)})" if st.foreign else " (it is empty)"))
    notes = []
    if (p / INCOMPLETE).is_file():
        notes.append(f"incomplete: {st.reason or 'INCOMPLETE is present'}")
    if (p / LOCK).is_file():
        with contextlib.suppress(OSError):
            fd = os.open(p / LOCK, os.O_RDONLY)
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                notes.append("in use: a run holds its lock now")
            finally:
                os.close(fd)
    man = st.manifest
    if man is None:
        notes.append("no manifest.json: the run never finished writing (killed?)")
        return False, notes
    if not man.get("complete"):
        notes.append(f"the manifest says incomplete: {man.get('incomplete_reason', '')}".rstrip(": "))
    for rel, info in sorted(man["files"].items()):
        f = p / rel
        if not f.is_file():
            notes.append(f"missing: {rel}")
        elif f.stat().st_size != info.get("bytes") or _sha256(f) != info.get("sha256"):
            notes.append(f"changed: {rel} (its SHA-256 no longer matches the manifest)")
    listed = set(man["files"])
    for f in sorted(p.rglob("*")):
        rel = f.relative_to(p).as_posix()
        if f.is_file() and rel not in listed and rel not in _CONTROL and not _is_temporary(f.name) and not rel.startswith(PREVIOUS + "/"):
            notes.append(f"not in the manifest: {rel}")
    ok = st.complete and not notes
    return ok, notes

