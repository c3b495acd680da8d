"""Pictures of a sweep (matplotlib, Agg backend); only the command line imports this.

* per closed track swept from more than one start: the ratio to the OCP
  (or, without OCP results, the lap time) against the start point s0;
* where more than one surface is swept: lap time against the surface's
  peak friction coefficient D, planner and OCP.
"""
from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from esm.common.atomic_write import write_bytes  # noqa: E402
from ocp.sweep.results import DEFAULT_PLANT, number  # noqa: E402


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def _done(r: Mapping[str, str]) -> bool:
    return str(r.get("completed")).lower() == "true"


def ratio_along_lap(rows: Sequence[Mapping[str, str]], track: str) -> bytes:
    """Ratio (planner lap / OCP lap) against s0 [m] on one track, a line per
    surface / vehicle / config (/ plant, where a plant other than ``ideal``
    was swept); starts that did not complete are crosses at the bottom.
    Without any ratio, the lap time [s] instead."""
    sel = [r for r in rows if r["track"] == track]
    use_ratio = any(number(r["ratio"]) is not None for r in sel)
    col, label = ("ratio", "lap time / OCP lap time") if use_ratio else ("finish_time_s", "lap time (s)")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    with_plant = any((r.get("plant") or DEFAULT_PLANT) != DEFAULT_PLANT for r in sel)

    def combo_of(r: Mapping[str, str]) -> tuple:
        return (r["surface"], r["vehicle"], r["config"]) + ((r.get("plant") or DEFAULT_PLANT,) if with_plant else ())

    combos = list(dict.fromkeys(combo_of(r) for r in sel))
    ys = [number(r[col]) for r in sel if number(r[col]) is not None]
    floor = min(ys) if ys else 0.0
    for combo in combos:
        pts = sorted((number(r["s0_m"]), number(r[col]), _done(r)) for r in sel if combo_of(r) == combo)
        good = [(s, y) for s, y, ok in pts if ok and y is not None]
        name = " / ".join(combo)
        line, = ax.plot([p[0] for p in good], [p[1] for p in good], "o-", label=name)
        bad = [s for s, y, ok in pts if not ok or y is None]
        if bad:
            ax.plot(bad, [floor] * len(bad), "x", color=line.get_color(), markersize=10,
                    label=f"{name}: not completed / no optimum")
    if use_ratio:
        ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xlabel("start point s0 (m)")
    ax.set_ylabel(label)
    ax.set_title(f"{track}: {'ratio to the optimum' if use_ratio else 'lap time'} per start point")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def laptime_vs_friction(rows: Sequence[Mapping[str, str]]) -> bytes:
    """Lap time [s] against the surface's friction coefficient D, a line per
    track (mean over its completed starts, each start as a dot); the OCP's
    lap times dashed where solved."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, track in enumerate(dict.fromkeys(r["track"] for r in rows)):
        color = cycle[i % len(cycle)]
        sel = [r for r in rows if r["track"] == track and number(r.get("surface_D")) is not None]
        Ds = sorted({number(r["surface_D"]) for r in sel})
        pts = [(number(r["surface_D"]), number(r["finish_time_s"])) for r in sel
               if _done(r) and number(r["finish_time_s"]) is not None]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=12, alpha=0.5, color=color)
        mean = [(D, sum(y for d, y in pts if d == D) / sum(d == D for d, _ in pts)) for D in Ds
                if any(d == D for d, _ in pts)]
        ax.plot([m[0] for m in mean], [m[1] for m in mean], "-", color=color, label=f"{track}: planner")
        opt = [(number(r["surface_D"]), number(r["ocp_time_s"])) for r in sel if number(r["ocp_time_s"]) is not None]
        omean = [(D, sum(y for d, y in opt if d == D) / sum(d == D for d, _ in opt)) for D in Ds
                 if any(d == D for d, _ in opt)]
        if omean:
            ax.plot([m[0] for m in omean], [m[1] for m in omean], "--", color=color,
                    label=f"{track}: OCP")
    ax.set_xlabel("peak friction coefficient D (-)")
    ax.set_ylabel("lap time (s)")
    ax.set_title("Lap time against friction")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def save_figures(rows: Sequence[Mapping[str, str]], out_dir: str | Path) -> list[tuple[str, str]]:
    """Write the sweep's pictures into ``out_dir``; return (title, file name) of each."""
    out = Path(out_dir)
    made = []
    for track in dict.fromkeys(r["track"] for r in rows):
        sel = [r for r in rows if r["track"] == track]
        if len({r["s0_m"] for r in sel}) > 1:
            name = f"along_lap_{_slug(track)}.png"
            write_bytes(out / name, ratio_along_lap(rows, track))
            made.append((f"{track}: per start point", name))
    if len({r["surface"] for r in rows}) > 1:
        write_bytes(out / "laptime_vs_friction.png", laptime_vs_friction(rows))
        made.append(("Lap time against friction D", "laptime_vs_friction.png"))
    return made
