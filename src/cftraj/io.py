"""Atomic file output: write to a temporary name in the same folder, fsync, rename.

An interrupted job therefore never leaves a half-written file under the final name.
Renaming replaces whatever the final name pointed at, so only a regular file (or
nothing) is ever replaced: :func:`check_output_file` and :func:`check_output_folder`
refuse anything else before a command starts its work, and :func:`atomic_path` refuses
it again when it writes.  :func:`folder_lock` keeps two processes from writing one
output folder at once.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cftraj.errors import CftrajError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields a temporary path beside ``path``; on success it is fsynced and renamed
    onto ``path``, on any error it is removed."""
    path = Path(path)
    _refuse_non_regular(path)
    _make_folder(path.parent, path)
    # The writer's process id is in the name so that a later run can tell a file left
    # by a killed writer from one being written right now (remove_stale_temporaries).
    prefix = f".{path.name}.pid{os.getpid()}."
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        # mkstemp creates the file owner-only; the output gets a normal file's mode.
        os.chmod(tmp, 0o666 & ~_umask())
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _umask() -> int:
    """The process's umask (reading it means setting it, so it is set straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_TEMPORARY = re.compile(r"^\..+\.pid(\d+)\.[^.]*\.tmp$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        pass
    return True


def remove_stale_temporaries(folder: str | Path) -> list[Path]:
    """Delete the temporary files :func:`atomic_path` left under ``folder`` (at any
    depth) when their writer was killed, and return them.  A file whose writer is
    still running, and any file not named by :func:`atomic_path`, is left alone."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for p in folder.rglob(".*.tmp"):
        m = _TEMPORARY.match(p.name)
        if m is None or not p.is_file():
            continue
        if not _alive(int(m.group(1))):  # this process counts as alive too
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


#: The lock file :func:`folder_lock` holds inside the folder it guards.
LOCK_FILE = ".cftraj.lock"


def _lock_holder(path: Path) -> str:
    try:
        pid = path.read_text().strip()
    except OSError:
        return "another process"
    return f"process {pid}" if pid.isdigit() else "another process"


@contextmanager
def folder_lock(folder: str | Path, what: str = "the output") -> Iterator[Path]:
    """Hold ``folder`` for this process while the block runs: a second process (or a
    second holder in this one) asking for the same folder is refused with a
    :class:`CftrajError` naming the folder and the holder, instead of both writing
    into it.  The folder is created if it is missing; on leaving, the lock file is
    removed, and so is the folder if this call created it and nothing else was written
    there.  An advisory ``flock`` on :data:`LOCK_FILE`: the kernel drops it when the
    holder dies, so a killed run leaves no stale lock.  Where ``fcntl`` is missing (not
    POSIX) the block runs unguarded."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield Path(folder)
        return
    folder = Path(folder)
    created = not folder.exists()
    _make_folder(folder, folder)
    path = folder / LOCK_FILE
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise CftrajError(
                f"{folder}: {_lock_holder(path)} is already writing {what} here; wait for "
                "it to finish, or write to another folder"
            ) from None
        try:  # the holder before us may have removed the file between our open and lock
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield folder
    finally:
        path.unlink(missing_ok=True)  # before unlocking: a waiter then retries on a new file
        os.close(fd)
        if created:
            try:
                folder.rmdir()  # only if empty: nothing was written
            except OSError:
                pass


def write_json_atomic(path: str | Path, data: Any) -> None:
    """JSON (indented, trailing newline) written atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def _existing_parent(path: str | Path) -> Path:
    probe = Path(path).absolute().parent
    while not probe.exists():
        probe = probe.parent
    return probe


def check_writable(path: str | Path, need_bytes: int = 0, what: str = "the output") -> None:
    """Fail before the work, not after it, when ``path`` cannot be created or its disk
    lacks ``need_bytes`` free bytes (an estimate of what the work will write)."""
    probe = _existing_parent(path)
    if not os.access(probe, os.W_OK):
        raise CftrajError(f"{path}: output folder {probe} is not writable")
    _check_space(path, probe, need_bytes, what)


def _check_space(path: str | Path, folder: Path, need_bytes: int, what: str) -> None:
    if need_bytes > 0:
        free = shutil.disk_usage(folder).free
        if free < need_bytes:
            raise CftrajError(
                f"{path}: {what} needs about {_mb(need_bytes)} but only {_mb(free)} "
                f"are free on {folder}; free some space or choose another --out"
            )


def _mb(n: int) -> str:
    return f"{n / 1e6:,.0f} MB" if n >= 1e6 else f"{n / 1e3:,.0f} kB"


# -- output paths, checked before the work -------------------------------------------------


def _kind(mode: int) -> str:
    """What a file is, in words."""
    if stat.S_ISREG(mode):
        return "a file"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    return "not a regular file"


def _refuse_non_regular(path: Path) -> None:
    """An existing ``path`` that renaming would replace must be a regular file."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return  # nothing there (or a file on the way, which the folder check names)
    except OSError as exc:
        raise CftrajError(f"{path}: cannot inspect the output path: {exc.strerror}") from None
    if stat.S_ISREG(st.st_mode):
        return
    if stat.S_ISLNK(st.st_mode):
        raise CftrajError(
            f"{path}: is a symbolic link (to {os.readlink(path)}); refusing to replace it: "
            "give the path of the file itself, or another output path"
        )
    if stat.S_ISDIR(st.st_mode):
        raise CftrajError(f"{path}: is a folder; the output is a file: give a file path")
    raise CftrajError(
        f"{path}: is {_kind(st.st_mode)}, not a regular file; refusing to replace it "
        "(outputs are written to a new file and renamed onto the path)"
    )


def _make_folder(folder: Path, what: Path) -> None:
    """``folder`` and its parents created where missing; a file in the way is a
    :class:`CftrajError` naming ``what`` and that file."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise CftrajError(f"{what}: {_blocking_file(folder)} is a file, not a folder") from None


def _blocking_file(folder: Path) -> Path:
    """The first path from the root down to ``folder`` that exists but is no folder."""
    for p in [*reversed(folder.absolute().parents), folder.absolute()]:
        if p.exists() and not p.is_dir():
            return p
    return folder


def _nearest_folder(path: Path, what: Path) -> Path:
    """The nearest existing ancestor (or ``path`` itself) that must hold ``what``; a
    file on the way is an error naming it."""
    probe = path.absolute()
    while True:
        try:
            st = os.stat(probe)  # follows links: a link to a folder is a folder
        except (FileNotFoundError, NotADirectoryError):
            probe = probe.parent
            continue
        except OSError as exc:
            raise CftrajError(f"{what}: cannot inspect {probe}: {exc.strerror}") from None
        if not stat.S_ISDIR(st.st_mode):
            raise CftrajError(f"{what}: {probe} is {_kind(st.st_mode)}, not a folder")
        return probe


def _probe_writable(folder: Path, what: Path) -> None:
    """Create and delete a temporary file in ``folder``: the one test of writability
    that also holds for root, read-only mounts and /proc."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=f".probe.pid{os.getpid()}.", suffix=".tmp")
    except OSError as exc:
        raise CftrajError(f"{what}: cannot write in {folder}: {exc.strerror}") from None
    os.close(fd)
    os.unlink(name)


#: The most files of an input folder searched for a hard link of the output.
_MAX_LINK_SEARCH = 200_000


def _inode(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _is_within(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def _linked_inside(out: Path, folder: Path) -> Path | None:
    """A file in ``folder`` that is ``out`` under another name (a hard link), or None;
    only searched when ``out`` is a file with more than one link."""
    try:
        st = os.stat(out)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode) or st.st_nlink < 2:
        return None
    seen = 0
    for root, _dirs, files in os.walk(folder):
        for name in files:
            candidate = Path(root) / name
            if _inode(candidate) == (st.st_dev, st.st_ino):
                return candidate
            seen += 1
            if seen > _MAX_LINK_SEARCH:
                return None
    return None


def check_not_an_input(
    path: str | Path,
    inputs: Sequence[str | Path | None],
    what: str = "the output",
    *,
    inside: bool = True,
) -> None:
    """Refuse an output ``path`` that is, or (with ``inside``) is inside, one of
    ``inputs`` (files or folders the command reads: data, a run folder, a checkpoint),
    under any spelling: ``..``, symbolic links (both resolved) and hard links (the same
    file).  ``None`` entries are skipped.  An output folder (``inside=False``) may lie
    inside an input folder: its files are new ones beside the inputs, never in place of
    them.

    Raises:
        CftrajError: naming the output, the input and what writing there would do.
    """
    path = Path(path)
    out, node = os.path.realpath(path), _inode(path)
    for inp in inputs:
        if inp is None:
            continue
        src = Path(inp)
        real = os.path.realpath(src)
        same = node is not None and node == _inode(src)
        if same or out == real or (inside and _is_within(out, real)):
            noun = "folder" if src.is_dir() else "file"
            kind = "is" if same or out == real else "is inside"
            raise CftrajError(
                f"{path}: {kind} the input {noun} {inp}, which the command reads; writing "
                f"{what} there would replace what it reads: choose a path outside it"
            )
        if inside and src.is_dir() and (link := _linked_inside(path, src)) is not None:
            raise CftrajError(
                f"{path}: is a hard link of {link}, in the input folder {inp}; writing "
                f"{what} there would replace what it reads: choose another path"
            )


def check_output_file(
    path: str | Path,
    *,
    inputs: Sequence[str | Path | None] = (),
    need_bytes: int = 0,
    what: str = "the output",
) -> None:
    """Refuse, before any work, an output file path that would lose data or fail late.

    Refused: a path that exists and is not a regular file (a folder, FIFO, device,
    socket or symbolic link: renaming would replace it), a path that is or lies inside
    one of ``inputs`` (:func:`check_not_an_input`), a path with a file among its
    folders, a folder that cannot be written (tried with a temporary file), and a disk
    without ``need_bytes`` free.  Missing folders are fine: :func:`atomic_path` creates
    them.

    Raises:
        CftrajError: naming the path and what is wrong.
    """
    path = Path(path)
    _refuse_non_regular(path)
    check_not_an_input(path, inputs, what)
    folder = _nearest_folder(path.parent, path)
    _probe_writable(folder, path)
    _check_space(path, folder, need_bytes, what)


def check_output_folder(
    path: str | Path,
    need_bytes: int = 0,
    what: str = "the output",
    *,
    inputs: Sequence[str | Path | None] = (),
) -> None:
    """Refuse, before any work, an output folder that is a file (or a device...), that
    lies under a file, that is one of ``inputs`` (:func:`check_not_an_input`), or that
    cannot be written; and a disk without ``need_bytes`` free.  A missing folder is fine
    (the command creates it); nothing is created here.

    Raises:
        CftrajError: naming the path and what is wrong.
    """
    path = Path(path)
    check_not_an_input(path, inputs, what, inside=False)
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:
        raise CftrajError(f"{path}: cannot inspect the output folder: {exc.strerror}") from None
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise CftrajError(
            f"{path}: is {_kind(st.st_mode)}, not a folder; the output here is a folder "
            "(created if missing)"
        )
    folder = path if st is not None else _nearest_folder(path.parent, path)
    _probe_writable(folder, path)
    _check_space(path, folder, need_bytes, what)
