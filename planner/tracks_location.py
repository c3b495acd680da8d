"""Where the shipped track files are.

The source tree keeps them in the top-level ``tracks/`` folder, next to the
``planner`` package; that is also what an editable install sees. A built
wheel carries the same files as ``planner/tracks`` (pyproject.toml maps the
package ``planner.tracks`` to ``tracks/``). The folder is found relative to
this package rather than through the import system, so a checkout on
``PYTHONPATH`` never picks up the tracks of another, installed checkout.
"""
from __future__ import annotations

from pathlib import Path

_PLANNER_DIR = Path(__file__).resolve().parent


def shipped_tracks_dir() -> Path:
    """Folder of the shipped tracks: ``planner/tracks`` when installed from
    a wheel, else ``tracks/`` beside the package (source tree)."""
    inside = _PLANNER_DIR / "tracks"
    return inside if inside.is_dir() else _PLANNER_DIR.parent / "tracks"
