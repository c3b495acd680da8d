"""The one frame of every command-line front end of the project.

:func:`run_cli` runs a command body and maps what it raises to exit codes:

* ``0`` -- done;
* ``1`` -- a solve ran but failed (the body returns :data:`EXIT_SOLVER_FAILED`);
* ``2`` -- bad input: any :class:`esm.common.errors.EsmError` (a bad file,
  field or flag) becomes one ``prog: error: ...`` line on stderr, no traceback.
  argparse uses the same code for bad flags. So does an :class:`OSError`
  that names a file (a read-only or full output folder, a folder where a
  file should be): ``prog: error: FILE: cannot write or read it (REASON)``.

Progress goes to stderr through :mod:`logging` (``prog: message``), set up
here and removed afterwards, so the library code itself never configures
logging.
"""
from __future__ import annotations

import logging
import sys
from typing import Callable, Sequence

from esm.common.errors import EsmError

EXIT_OK = 0
EXIT_SOLVER_FAILED = 1
EXIT_USER_ERROR = 2


def run_cli(prog: str, body: Callable[[Sequence[str] | None], int], argv: Sequence[str] | None = None,
            *, level: int = logging.INFO) -> int:
    """Run ``body(argv)`` and return its exit code.

    Args:
        prog: program name, e.g. ``ocp.solve`` (prefix of every line).
        body: parses ``argv`` and does the work; returns an exit code.
        argv: arguments (default: ``sys.argv[1:]``, as argparse reads them).
        level: logging level of the progress output on stderr.

    Returns:
        ``body``'s code, or :data:`EXIT_USER_ERROR` after an :class:`EsmError`.
    """
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{prog}: %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    old_level = root.level
    root.setLevel(level)
    try:
        return int(body(argv))
    except EsmError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except OSError as exc:
        if exc.filename is None:
            raise
        print(f"{prog}: error: {exc.filename}: cannot write or read it ({exc.strerror or exc})", file=sys.stderr)
        return EXIT_USER_ERROR
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
