"""Hypothesis strategies of the property tests: random tracks (through the
samplers of :mod:`planner.road.random_tracks`, shared with ``python -m
planner.fuzz``) and bad track files.

Importable from every test module (pytest puts ``tests/`` on the path, for
its conftest.py).
"""
from __future__ import annotations

import math

from hypothesis import assume, strategies as st

from planner.road import random_tracks as rt


class HypothesisDraw:
    """:class:`planner.road.random_tracks.Draw` on a Hypothesis ``draw``
    (so a failing track shrinks parameter by parameter)."""

    def __init__(self, draw):
        self._draw = draw

    def uniform(self, low: float, high: float) -> float:
        return self._draw(st.floats(low, high, allow_nan=False, allow_infinity=False))

    def integer(self, low: int, high: int) -> int:
        return self._draw(st.integers(low, high))


@st.composite
def tracks(draw, kind: str, small: bool = False) -> rt.TrackCase:
    """A random track of ``kind`` (``closed``, ``open``, ``csv``)."""
    case = rt.SAMPLERS[kind](HypothesisDraw(draw), f"random_{kind}", small=small)
    assume(case is not None)
    return case


@st.composite
def figure_eights(draw) -> rt.TrackCase:
    """A figure-eight CSV lap (its centreline crosses itself)."""
    return rt.figure_eight(HypothesisDraw(draw))


# ------------------------------------------------------------- bad files

def circle_rows(count: int = 24, radius_m: float = 60.0) -> list[str]:
    """Rows of a valid CSV lap: a circle of ``count`` points, 5 m to each side."""
    return [f"{radius_m * math.cos(2 * math.pi * k / count)!r},{radius_m * math.sin(2 * math.pi * k / count)!r},5.0,5.0"
            for k in range(count)]


#: How a row is spoilt: (label, function of the row's four cells -> new row text).
ROW_FAULTS = {
    "nan": lambda c, i: ",".join(c[:i] + ["nan"] + c[i + 1:]),
    "inf": lambda c, i: ",".join(c[:i] + ["-inf" if i % 2 else "inf"] + c[i + 1:]),
    "negative_width": lambda c, i: ",".join(c[:2] + (["-3.5", c[3]] if i % 2 else [c[2], "-0.01"])),
    "zero_width": lambda c, i: ",".join(c[:2] + (["0", c[3]] if i % 2 else [c[2], "0.0"])),
    "text": lambda c, i: ",".join(c[:i] + ["12.5m"] + c[i + 1:]),
    "missing_field": lambda c, i: ",".join(c[:i] + c[i + 1:]),
    "extra_field": lambda c, i: ",".join(c + ["1.0"]),
}


@st.composite
def bad_csvs(draw) -> tuple[str, int | None, str]:
    """(file text, 1-based line number the error must name or None for a
    whole-file fault, fault label): a valid lap with one row spoilt, or too
    few points."""
    header = draw(st.sampled_from([["# x_m,y_m,w_tr_right_m,w_tr_left_m"], ["# a comment", "#x,y,wr,wl"], []]))
    if draw(st.integers(0, 9)) == 0:
        n = draw(st.integers(0, 7))
        return "\n".join(header + circle_rows()[:n]) + "\n", None, "too_few_points"
    rows = circle_rows(draw(st.integers(8, 30)))
    k = draw(st.integers(0, len(rows) - 1))
    fault = draw(st.sampled_from(sorted(ROW_FAULTS)))
    col = draw(st.integers(0, 3))
    rows[k] = ROW_FAULTS[fault](rows[k].split(","), col)
    return "\n".join(header + rows) + "\n", len(header) + k + 1, fault


#: A valid segment track as data (edited by :func:`bad_yamls`).
VALID_TRACK = {"name": "bent", "closed": False, "width_m": 10.0,
               "segments": [{"straight": {"length_m": 30.0}},
                            {"arc": {"radius_m": 40.0, "angle_deg": 45.0, "direction": "right"}},
                            {"straight": {"length_m": 20.0}}]}

#: Values of a wrong type for any field (a number field gets a string, ...).
WRONG_VALUES = st.sampled_from(["ten", "", [1.0, 2.0], {"a": 1}, None, True, -5.0, 0.0, float("nan"),
                                float("inf"), "1e3m"])


def _wrong_for(key: str, value):
    """Predicate: ``value`` is really wrong for ``key`` of :data:`VALID_TRACK`
    (e.g. a number is not wrong for a number, True is not wrong for closed)."""
    if key == "closed":
        return not isinstance(value, bool)
    if key in ("name", "direction"):
        return not isinstance(value, str) or (key == "direction" and value not in ("left", "right"))
    if key == "segments":
        return not isinstance(value, list) or value == [] or all(not isinstance(v, dict) for v in value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return True
    if key == "angle_deg":
        return not (0 < value <= 360)
    return not (value > 0 and math.isfinite(value))


@st.composite
def bad_yamls(draw) -> tuple[dict, str]:
    """(track data with one fault, the name the error must mention): a wrong
    type or value, or an unknown key, at a random place (top level or in a
    segment)."""
    import copy

    data = copy.deepcopy(VALID_TRACK)
    where = draw(st.sampled_from(["top", "segment"]))
    unknown = draw(st.booleans())
    key_names = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=3, max_size=12)
    if where == "top":
        if unknown:
            key = draw(key_names.filter(lambda k: k not in ("name", "closed", "width_m", "width_left_m",
                                                            "width_right_m", "description", "segments")))
            data[key] = draw(WRONG_VALUES)
            return data, key
        key = draw(st.sampled_from(["name", "closed", "width_m", "segments"]))
        value = draw(WRONG_VALUES)
        assume(_wrong_for(key, value))
        data[key] = value
        return data, key
    k = draw(st.integers(0, len(data["segments"]) - 1))
    (kind, body), = data["segments"][k].items()
    if unknown:
        key = draw(key_names.filter(lambda x: x not in body))
        body[key] = draw(WRONG_VALUES)
        return data, key
    key = draw(st.sampled_from(sorted(body)))
    value = draw(WRONG_VALUES)
    assume(_wrong_for(key, value))
    body[key] = value
    return data, key
