"""Files softgrasp writes: result folders, single files, scratch folders and locks.

Four rules hold for every command (README, "Reliability"):

* **Nothing outside the output.** A result *name* is one path component (:func:`check_name`); an
  output folder must be new, empty or an earlier softgrasp result (:func:`check_output_dir`): the
  current folder, its ancestors, the home folder and the root are refused, and so is a path under a
  regular file.
* **Never half-written.** A result folder is filled as a hidden sibling and put in place by one
  rename (:func:`atomic_directory`); an existing result is *swapped* out in the same instant
  (``renameat2(RENAME_EXCHANGE)`` on Linux, else rename aside and in) and only then deleted.
  Single files go through a temporary sibling and ``os.replace`` (:func:`write_atomic`).
* **Never delete what softgrasp did not create.** Every result folder carries the marker file
  :data:`MARKER`; only folders with it (or an empty folder) are replaced. Temporary names carry
  the creating process id, so stale ones (their process is gone) are recognised and removed on
  the next start (:func:`clean_stale`), and nothing else is ever removed.
* **One writer at a time per key.** :func:`file_lock` is an ``fcntl`` lock on a lock file: caches
  use it so that one process builds and the others wait and reuse.

Folders are created with the user's umask (``tempfile.mkdtemp`` alone gives mode 0700).
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError

#: File that marks a folder as a softgrasp result (JSON: tool, command, version).
MARKER = ".softgrasp-result"
#: A result name: letters, digits and _ . + = -, not starting with a symbol (no path separators).
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")
NAME_MAX = 120
#: Temporary siblings and scratch folders: ``.<name>.tmp-<pid>-<random>`` / ``softgrasp-<kind>-<pid>-<random>``.
_SIBLING = re.compile(r"^\..+\.(?:tmp|old)-(\d+)-[A-Za-z0-9_]+$")
_SCRATCH = re.compile(r"^softgrasp-[a-z]+-(\d+)-[A-Za-z0-9_]+$")


def umask() -> int:
    """The process umask (read without changing it for long)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _dir_mode() -> int:
    return 0o777 & ~umask()


def _file_mode() -> int:
    return 0o666 & ~umask()


# ------------------------------------------------------------------------------------------ names

def check_name(name: str, *, field: str, source: str | None = None) -> str:
    """``name`` as a result-folder name; InputError unless it is one safe path component."""
    if not isinstance(name, str) or not name:
        raise InputError("must not be empty", source=source, field=field)
    if len(name) > NAME_MAX:
        raise InputError(f"at most {NAME_MAX} characters, got {len(name)}", source=source, field=field)
    if not NAME_PATTERN.match(name) or name in (".", ".."):
        raise InputError(f"{name!r} is not a valid result name: letters, digits and _ . + = - only, not starting with "
                         "a symbol (no path separators or '..')", source=source, field=field)
    return name


def is_result_dir(path: Path) -> bool:
    """A folder softgrasp wrote (it holds :data:`MARKER`)."""
    return (Path(path) / MARKER).is_file()


def _is_empty_dir(path: Path) -> bool:
    try:
        return path.is_dir() and not any(path.iterdir())
    except OSError:
        return False


def check_parent_chain(path: Path, *, field: str, source: str | None = None) -> None:
    """Refuse a path whose existing ancestors include a regular file (it could never be created)."""
    for parent in [*reversed(Path(path).absolute().parents)]:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"{parent} is a file, so {path} cannot be created under it", source=source, field=field)


def check_output_dir(path, *, field: str, source: str | None = None) -> Path:
    """Validate a folder a command will (re)write as a whole; returns it as an absolute path.

    Accepted: a path that does not exist yet (its parents are created), an empty folder, or an
    earlier softgrasp result (it holds :data:`MARKER`). Refused with an InputError naming
    ``field``: an existing file, a path under a file, a non-empty folder softgrasp did not write,
    the current folder or one of its ancestors, the home folder and the filesystem root.
    """
    if path is None or str(path) == "":
        raise InputError("must not be empty", source=source, field=field)
    p = Path(os.path.abspath(Path(path).expanduser()))  # "new/.." must not create "new"
    check_parent_chain(p, field=field, source=source)
    resolved = Path(os.path.realpath(p))
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents or resolved == Path(resolved.anchor) or resolved == Path.home().resolve():
        raise InputError(f"{path} is the current folder, one of its parents, the home folder or the root: a command "
                         "replaces its output folder as a whole, so give a new folder", source=source, field=field)
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise InputError(f"{path} exists and is not a folder", source=source, field=field)
        if not (_is_empty_dir(p) or is_result_dir(p)):
            raise InputError(f"{path} exists and is not a softgrasp result (no {MARKER} in it): softgrasp replaces only "
                             "its own results; give a new or empty folder", source=source, field=field)
    return p


def check_output_root(path, *, field: str, source: str | None = None) -> Path:
    """A folder results are written *under* (``<root>/<name>/``): it may hold anything; it must not
    be a file or lie under one. Returns the absolute path."""
    if path is None or str(path) == "":
        raise InputError("must not be empty", source=source, field=field)
    p = Path(os.path.abspath(Path(path).expanduser()))  # "new/.." must not create "new"
    check_parent_chain(p, field=field, source=source)
    if p.exists() and not p.is_dir():
        raise InputError(f"{path} exists and is not a folder", source=source, field=field)
    return p


def check_output_file(path, *, field: str, source: str | None = None) -> Path:
    """A single output file: not a folder, not under a file. Returns the absolute path."""
    if path is None or str(path) == "":
        raise InputError("must not be empty", source=source, field=field)
    p = Path(os.path.abspath(Path(path).expanduser()))  # "new/.." must not create "new"
    check_parent_chain(p, field=field, source=source)
    if p.is_dir():
        raise InputError(f"{path} is a folder, not a file", source=source, field=field)
    return p


# ------------------------------------------------------------------------------------- processes

def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs. A zombie (exited, not yet reaped: an orphan under an init that
    does not reap, as in some containers) is gone: its files are stale."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True  # no /proc (not Linux): signal 0 said it exists
    return state != "Z"


def clean_stale(directory) -> list[Path]:
    """Remove the temporary siblings (``.<name>.tmp-<pid>-*``, ``.<name>.old-<pid>-*``) in ``directory``
    whose process is gone; returns what was removed. Nothing else is touched."""
    removed = []
    d = Path(directory)
    try:
        entries = list(d.iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = _SIBLING.match(entry.name)
        if m and int(m.group(1)) != os.getpid() and not pid_alive(int(m.group(1))):
            _remove(entry)
            removed.append(entry)
    return removed


def clean_stale_scratch(pids: set[int] | None = None) -> list[Path]:
    """Remove scratch folders ``softgrasp-<kind>-<pid>-*`` in the system temp folder whose process is
    gone (or, with ``pids``, of those processes once they are gone)."""
    removed = []
    root = Path(tempfile.gettempdir())
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = _SCRATCH.match(entry.name)
        if not m:
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or (pids is not None and pid not in pids) or pid_alive(pid):
            continue
        _remove(entry)
        removed.append(entry)
    return removed


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            path.unlink()
        except OSError:
            pass


def scratch_dir(kind: str) -> Path:
    """A new private scratch folder ``softgrasp-<kind>-<pid>-*`` in the system temp folder (the
    caller removes it; if the process dies, the next start does)."""
    return Path(tempfile.mkdtemp(prefix=f"softgrasp-{kind}-{os.getpid()}-"))


@contextmanager
def scratch(kind: str):
    """Context manager around :func:`scratch_dir` that always removes the folder."""
    path = scratch_dir(kind)
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


# ------------------------------------------------------------------------------------ atomic swap

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False when the call is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(str(a)), _AT_FDCWD, os.fsencode(str(b)), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _sibling(target: Path, kind: str) -> str:
    return f".{target.name}.{kind}-{os.getpid()}-"


def _install_dir(tmp: Path, target: Path) -> None:
    """Put the filled folder ``tmp`` at ``target``, replacing an earlier result in one step."""
    try:
        os.rename(tmp, target)  # target absent or an empty folder
        return
    except OSError as exc:
        if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
            raise
    if not is_result_dir(target):
        # appeared meanwhile and is not ours: leave it, keep the new result beside it
        raise InputError(f"{target} was created by something else while softgrasp was writing; the new result is "
                         f"kept in {tmp}", field=str(target))
    if _exchange(tmp, target):
        shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the previous result
        return
    old = Path(tempfile.mkdtemp(prefix=_sibling(target, "old"), dir=target.parent))
    os.rmdir(old)
    os.rename(target, old)
    try:
        os.rename(tmp, target)
    except OSError:
        os.rename(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def atomic_directory(out_dir, *, field: str = "--out", source: str | None = None, command: str = ""):
    """Yield a hidden temporary sibling of ``out_dir`` to fill; on success it becomes ``out_dir``
    (an earlier result is swapped out and deleted), on any error or interrupt it is removed and
    ``out_dir`` is left as it was. ``out_dir`` is checked first (:func:`check_output_dir`)."""
    out = check_output_dir(out_dir, field=field, source=source)
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(out.parent)
    tmp = Path(tempfile.mkdtemp(prefix=_sibling(out, "tmp"), dir=out.parent))
    os.chmod(tmp, _dir_mode())
    try:
        yield tmp
        from . import __version__

        (tmp / MARKER).write_text(json.dumps({"tool": "softgrasp", "command": command, "version": __version__}) + "\n")
        _install_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextmanager
def atomic_file(path):
    """Yield a temporary sibling path to write ``path`` with any writer; replaced in one step."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_sibling(path, "tmp"), dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_atomic(path, data: bytes | str) -> Path:
    """Write one file through a temporary sibling and ``os.replace`` (never half-written)."""
    with atomic_file(path) as tmp:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    return Path(path)


def copy_atomic(src, dst) -> Path:
    """Copy a file to ``dst`` through a temporary sibling (readers never see a partial copy)."""
    with atomic_file(dst) as tmp:
        shutil.copyfile(src, tmp)
    return Path(dst)


# ------------------------------------------------------------------------------------------ locks

@contextmanager
def file_lock(path):
    """An exclusive ``fcntl`` lock on ``path`` (created if needed), held for the ``with`` block.
    Released by the kernel if the process dies."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, _file_mode())
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


# ------------------------------------------------------------------------------------ OS errors

def describe_os_error(exc: OSError) -> str:
    """One line for a failed file operation, naming the file."""
    where = exc.filename if exc.filename is not None else ""
    if exc.filename2:
        where = f"{where} -> {exc.filename2}"
    if exc.errno == errno.ENOSPC:
        what = "no space left on the device"
    elif exc.errno == errno.EDQUOT:
        what = "disk quota exceeded"
    elif exc.errno in (errno.EACCES, errno.EPERM):
        what = "permission denied"
    elif exc.errno == errno.EROFS:
        what = "read-only file system"
    elif exc.errno == errno.ENOTDIR:
        what = "a part of the path is a file, not a folder"
    elif exc.errno == errno.EISDIR:
        what = "is a folder, not a file"
    else:
        what = exc.strerror or str(exc)
    return f"{where}: {what}" if where else what
