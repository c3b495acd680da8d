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
