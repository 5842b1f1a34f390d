"""Safe file output: every file sphnet writes appears whole or not at all, the files of one scan or one
epoch appear together, one run at a time writes a folder, and nothing of ours stays half-written.

* :func:`atomic_open`: write a temporary beside the target, fsync, rename it onto the target.
* :func:`atomic_files`: several files of one folder committed as a unit. Each is written to its own
  temporary; the commit then writes a journal (the list of renames), renames, and deletes the journal, with
  SIGINT / SIGTERM held back meanwhile. A process killed during the renames leaves the journal, and
  :func:`recover_folder` finishes the renames (every temporary was complete before the journal existed).
* :func:`recover_folder`: finish left journals, then delete the temporaries of processes that are gone.
* :func:`folder_lock`: an exclusive ``flock`` on ``FOLDER/.sphnet``; a second run is refused
  (:class:`~sphnet.errors.OutputError`). The file stays as the mark of a folder sphnet writes
  (:func:`sphnet.inference.find_scans` does not take the files below such a folder as scans).
* :func:`check_output_folder` / :func:`check_output_file`: refuse an output that cannot be created or
  written before any work is done.

Temporaries are named ``.<name>.<pid>-<8 hex>.tmp`` and journals ``.sphnet-commit.<pid>-<8 hex>.json``.
An ``OSError`` of writing (full disk, read-only file system, no permission, a file where a folder is
expected) becomes an :class:`~sphnet.errors.OutputError` naming the file.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sphnet.errors import OutputError

__all__ = [
    "FOLDER_MARK",
    "AtomicFiles",
    "FolderLock",
    "atomic_files",
    "atomic_open",
    "check_output_file",
    "check_output_folder",
    "folder_lock",
    "recover_folder",
]

#: The lock and mark file of a folder sphnet writes (segment outputs, training runs).
FOLDER_MARK = ".sphnet"

_TEMPORARY = re.compile(r"^\..+\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp$")
_OLD_TEMPORARY = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")  # tempfile.mkstemp names of sphnet <= 0.x
_JOURNAL = re.compile(r"^\.sphnet-commit\.(?P<pid>\d+)-[0-9a-f]{8}\.json$")

_REASONS = {
    errno.ENOSPC: "no space left on the device (disk full)",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "is a folder, expected a file name",
    errno.EEXIST: "a part of the path is a file, not a folder",
    errno.EFBIG: "file too large for the file system",
    errno.EIO: "input/output error of the device",
    errno.ENAMETOOLONG: "file name too long",
}


def _reason(err: OSError) -> str:
    return _REASONS.get(err.errno or 0, err.strerror or type(err).__name__)


def _temporary(target: Path) -> Path:
    return target.with_name(f".{target.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")


def _output_error(err: OSError, target: Path) -> OutputError:
    return OutputError(target, f"cannot be written: {_reason(err)}")


def _ours(err: OSError, *paths: Path) -> bool:
    """The error is about one of ``paths`` (or names no file: a write or fsync of an open file)."""
    return err.filename is None or any(os.fspath(err.filename) == os.fspath(p) for p in paths)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside ``path`` and rename it onto ``path`` when the block succeeds.

    On an exception or interruption the temporary is removed and ``path`` keeps its old content (if any):
    the guard is entered before the temporary exists. Parent folders are created. Permissions are those
    an ordinary ``open()`` gives (0666 less the umask).

    Raises:
        OutputError: the file or its folder cannot be written (naming ``path`` and why: disk full,
            read-only file system, permission denied, a file where a folder is expected, ...).
    """
    if "w" not in mode:
        raise ValueError(f"atomic_open needs a write mode, got {mode!r}")
    target = Path(path)
    tmp = _temporary(target)
    fd = -1
    try:
        if target.is_dir():
            raise OutputError(target, "is a folder, expected a file name")
        target.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
        with os.fdopen(fd, mode) as fh:
            fd = -1  # closed by the file object from here on
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as err:
        if fd >= 0:
            os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError) and _ours(err, tmp, target, *target.parents):
            raise _output_error(err, target) from None
        raise


class AtomicFiles:
    """Files of one folder committed together (:func:`atomic_files`): write each to :meth:`temporary`
    (or :meth:`open`), name files to delete with :meth:`remove`; :meth:`commit` puts all in place."""

    def __init__(self) -> None:
        self.folder: Path | None = None
        self._renames: list[tuple[Path, Path]] = []
        self._removals: list[Path] = []

    def _in_folder(self, target: Path) -> None:
        if self.folder is None:
            self.folder = target.parent
        elif target.parent != self.folder:
            raise ValueError(f"atomic_files: {target} is not in {self.folder}; one folder per commit")

    def temporary(self, path: str | os.PathLike[str]) -> Path:
        """Where to write ``path`` (a hidden temporary beside it, renamed onto it by :meth:`commit`)."""
        target = Path(path)
        self._in_folder(target)
        tmp = _temporary(target)
        self._renames.append((tmp, target))
        return tmp

    def open(self, path: str | os.PathLike[str], mode: str = "wb") -> contextlib.AbstractContextManager[IO]:
        """:func:`atomic_open` of the temporary of ``path``."""
        return atomic_open(self.temporary(path), mode)

    def remove(self, path: str | os.PathLike[str]) -> None:
        """Delete ``path`` (if it exists) in the same commit: an output this commit replaces by nothing."""
        target = Path(path)
        self._in_folder(target)
        self._removals.append(target)

    def named(self, err: OutputError) -> OutputError:
        """``err`` naming the target instead of its temporary (or the folder instead of the journal)."""
        targets = {str(tmp): target for tmp, target in self._renames}
        if err.path in targets:
            return OutputError(targets[err.path], err.problem)
        if _JOURNAL.match(Path(err.path).name) and self.folder is not None:
            return OutputError(self.folder, err.problem)
        return err

    def discard(self) -> None:
        """Delete the temporaries written so far (nothing is committed)."""
        for tmp, _ in self._renames:
            with contextlib.suppress(OSError):
                os.unlink(tmp)

    def commit(self) -> None:
        """Journal, rename every temporary onto its target, delete the removed files, delete the journal.

        A temporary that was never written is an error (nothing is committed). Once the journal exists, an
        interruption leaves it for :func:`recover_folder`; SIGINT and SIGTERM wait until the end.
        """
        if self.folder is None:
            return
        missing = [str(target) for tmp, target in self._renames if not tmp.is_file()]
        if missing:
            self.discard()
            raise ValueError(f"atomic_files: nothing was written for {', '.join(missing)}")
        folders = [target for _, target in self._renames if target.is_dir()]
        if folders:
            self.discard()
            raise OutputError(folders[0], "is a folder, expected a file name")
        journal = self.folder / f".sphnet-commit.{os.getpid()}-{secrets.token_hex(4)}.json"
        entry = {
            "renames": [[tmp.name, target.name] for tmp, target in self._renames],
            "removals": [target.name for target in self._removals],
        }
        try:
            with atomic_open(journal, "w") as fh:
                json.dump(entry, fh)
        except BaseException:
            self.discard()
            raise
        with _signals_held():
            try:
                _replay(self.folder, entry)
                _fsync_folder(self.folder)
                os.unlink(journal)
            except OSError as err:  # the journal stays: recover_folder finishes the commit
                raise _output_error(err, Path(err.filename2 or err.filename or self.folder)) from None


@contextlib.contextmanager
def atomic_files() -> Iterator[AtomicFiles]:
    """Commit several files of one folder as a unit: all of them appear, or none.

    ``with atomic_files() as files: write_x(files.temporary(folder / "a.x")); ...`` -- on an exception in
    the block every temporary is deleted and the targets keep their old content.
    """
    files = AtomicFiles()
    try:
        yield files
    except OutputError as err:
        files.discard()
        raise files.named(err) from None
    except BaseException:
        files.discard()
        raise
    try:
        files.commit()
    except OutputError as err:
        raise files.named(err) from None


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM that arrive in the block are handled after it. Python runs signal handlers in
    the main thread only, so a commit in another thread is not interrupted by them in the first place."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    before = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if handler is not None:  # None: installed outside Python, cannot be put back
            before[sig] = handler
            signal.signal(sig, lambda signum, _frame: received.append(signum))
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)
        for sig in received:
            signal.raise_signal(sig)


def _replay(folder: Path, entry: dict) -> None:
    """The renames and removals of a journal entry; those already done are skipped."""
    for tmp_name, name in entry["renames"]:
        tmp = folder / tmp_name
        if tmp.exists():
            os.replace(tmp, folder / name)
    for name in entry["removals"]:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(folder / name)


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):  # some file systems cannot fsync a folder
            os.fsync(fd)
    finally:
        os.close(fd)


def _gone(pid: int) -> bool:
    """The process ``pid`` no longer runs (this process counts as gone: it is not writing here now)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # exists, another user's
        return False
    return False


def recover_folder(folder: str | os.PathLike[str], *, recursive: bool = False) -> list[Path]:
    """Finish the commits of :func:`atomic_files` that a killed process left half done, then delete the
    temporaries of processes that are gone; returns the temporaries deleted.

    Call it while holding the folder's :func:`folder_lock` (no other run of ours writes there then).
    """
    root = Path(folder)
    if not root.is_dir():
        return []
    folders = [root] if not recursive else [Path(d) for d, _, _ in os.walk(root, followlinks=False)]
    removed: list[Path] = []
    for here in folders:
        for name in _names(here):
            match = _JOURNAL.match(name)
            if match and _gone(int(match["pid"])):
                try:
                    entry = json.loads((here / name).read_text(encoding="utf-8"))
                    _replay(here, entry)
                except (OSError, ValueError, KeyError, TypeError):
                    pass  # unreadable journal: its temporaries go below, the targets stay as they are
                with contextlib.suppress(OSError):
                    os.unlink(here / name)
        for name in _names(here):
            match = _TEMPORARY.match(name)
            if (match and _gone(int(match["pid"]))) or _OLD_TEMPORARY.match(name):
                with contextlib.suppress(OSError):
                    os.unlink(here / name)
                    removed.append(here / name)
    return removed


def _names(folder: Path) -> list[str]:
    try:
        return sorted(os.listdir(folder))
    except OSError:
        return []


def check_output_folder(path: str | os.PathLike[str]) -> Path:
    """Refuse an output folder that cannot be created or written, without creating anything.

    Raises:
        OutputError: ``path`` is a file, a part of it is a file, or the folder (or its nearest existing
            parent) is not writable (permission, read-only file system).
    """
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise OutputError(target, "exists and is not a folder")
    existing = target
    while not existing.exists():
        if existing.is_symlink():
            raise OutputError(target, f"cannot be created: {existing} is a broken symbolic link")
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise OutputError(target, f"cannot be created: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        why = "read-only file system" if _read_only(existing) else "permission denied"
        raise OutputError(target, f"cannot be written: {why} ({existing})")
    if existing == target:
        probe = _temporary(target / "write-probe")
        try:
            os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            os.unlink(probe)
        except OSError as err:
            raise _output_error(err, target) from None
    return target


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """:func:`check_output_folder` of the parent, and ``path`` itself must not be a folder."""
    target = Path(path)
    if target.is_dir():
        raise OutputError(target, "is a folder, expected a file name")
    check_output_folder(target.parent)
    return target


def _read_only(folder: Path) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (AttributeError, OSError):
        return False


class FolderLock:
    """The lock :func:`folder_lock` holds; :meth:`keep` once the run has written something."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.kept = False

    def keep(self) -> None:
        """Leave the mark file when the lock ends: the folder holds this run's output."""
        self.kept = True


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike[str], what: str) -> Iterator[FolderLock]:
    """Hold an exclusive lock on ``folder`` (created) while the block runs; ``what`` names the holder
    (e.g. ``"sphnet segment"``) in the refusal another run gets. The lock ends with the process, however
    it ends. The mark file ``FOLDER/.sphnet`` stays when it was there before or the run called
    :meth:`FolderLock.keep`; else it goes, and so does the folder when the lock created it and it is empty.

    Raises:
        OutputError: another process holds the lock, or the folder cannot be written.
    """
    import fcntl

    target = Path(folder)
    mark = target / FOLDER_MARK
    created = not target.exists()
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _output_error(err, target) from None
    while True:
        marked = mark.exists()
        try:
            fd = os.open(mark, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as err:
            raise _output_error(err, target) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another sphnet run"
            os.close(fd)
            raise OutputError(
                target,
                f"{holder} is writing to this folder; wait until it ends or choose another output folder",
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(mark).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder before us removed the mark between our open and our lock: again
    lock = FolderLock(target)
    lock.kept = marked
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{what} (pid {os.getpid()})\n".encode(), 0)
        yield lock
    finally:
        try:
            if not lock.kept:  # this run wrote nothing here: leave no trace
                os.unlink(mark)
                if created and not _names(target):
                    os.rmdir(target)
        except OSError:
            pass
        finally:
            os.close(fd)


def yaml_problem(err: Exception) -> str:
    """What a YAML parser error (``yaml.YAMLError``) found and where, on one line: ``line L, column C:
    problem (context)`` with 1-based positions when the parser gives them, else its first line."""
    problem = getattr(err, "problem", None)
    mark = getattr(err, "problem_mark", None)
    if problem is None:
        lines = str(err).strip().splitlines()
        return lines[0] if lines else type(err).__name__
    context = getattr(err, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return f"{where}{problem}" + (f" ({context})" if context else "")
