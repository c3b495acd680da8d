"""A driven or optimised trajectory: the one table format shared by the
planner (``python -m planner drive``) and the OCP (``python -m ocp.solve``).

Columns (units in the names): ``t_s, x_m, y_m, psi_rad, v_mps, beta_rad,
yaw_rate_radps, delta_rad, lambda, s_m, d_m``.
"""
from __future__ import annotations

import csv
import dataclasses
import io
from pathlib import Path

import numpy as np

from esm.common.errors import ConfigError
from esm.common.atomic_write import write_text

TRAJECTORY_COLUMNS = ("t_s", "x_m", "y_m", "psi_rad", "v_mps", "beta_rad",
                      "yaw_rate_radps", "delta_rad", "lambda", "s_m", "d_m")


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Time series of states, inputs and Frenet coordinates (all shape (N,)).

    ``s_m`` is progress along the road (unwrapped: it keeps growing over
    several laps of a closed track); ``d_m`` the lateral offset, positive left.
    """

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    psi_rad: np.ndarray
    v_mps: np.ndarray
    beta_rad: np.ndarray
    yaw_rate_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    s_m: np.ndarray
    d_m: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for f in dataclasses.fields(self):
            a = np.asarray(getattr(self, f.name), dtype=float)
            if a.shape != (n,):
                raise ValueError(f"Trajectory.{f.name} has shape {a.shape}, expected ({n},)")
            object.__setattr__(self, f.name, a)

    def __len__(self) -> int:
        return len(self.t_s)

    def columns(self) -> dict[str, np.ndarray]:
        """Columns by CSV name (``lam`` is written as ``lambda``)."""
        return {name: getattr(self, "lam" if name == "lambda" else name) for name in TRAJECTORY_COLUMNS}

    def max_abs_beta_rad(self) -> float:
        return float(np.max(np.abs(self.beta_rad))) if len(self) else 0.0

    def drift_time_share(self, threshold_rad: float = 0.4) -> float:
        """Share of time with ``abs(beta) > threshold_rad`` (trapezoid-free:
        each sample interval counts with the state at its start)."""
        if len(self) < 2:
            return 0.0
        dt = np.diff(self.t_s)
        drifting = np.abs(self.beta_rad[:-1]) > threshold_rad
        return float(np.sum(dt[drifting]) / np.sum(dt))

    def to_csv(self, path: str | Path) -> None:
        """Write atomically (temporary file, then rename)."""
        cols = self.columns()
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(TRAJECTORY_COLUMNS)
        for row in zip(*cols.values()):
            w.writerow([f"{x:.9g}" for x in row])
        write_text(path, buf.getvalue())

    @classmethod
    def from_csv(cls, path: str | Path) -> "Trajectory":
        """Read a file written by :meth:`to_csv`."""
        path = Path(path)
        try:
            with path.open(newline="") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read trajectory ({exc.strerror})") from None
        if not rows or tuple(rows[0]) != TRAJECTORY_COLUMNS:
            raise ConfigError(f"{path}: header must be {','.join(TRAJECTORY_COLUMNS)}")
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float).reshape(-1, len(TRAJECTORY_COLUMNS))
        except ValueError:
            raise ConfigError(f"{path}: every row must hold {len(TRAJECTORY_COLUMNS)} numbers") from None
        kw = {("lam" if n == "lambda" else n): data[:, i] for i, n in enumerate(TRAJECTORY_COLUMNS)}
        return cls(**kw)
