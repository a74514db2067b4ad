"""Paths from users and from files: reading only regular files, confining names to a folder,
and writing outputs all together or not at all, never through a symbolic link."""
from __future__ import annotations

import errno
import hashlib
import os
import re
import secrets
import stat
from collections.abc import Iterable, Mapping
from pathlib import Path

from .errors import RawkError

# The longest file name Linux (and most file systems) allow, in bytes.
NAME_MAX = 255
_TEMP_PREFIX = ".rawk-"
_TEMP_RE = re.compile(r"^\.rawk-(\d+)-[0-9a-f]{8}\.(?:tmp|old)$")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def show(text: object, limit: int = 120) -> str:
    """``text`` for a one-line message: control characters escaped, long values shortened."""
    s = _CONTROL.sub(lambda m: repr(m.group())[1:-1], str(text))
    s = s.encode("utf-8", "backslashreplace").decode("utf-8")   # lone surrogates
    return s if len(s) <= limit else s[: limit - 20] + "..." + s[-17:]


def check_text(path: str | os.PathLike, what: str, error=RawkError) -> str:
    """``path`` as a string the OS can take: no NUL, nothing that is not a file name."""
    text = os.fspath(path)
    if not isinstance(text, str):
        text = os.fsdecode(text)
    if "\0" in text:
        raise error(f"{what} {show(text)}: expected a file name, found a NUL character")
    try:
        os.fsencode(text)
    except UnicodeEncodeError:
        raise error(f"{what} {show(text)}: expected a file name, found characters that are "
                    "not text (a lone surrogate)") from None
    return text


def _kind(mode: int) -> str:
    return ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "a symbolic link" if stat.S_ISLNK(mode)
            else "a special file")


def open_regular(path: str | os.PathLike, what: str, limit: int, error=RawkError):
    """A binary file object of a regular file of at most ``limit`` bytes. FIFOs, devices and
    folders are refused at once (opened non-blocking, checked before any read), so nothing
    hangs and nothing unbounded is read."""
    text = check_text(path, what, error)
    try:
        fd = os.open(text, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise error(f"{show(text)}: no such {what}") from None
    except OSError as e:
        raise error(f"{show(text)}: cannot read {what} ({e.strerror or e})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{show(text)}: expected a regular file as {what}, found {_kind(st.st_mode)}")
        if st.st_size > limit:
            raise error(f"{show(text)}: {what} is {st.st_size / 2**20:.1f} MiB, expected at most "
                        f"{limit / 2**20:g} MiB")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: str | os.PathLike, what: str, limit: int, error=RawkError) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (see :func:`open_regular`)."""
    with open_regular(path, what, limit, error) as f:
        try:
            data = f.read(limit + 1)   # a file that grows while read is still bounded
        except OSError as e:
            raise error(f"{show(path)}: cannot read {what} ({e.strerror or e})") from None
    if len(data) > limit:
        raise error(f"{show(path)}: {what} is larger than {limit / 2**20:g} MiB")
    return data


def check_regular(path: str | os.PathLike, what: str, error=RawkError) -> None:
    """Refuse a path that is not an existing regular file (before a library opens it)."""
    text = check_text(path, what, error)
    try:
        st = os.stat(text)
    except FileNotFoundError:
        raise error(f"{show(text)}: no such {what}") from None
    except OSError as e:
        raise error(f"{show(text)}: cannot read {what} ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{show(text)}: expected a regular file as {what}, found {_kind(st.st_mode)}")


def _real(path: str) -> str:
    """The absolute path with every symbolic link of its existing part resolved."""
    return os.path.realpath(os.path.abspath(path))


def confined(path: str | os.PathLike, root: str | os.PathLike, what: str, error=RawkError) -> str:
    """``path`` (relative to the working directory) resolved, symlinks followed, which must lie
    inside ``root``; the message does not tell whether the file exists."""
    text = check_text(path, what, error)
    real, top = _real(text), _real(os.fspath(root))
    if real != top and not real.startswith(top.rstrip(os.sep) + os.sep):
        raise error(f"{what} {show(text)}: expected a path inside the root folder {show(top)}")
    return real


class OutputPlan:
    """The files one command (or one batch) writes, resolved and checked before rendering.

    Each output resolves, symlinks followed, to a real path; with ``root``, that path must be
    inside ``root`` (resolved the same way). An output may only replace a regular file, no
    two outputs may name one file, and no output may be the folder of another."""

    def __init__(self, root: str | os.PathLike | None = None) -> None:
        self.root = None if root is None else _real(check_text(root, "output folder"))
        self._prefix = None if root is None else self.root.rstrip("/") + "/"
        self.files: dict[str, str] = {}     # real path -> who named it
        self.folders: dict[str, str] = {}   # real folder of some output -> who named that output
        self._parents: dict[str, str] = {}  # user folder -> its real path (batches repeat them)

    def add(self, path: str | os.PathLike, who: str, label: str | None = None,
            normal: bool = False) -> str:
        """The real path of output ``path``, which ``who`` writes (messages start with
        ``label``, default ``who``). ``normal``: the caller checked that ``path`` is a
        relative path of names (no NUL, no '', '.' or '..' parts)."""
        label = label or who
        text = path if type(path) is str else os.fspath(path)
        if not normal:
            try:
                if type(text) is not str or "\0" in text:
                    raise ValueError
                os.fsencode(text)
            except (ValueError, UnicodeEncodeError):
                check_text(path, label)   # raises the message
                raise
        if self.root is not None and not text.startswith("/"):
            if not normal and any(p in ("", ".", "..") for p in text.split("/")):
                head, name = os.path.split(os.path.abspath(self._prefix + text))
            else:   # normal already: spare abspath's cost (a batch has 100,000 of these)
                rel, _, name = text.rpartition("/")
                head = self._prefix + rel if rel else self.root
        else:
            head, name = os.path.split(os.path.abspath(text))
        if not name or name in (".", ".."):
            raise RawkError(f"{label}: {show(path)}: expected a file name")
        if len(name) * 4 > NAME_MAX and len(os.fsencode(name)) > NAME_MAX:
            raise RawkError(f"{label}: {show(path)}: the file name is longer than {NAME_MAX} bytes")
        known = self._parents.get(head)
        if known is None:
            known = self._parents[head] = self._folder(head, path, label)
        folder, exists = known
        real = folder + "/" + name if folder != "/" else "/" + name
        if self.root is not None and not real.startswith(self._prefix):
            raise RawkError(f"{label}: {show(path)}: resolves to {show(real)}, outside the output "
                            f"folder {show(self.root)} (a symbolic link leads out of it)")
        if real in self.files:
            raise RawkError(f"{label}: {show(path)} is also written by {self.files[real]}")
        if real in self.folders:
            raise RawkError(f"{label}: {show(path)} is a folder of what {self.folders[real]} writes")
        try:
            # In a folder that does not exist yet there is nothing to replace.
            st = os.lstat(real) if exists else None
        except FileNotFoundError:
            st = None
        except OSError as e:
            raise RawkError(f"{label}: {show(path)}: cannot write ({e.strerror or e})") from None
        if st is not None:
            if not stat.S_ISREG(st.st_mode):
                raise RawkError(f"{label}: {show(path)}: expected a regular file to replace, found "
                                f"{_kind(st.st_mode)}")
        up = folder
        while up not in self.folders:   # every folder above it, up to one seen already
            if up in self.files:
                raise RawkError(f"{label}: {show(path)}: its folder {show(up)} is written by "
                                f"{self.files[up]}")
            self.folders[up] = who
            parent = os.path.dirname(up)
            if parent == up:
                break
            up = parent
        self.files[real] = who
        return real

    def _folder(self, head: str, path, who: str) -> tuple[str, bool]:
        """The real path of an output's folder, and whether it exists."""
        folder = _real(head)
        # The part that exists must be folders; what is missing is created when writing.
        probe = folder
        while True:
            try:
                st = os.stat(probe)
            except FileNotFoundError:
                parent = os.path.dirname(probe)
                if parent == probe:
                    break
                probe = parent
                continue
            except OSError as e:
                raise RawkError(f"{who}: {show(path)}: cannot write ({e.strerror or e})") from None
            if not stat.S_ISDIR(st.st_mode):
                raise RawkError(f"{who}: {show(path)}: {show(probe)} is {_kind(st.st_mode)}, "
                                "not a folder")
            break
        return folder, probe == folder


def _temp_name() -> str:
    # Short and fixed: it fits whatever name the output has; the pid lets a later run tell
    # an abandoned temporary from one a running writer still owns.
    return f"{_TEMP_PREFIX}{os.getpid()}-{secrets.token_hex(4)}.tmp"


# O_PATH: a folder one may enter but not list (mode 711) can still be walked through.
_DIR_FLAGS = getattr(os, "O_PATH", os.O_RDONLY) | os.O_DIRECTORY | os.O_CLOEXEC


def _open_folder(real: str, created: list[tuple[int, str, str]], fds: list[int]) -> int:
    """A descriptor of the folder ``real`` (resolved: no symbolic links), walked from / one
    component at a time without following links, creating what is missing."""
    fd = os.open("/", _DIR_FLAGS)
    fds.append(fd)
    for part in [p for p in real.split(os.sep) if p]:
        try:
            os.mkdir(part, 0o777, dir_fd=fd)
            created.append((fd, part, real))
        except FileExistsError:
            pass
        try:
            fd = os.open(part, _DIR_FLAGS | os.O_NOFOLLOW, dir_fd=fd)
        except OSError as e:
            if e.errno in (errno.ELOOP, errno.ENOTDIR):
                raise RawkError(f"{show(real)}: {show(part)} is no longer a folder (a symbolic "
                                "link or a file took its place); nothing written") from None
            raise
        fds.append(fd)
    return fd


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_real(encoded: Mapping[str, bytes]) -> dict[str, tuple[int, str]]:
    """Write each ``real path -> bytes`` (paths from :class:`OutputPlan`): every file to a
    temporary beside it, then each moved into place; a failure anywhere puts back the files
    that were there (kept through a hard link until then; on a file system without hard
    links a file already replaced stays new, whole) and removes the folders it made, so all
    appear or none do. Returns each path's (size, sha256)."""
    mode = 0o666 & ~_umask()
    created: list[tuple[int, str, str]] = []
    fds: list[int] = []
    staged: list[tuple[int, str, str, str | None, bool]] = []   # fd, temp, name, backup, existed
    placed: list[tuple[int, str, str | None, bool]] = []
    sums = {}
    try:
        for real, data in encoded.items():
            folder, name = os.path.split(real)
            dfd = _open_folder(folder, created, fds)
            try:
                st = os.stat(name, dir_fd=dfd, follow_symlinks=False)
                if not stat.S_ISREG(st.st_mode):
                    raise RawkError(f"{show(real)}: expected a regular file to replace, found "
                                    f"{_kind(st.st_mode)}; nothing written")
                exists = True
            except FileNotFoundError:
                exists = False
            tmp = _temp_name()
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                         mode, dir_fd=dfd)
            staged.append((dfd, tmp, name, None, exists))
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            backup = None
            if exists:   # a hard link keeps the old file in place until the new one replaces it
                backup = tmp[:-4] + ".old"
                try:
                    os.link(name, backup, src_dir_fd=dfd, dst_dir_fd=dfd, follow_symlinks=False)
                except OSError:
                    backup = None
            staged[-1] = (dfd, tmp, name, backup, exists)
            sums[real] = (len(data), hashlib.sha256(data).hexdigest())
        for dfd, tmp, name, backup, existed in staged:
            os.replace(tmp, name, src_dir_fd=dfd, dst_dir_fd=dfd)
            placed.append((dfd, name, backup, existed))
    except BaseException:
        for dfd, name, backup, existed in reversed(placed):
            try:
                if backup is not None:
                    os.replace(backup, name, src_dir_fd=dfd, dst_dir_fd=dfd)
                elif not existed:
                    os.unlink(name, dir_fd=dfd)
                # else: no link to the old file could be made; the new one is whole, keep it
            except OSError:
                pass
        _remove_staged(staged)
        for dfd, part, _ in reversed(created):
            try:
                os.rmdir(part, dir_fd=dfd)
            except OSError:
                pass
        raise
    finally:
        _remove_staged(staged)
        for fd in fds:
            os.close(fd)
    return sums


def _remove_staged(staged) -> None:
    for dfd, tmp, _, backup, _ in staged:
        for leftover in (tmp, backup):
            if leftover is not None:
                try:
                    os.unlink(leftover, dir_fd=dfd)
                except OSError:
                    pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(folders: Iterable[str]) -> int:
    """Remove the temporaries that writers which no longer run left in ``folders``."""
    removed = 0
    for folder in folders:
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        for name in names:
            m = _TEMP_RE.match(name)
            if m and not _alive(int(m.group(1))):
                try:
                    os.unlink(os.path.join(folder, name))
                    removed += 1
                except OSError:
                    pass
    return removed


def file_digest(path: str) -> tuple[int, str] | None:
    """(size, sha256) of a regular file, or None where there is none."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return None
        h = hashlib.sha256()
        while chunk := os.read(fd, 1 << 20):
            h.update(chunk)
        return st.st_size, h.hexdigest()
    finally:
        os.close(fd)
