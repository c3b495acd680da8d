"""A results folder that refuses writes, for the fault tests: chmod 555 when
the tests run as an ordinary user; as root (who may write anyway) the
temporary files of the atomic writes and of the sweep's probe are refused
with the same PermissionError the kernel would give."""
from __future__ import annotations

import errno
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def read_only(folder: Path, monkeypatch):
    folder = Path(folder).resolve()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        try:
            yield
        finally:
            folder.chmod(0o755)
        return
    real_mkstemp, real_named = tempfile.mkstemp, tempfile.NamedTemporaryFile

    def refused(dir):
        return dir is not None and Path(dir).resolve().is_relative_to(folder)

    def mkstemp(*args, dir=None, **kwargs):
        if refused(dir):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        return real_mkstemp(*args, dir=dir, **kwargs)

    def named(*args, dir=None, **kwargs):
        if refused(dir):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        return real_named(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    monkeypatch.setattr(tempfile, "NamedTemporaryFile", named)
    yield


class _FullFile:
    """A file object on a full disk: every write fails with ENOSPC."""

    def __init__(self, fd: int):
        self.fd = fd

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        os.close(self.fd)
        return False

    def write(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@contextmanager
def full_disk(folder: Path, monkeypatch):
    """A results folder on a full disk: a file can be created there, but
    writing into it fails with ENOSPC (as the kernel does when the disk
    fills up during a write)."""
    folder = Path(folder).resolve()
    real_fdopen = os.fdopen

    def fdopen(fd, *args, **kwargs):
        try:
            target = Path(os.readlink(f"/proc/self/fd/{fd}"))
        except OSError:
            target = None
        if target is not None and target.is_relative_to(folder):
            return _FullFile(fd)
        return real_fdopen(fd, *args, **kwargs)

    monkeypatch.setattr(os, "fdopen", fdopen)
    yield
