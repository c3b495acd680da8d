"""A driven or optimised trajectory: the one table format shared by the
planner (``python -m planner drive``) and the OCP (``python -m ocp.solve``).

Columns (units in the names): ``t_s, x_m, y_m, psi_rad, v_mps, beta_rad,
yaw_rate_radps, delta_rad, lambda, s_m, d_m``. A closed-loop drive
(:mod:`planner.tracking`) adds ``delta_cmd_rad, lambda_cmd``: the commands
issued at each sample, beside the inputs the actuators applied there.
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
COMMAND_COLUMNS = ("delta_cmd_rad", "lambda_cmd")
"""Extra columns of a closed-loop drive (after :data:`TRAJECTORY_COLUMNS`)."""
_ATTR = {"lambda": "lam", "lambda_cmd": "lam_cmd"}


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Time series of states, inputs and Frenet coordinates (all shape (N,)).

    ``s_m`` is progress along the road (unwrapped: it keeps growing over
    several laps of a closed track); ``d_m`` the lateral offset, positive left.
    ``delta_cmd_rad`` [rad] and ``lam_cmd`` [-]: in closed loop, the commands
    issued at each sample (``delta_rad``, ``lam`` then hold what the
    actuators applied); None otherwise.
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
    delta_cmd_rad: np.ndarray | None = None
    lam_cmd: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.t_s)
        if (self.delta_cmd_rad is None) != (self.lam_cmd is None):
            raise ValueError("Trajectory: give both delta_cmd_rad and lam_cmd, or neither")
        for f in dataclasses.fields(self):
            if getattr(self, f.name) is None:
                continue
            a = np.asarray(getattr(self, f.name), dtype=float)
            if a.shape != (n,):
                raise ValueError(f"Trajectory.{f.name} has shape {a.shape}, expected ({n},)")
            object.__setattr__(self, f.name, a)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def has_commands(self) -> bool:
        """True if the commands of a closed-loop drive are held."""
        return self.delta_cmd_rad is not None

    def columns(self) -> dict[str, np.ndarray]:
        """Columns by CSV name (``lam`` is written as ``lambda``, ``lam_cmd``
        as ``lambda_cmd``); the command columns only when held."""
        names = TRAJECTORY_COLUMNS + (COMMAND_COLUMNS if self.has_commands else ())
        return {name: getattr(self, _ATTR.get(name, name)) for name in names}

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
        w.writerow(cols)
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
        headers = (TRAJECTORY_COLUMNS, TRAJECTORY_COLUMNS + COMMAND_COLUMNS)
        if not rows or tuple(rows[0]) not in headers:
            raise ConfigError(f"{path}: header must be {','.join(TRAJECTORY_COLUMNS)} "
                              f"(optionally followed by {','.join(COMMAND_COLUMNS)})")
        names = tuple(rows[0])
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float).reshape(-1, len(names))
        except ValueError:
            raise ConfigError(f"{path}: every row must hold {len(names)} numbers") from None
        kw = {_ATTR.get(n, n): data[:, i] for i, n in enumerate(names)}
        return cls(**kw)
