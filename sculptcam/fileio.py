"""Atomic output: write to a temporary file in the same folder, then rename.

A failed run therefore never leaves a half-written artifact or program. Also
here: the checks that an output folder or file can be written (`check_folder`,
`check_file`, before any computation), the advisory lock a command holds on
the folder it writes into (`FolderLock`), and `read_npz`, which reads an
``.npz`` artifact or says in one line why it cannot.
"""

from __future__ import annotations

import errno
import fcntl
import io
import json
import logging
import os
import re
import shutil
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parents created). Returns the path.

    The file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text(path, text: str) -> Path:
    """Write UTF-8 text atomically, with Unix newlines."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path, data) -> Path:
    """Write JSON atomically: sorted keys, 2-space indent, trailing newline (deterministic)."""
    return write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


#: zlib level of the ``.npz`` artifacts (`write_npz`)
COMPRESS_LEVEL = 1


def write_npz(path, **arrays) -> Path:
    """Write a compressed ``.npz`` atomically, byte-identical for equal arrays.

    ``numpy.savez_compressed`` stamps the current time into each zip member, so
    the members are written here with a fixed timestamp instead; ``numpy.load``
    reads the result as usual.
    """
    buffer = io.BytesIO()
    # Level 1 (each member's, `writestr`: a ZipInfo member ignores the archive's):
    # the chair seat's amap.npz deflates in 0.5 s to 9.8 MB instead of 1.6 s to
    # 5.6 MB (level 6), on the run's critical path.
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
            archive.writestr(info, member.getvalue(), compresslevel=COMPRESS_LEVEL)
    return write_bytes(path, buffer.getvalue())


#: `write_bytes`'s temporary files: ``.NAME.`` + mkstemp's 8 characters + ``.tmp``
_TEMP_FILE = re.compile(r"\..+\.[a-z0-9_]{8}\.tmp")
#: the lock file every command that writes into a folder holds (`FolderLock`)
LOCK_NAME = ".sculptcam.lock"
#: prefixes of the temporary entries writers leave only when killed: `write_bytes`'s
#: ``.NAME.*.tmp`` files and the run's ``.pictures-*`` staging folders
STALE_PREFIXES = (".pictures-",)


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _folder_problem(folder: Path, create: bool, noun: str) -> str | None:
    """Why ``folder`` cannot be written into (phrased with ``noun``), or None."""
    probe_in = folder
    if create:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            return f"cannot create {noun}: a file is in its place"
        except OSError as exc:
            return f"cannot create {noun}: {_reason(exc)}"
    else:
        while not probe_in.exists() and probe_in.parent != probe_in:
            probe_in = probe_in.parent
    if not probe_in.is_dir():
        where = "in its place" if probe_in == folder else f"in its path ({probe_in})"
        return f"cannot use {noun}: a file is {where}"
    try:  # as root, os.access says yes to a read-only or immutable folder: try it
        fd, probe = tempfile.mkstemp(prefix=".sculptcam-probe.", dir=probe_in)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"cannot write into {noun}: {_reason(exc)}"
    return None


def check_folder(folder, create: bool = True) -> Path:
    """Create ``folder`` if needed and check a file can be written into it.

    With ``create=False`` nothing is created: a missing folder is checked by the
    nearest folder above it that exists (a file there, or in the folder's own
    place, is refused).

    Raises
    ------
    InputError
        Naming the folder: a regular file in its place or in its path, no
        permission, a read-only or immutable folder, a full disk.
    """
    folder = Path(folder)
    problem = _folder_problem(folder, create, "the output folder")
    if problem is not None:
        raise InputError(problem, folder)
    return folder


def check_file(path) -> Path:
    """Check an output file can be written: its folder (created if needed, as in
    `check_folder`), and the file itself if it exists (a file, not a folder).

    Raises
    ------
    InputError
        Naming the file.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError("cannot write: a folder is in its place", path)
    problem = _folder_problem(path.parent, True, "its folder")
    if problem is not None:
        raise InputError(problem, path)
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError("cannot write: permission denied", path)
    return path


class FolderLock:
    """An advisory lock on an output folder: ``fcntl.flock`` on ``FOLDER/.sculptcam.lock``,
    held from `acquire` to `release` (or the process's end).

    A second command that would write into the same folder refuses at once
    (`InputError` naming the lock file and the pid that holds it) instead of
    mixing its files with the first one's. Taking the lock also removes what
    writers killed mid-write leave behind (`remove_stale`): no other command
    can be writing there then. The lock file stays in the folder.
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd = None

    def acquire(self) -> FolderLock:
        """Take the lock (the folder must exist: `check_folder`)."""
        if self._fd is not None:
            return self
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise InputError(f"cannot create the lock file: {_reason(exc)}", self.path) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            os.close(fd)
            if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                # a file system without locks (some network mounts): go on unlocked
                logging.getLogger("sculptcam").warning(
                    "%s: cannot lock (%s); going on without the lock", self.path, _reason(exc)
                )
                return self
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise InputError(f"cannot lock: {_reason(exc)}", self.path) from exc
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise InputError(
                f"another sculptcam command{who} is writing into {self.folder}; wait for it "
                "to end or give another output folder",
                self.path,
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        remove_stale(self.folder)
        return self

    def release(self) -> None:
        """Let the lock go (closing the file releases it)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def remove_stale(folder) -> list[str]:
    """Remove the temporary entries a killed writer left in ``folder`` (`STALE_PREFIXES`
    folders, `write_bytes`'s ``.NAME.*.tmp`` files); call it only under the folder's
    lock. Returns their names."""
    gone = []
    for entry in Path(folder).iterdir():
        name = entry.name
        if name.startswith(STALE_PREFIXES) and entry.is_dir():
            shutil.rmtree(entry, ignore_errors=True)
        elif _TEMP_FILE.fullmatch(name) and entry.is_file():
            entry.unlink(missing_ok=True)
        else:
            continue
        gone.append(name)
    return gone


#: what reading a damaged ``.npz`` raises: a truncated or empty file (EOFError,
#: BadZipFile), a flipped bit in a deflated member (zlib.error), a member that is not
#: an array of the expected dtype (ValueError), a missing member (KeyError), a damaged
#: header that asks for an impossible array (MemoryError)
NPZ_READ_ERRORS = (
    OSError, EOFError, KeyError, ValueError, MemoryError, zipfile.BadZipFile, zlib.error,
)  # fmt: skip


def read_npz(path, names) -> dict:
    """The members ``names`` of an ``.npz`` file as arrays (pickles refused).

    Raises
    ------
    InputError
        Naming the file and why it cannot be read (`NPZ_READ_ERRORS`).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: np.asarray(data[name]) for name in names}
    except NPZ_READ_ERRORS as exc:
        text = " ".join(str(exc).split()) or "empty"
        raise InputError(f"cannot read ({type(exc).__name__}: {text})", path) from exc
