"""Loading a track by name or path, and where the shipped tracks live.

Everything that knows the location of the shipped track files is in this
module (:data:`TRACKS_DIR`, :func:`shipped_tracks`, :func:`load_road`, and
the obstacle sidecar files of :data:`OBSTACLES_DIR`).
"""
from __future__ import annotations

from pathlib import Path

from esm.common.strict_yaml import resolve_named_file
from planner.errors import RoadError
from planner.road.frenet import Road
from planner.road.obstacles import load_obstacles
from planner.road.segments import load_segment_yaml, road_errors
from planner.road.tum_csv import load_csv

_PLANNER_DIR = Path(__file__).resolve().parents[1]


def shipped_tracks_dir() -> Path:
    """Folder of the shipped tracks. The source tree (and an editable
    install) keeps them in the top-level ``tracks/`` folder beside the
    ``planner`` package; a wheel carries the same files as ``planner/tracks``
    (pyproject.toml maps the package ``planner.tracks`` to ``tracks/``). Found
    relative to this package, not through the import system, so a checkout on
    ``PYTHONPATH`` never picks up the tracks of another, installed checkout."""
    inside = _PLANNER_DIR / "tracks"
    return inside if inside.is_dir() else _PLANNER_DIR.parent / "tracks"


TRACKS_DIR = shipped_tracks_dir()
"""Folder of the shipped track files (``tracks/`` in the source tree, ``planner/tracks`` in a wheel)."""


def shipped_tracks() -> list[str]:
    """Names of the tracks in the project's ``tracks/`` folder."""
    return sorted({p.stem for p in TRACKS_DIR.glob("*.yaml")} | {p.stem for p in TRACKS_DIR.glob("*.csv")})


OBSTACLES_DIR = TRACKS_DIR / "obstacles"
"""Folder of the shipped obstacle sidecar files (not tracks: :func:`shipped_tracks` does not list them)."""


def shipped_obstacle_files() -> list[str]:
    """Names of the shipped obstacle sidecar files (``tracks/obstacles/*.yaml``)."""
    return sorted(p.stem for p in OBSTACLES_DIR.glob("*.yaml"))


def load_road(name_or_path: str | Path, obstacles: str | Path | None = None) -> Road:
    """Load a track: a shipped name (``"uturn"``) or a path to a ``.yaml`` /
    ``.yml`` segment file or a ``.csv`` point file.

    ``obstacles``: an obstacle sidecar file (a path, or the name of a file
    of :data:`OBSTACLES_DIR`) whose obstacles the road carries in
    :attr:`Road.obstacles`, after those of a segment file's own
    ``obstacles:`` list (:mod:`planner.road.obstacles`).

    Raises:
        RoadError: unknown name, missing file, wrong suffix, or bad content
            (of the track or of the obstacle file).
    """
    road = _load_track(name_or_path)
    if obstacles is None:
        return road
    with road_errors():
        path = resolve_named_file(obstacles, OBSTACLES_DIR, "obstacle file")
    return road.with_obstacles(road.obstacles + load_obstacles(path, road))


def _load_track(name_or_path: str | Path) -> Road:
    """:func:`load_road` without a sidecar obstacle file."""
    text = str(name_or_path)
    path = Path(text)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        if not path.is_file():
            raise RoadError(f"{path}: track file not found")
        return load_csv(path)
    if not suffix and "/" not in text and (TRACKS_DIR / f"{text}.csv").is_file():
        return load_csv(TRACKS_DIR / f"{text}.csv")
    if suffix and suffix not in (".yaml", ".yml"):
        raise RoadError(f"{path}: a track file must end in .yaml, .yml or .csv")
    with road_errors():
        resolved = resolve_named_file(name_or_path, TRACKS_DIR, "track")
    return load_segment_yaml(resolved)
