"""The Equilibrium States Manifold: the file, its cache and its maps.

A :class:`Manifold` holds the equilibria of :mod:`esm.equilibria` (one entry
per equilibrium) with the vehicle, surface and build settings that made it.
Its :class:`ManifoldMaps` interpolate ``v``, ``delta`` and ``lam`` over the
``(beta, r)`` plane, with a mask of where no equilibrium exists.

File format (``.npz``): 1-D arrays ``R_m, v_mps, beta_rad, yaw_rate_radps,
delta_rad, lambda, Fzf_N, Fzr_N, residual`` of equal length, and
``metadata_json`` (a JSON string: vehicle, surface, settings, failures,
branch ends, folds, cache key, and ``arrays_sha256``, a hash of the arrays'
bytes). :meth:`Manifold.load` checks the zip members' CRCs, the array
lengths and the hash, so a corrupt or truncated file is refused (and
:func:`load_or_build` rebuilds it, with a warning).

Folded manifolds. Where a radius's branch folds, one ``(R, beta)`` holds two
or three equilibria at different speeds. All of them are kept in the file,
but the maps use one: the fastest at each ``(R, beta)`` (the *primary
sheet*, :attr:`Manifold.primary`). Reasons: at every side-slip the yaw rate
``r = v / R`` of the fastest equilibrium falls strictly as ``R`` grows, so
the primary sheet is a single-valued graph over ``(beta, r)``, while a
slower sheet lies over the same ``(beta, r)`` at another radius and would be
blended with it by the interpolation; the primary sheet is the one joined to
straight running and to the tyre's pre-peak side (on the slower sheets more
steering gives less side force, and they need more steering at the same
``(beta, R)``); and a minimum-time planner wants the faster of two states
that turn the same way at the same yaw rate.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import logging
import os
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial import Delaunay

from esm.equilibria import BuildSettings, EquilibriumSet, solve_equilibria
from esm.common.atomic_write import write_bytes
from esm.common.errors import ConfigError, EsmError, SolveError
from esm.params import Surface, Vehicle, params_key

log = logging.getLogger(__name__)

ARRAY_FIELDS = ("R_m", "v_mps", "beta_rad", "yaw_rate_radps", "delta_rad", "lam", "Fzf_N", "Fzr_N", "residual")
#: File names of the arrays (``lam`` is stored as ``lambda``).
FILE_NAMES = {name: ("lambda" if name == "lam" else name) for name in ARRAY_FIELDS}
FORMAT_VERSION = 2   # 2: pseudo-arclength continuation, folds, several equilibria per (R, beta)


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/sbmp/esm`` (``~/.cache/sbmp/esm`` by default)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sbmp" / "esm"


@dataclasses.dataclass(frozen=True)
class MapGrid:
    """Resolution of the regular (beta, r) grid of the maps."""

    beta_step_rad: float = 0.005
    r_step_radps: float = 0.005
    max_edge: float = 3.0   # longest triangle edge kept, in units of the equilibrium lattice spacing


class ManifoldMaps:
    """``v(beta, r)``, ``delta(beta, r)``, ``lam(beta, r)`` on a regular grid.

    Built by piecewise-linear interpolation on a Delaunay triangulation of the
    equilibria of each turn direction separately, in coordinates where the
    equilibria form a near-unit lattice (``beta / beta_step`` and
    ``log|r| / log(radius ratio)``); triangles with an edge longer than
    ``MapGrid.max_edge`` lattice units bridge a gap where no equilibrium
    exists and are masked. The strip around ``r = 0`` beyond the largest
    radius is masked too (straight running is the limit ``beta = r = 0``,
    left to the planner's straight-line model).
    """

    def __init__(self, eq: dict[str, np.ndarray], settings: BuildSettings, grid: MapGrid = MapGrid()):
        beta, r = eq["beta_rad"], eq["yaw_rate_radps"]
        bmax = float(np.max(np.abs(beta))) + grid.beta_step_rad
        rmax = float(np.max(np.abs(r))) + grid.r_step_radps
        nb = int(np.ceil(bmax / grid.beta_step_rad))
        nr = int(np.ceil(rmax / grid.r_step_radps))
        self.beta_grid_rad = np.arange(-nb, nb + 1) * grid.beta_step_rad
        self.r_grid_radps = np.arange(-nr, nr + 1) * grid.r_step_radps
        B, Rg = np.meshgrid(self.beta_grid_rad, self.r_grid_radps, indexing="ij")
        values = np.stack([eq["v_mps"], eq["delta_rad"], eq["lam"]], axis=-1)
        out = np.full(B.shape + (3,), np.nan)
        log_ratio = np.log(settings.radius_max_m / settings.radius_min_m) / max(settings.n_radii - 1, 1)
        for side in (1.0, -1.0):
            sel = np.sign(r) == side
            if np.count_nonzero(sel) < 3:
                continue
            pts = np.column_stack([beta[sel] / settings.beta_step_rad, np.log(np.abs(r[sel])) / log_ratio])
            tri = Delaunay(pts)
            corners = pts[tri.simplices]                                   # (T, 3, 2)
            edges = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=-1).max(axis=1)
            good = edges <= grid.max_edge
            gmask = np.sign(Rg) == side
            q = np.column_stack([B[gmask] / settings.beta_step_rad, np.log(np.abs(Rg[gmask])) / log_ratio])
            simplex = tri.find_simplex(q)
            inside = simplex >= 0
            inside[inside] = good[simplex[inside]]
            idx = np.flatnonzero(inside)
            s = simplex[idx]
            T = tri.transform[s]                                           # (n, 3, 2)
            bary2 = np.einsum("nij,nj->ni", T[:, :2], q[idx] - T[:, 2])
            bary = np.column_stack([bary2, 1.0 - bary2.sum(axis=1)])
            vals = np.einsum("nk,nkc->nc", bary, values[sel][tri.simplices[s]])
            block = np.full((gmask.sum(), 3), np.nan)
            block[idx] = vals
            out[gmask] = block
        self._table = out
        self.valid_grid = np.all(np.isfinite(out), axis=-1)

    @property
    def v_grid_mps(self) -> np.ndarray:
        return self._table[..., 0]

    @property
    def delta_grid_rad(self) -> np.ndarray:
        return self._table[..., 1]

    @property
    def lam_grid(self) -> np.ndarray:
        return self._table[..., 2]

    def lookup(self, beta_rad, r_radps) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Bilinear lookup at any broadcastable arrays of ``(beta, r)``.

        Returns:
            ``(v_mps, delta_rad, lam, valid)``; where ``valid`` is False (no
            equilibrium near, or outside the grid) the values are NaN.
        """
        beta = np.asarray(beta_rad, dtype=float)
        r = np.asarray(r_radps, dtype=float)
        beta, r = np.broadcast_arrays(beta, r)
        b0, db = self.beta_grid_rad[0], self.beta_grid_rad[1] - self.beta_grid_rad[0]
        r0, dr = self.r_grid_radps[0], self.r_grid_radps[1] - self.r_grid_radps[0]
        fb = (beta - b0) / db
        fr = (r - r0) / dr
        nb, nr = len(self.beta_grid_rad), len(self.r_grid_radps)
        inside = (fb >= 0) & (fb <= nb - 1) & (fr >= 0) & (fr <= nr - 1) & np.isfinite(fb) & np.isfinite(fr)
        i = np.clip(np.floor(np.where(inside, fb, 0)).astype(np.intp), 0, nb - 2)
        j = np.clip(np.floor(np.where(inside, fr, 0)).astype(np.intp), 0, nr - 2)
        tb = (np.where(inside, fb, 0) - i)[..., None]
        tr = (np.where(inside, fr, 0) - j)[..., None]
        t = self._table
        vals = ((1 - tb) * (1 - tr) * t[i, j] + tb * (1 - tr) * t[i + 1, j]
                + (1 - tb) * tr * t[i, j + 1] + tb * tr * t[i + 1, j + 1])
        valid = inside & np.all(np.isfinite(vals), axis=-1)
        vals = np.where(valid[..., None], vals, np.nan)
        return vals[..., 0], vals[..., 1], vals[..., 2], valid


@dataclasses.dataclass(frozen=True)
class Manifold:
    """A built ESM: equilibria (1-D arrays of equal length) and provenance."""

    R_m: np.ndarray
    v_mps: np.ndarray
    beta_rad: np.ndarray
    yaw_rate_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    Fzf_N: np.ndarray
    Fzr_N: np.ndarray
    residual: np.ndarray
    vehicle: Vehicle
    surface: Surface
    settings: BuildSettings
    failures: tuple[tuple[float, float], ...] = ()
    stops: tuple[tuple[float, float, str], ...] = ()
    folds: tuple[dict, ...] = ()     # {R_m, beta_rad, v_mps, delta_rad, lam, located} of each fold

    def __len__(self) -> int:
        return len(self.R_m)

    @property
    def key(self) -> str:
        """Cache key of the parameters that produced this manifold."""
        return manifold_key(self.vehicle, self.surface, self.settings)

    @functools.cached_property
    def primary(self) -> np.ndarray:
        """Mask of the primary sheet: True for the fastest equilibrium of each
        ``(R, beta)`` (all of them where the branch does not fold)."""
        return primary_sheet(self.R_m, self.beta_rad, self.v_mps)

    @functools.cached_property
    def maps(self) -> ManifoldMaps:
        """Interpolated maps over (beta, r) of the primary sheet (built on
        first use, ~0.1 s)."""
        keep = self.primary
        return ManifoldMaps({f: getattr(self, f)[keep] for f in ARRAY_FIELDS}, self.settings)

    def linear_region_inputs(self, beta_lin_rad: float, r_lin_radps: float) -> tuple[float, float, float, float]:
        """Input ranges ``(delta_min, delta_max, lam_min, lam_max)`` of the
        equilibria with ``|beta| < beta_lin`` and ``|r| < r_lin`` (the region
        where the planner also uses the linear bicycle model)."""
        sel = (np.abs(self.beta_rad) < beta_lin_rad) & (np.abs(self.yaw_rate_radps) < r_lin_radps) & self.primary
        if not np.any(sel):
            raise EsmError(f"no equilibrium with |beta| < {beta_lin_rad} rad and |r| < {r_lin_radps} rad/s")
        return (float(self.delta_rad[sel].min()), float(self.delta_rad[sel].max()),
                float(self.lam[sel].min()), float(self.lam[sel].max()))

    def steady_top_speed(self, beta_max_rad: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Top steady-state speed per circle: ``(radii_m, v_top_mps)``, both
        increasing arrays. ``radii_m`` are the built |radii| [m] that hold an
        equilibrium with ``|beta| <= beta_max_rad`` [rad]; ``v_top_mps`` is
        the fastest of them [m/s], as a running maximum over the radius (a
        wider circle is never slower)."""
        R = np.abs(self.R_m)
        radii = np.unique(np.round(R, 6))
        ok = np.abs(self.beta_rad) <= beta_max_rad
        vtop = np.array([self.v_mps[(np.abs(R - x) < 1e-5) & ok].max(initial=0.0) for x in radii])
        keep = vtop > 0
        return radii[keep], np.maximum.accumulate(vtop[keep])

    def metadata(self) -> dict:
        return {
            "format_version": FORMAT_VERSION,
            "key": self.key,
            "n_equilibria": len(self),
            "vehicle": self.vehicle.to_dict(),
            "surface": self.surface.to_dict(),
            "settings": self.settings.to_dict(),
            "failures": [{"R_m": R, "beta_rad": b} for R, b in self.failures],
            "branch_ends": [{"R_m": R, "beta_rad": b, "reason": why} for R, b, why in self.stops],
            "n_folds": len(self.folds),
            "folds": list(self.folds),
            "n_off_primary_sheet": int(np.count_nonzero(~self.primary)),
        }

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` atomically (temporary file in the same folder, then rename)."""
        path = Path(path)
        buf = io.BytesIO()
        arrays = {FILE_NAMES[f]: np.asarray(getattr(self, f), dtype=float) for f in ARRAY_FIELDS}
        meta = self.metadata() | {"arrays_sha256": arrays_digest(arrays[FILE_NAMES[f]] for f in ARRAY_FIELDS)}
        np.savez(buf, metadata_json=np.array(json.dumps(meta)), **arrays)
        write_bytes(path, buf.getvalue())
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Manifold":
        """Read a file written by :meth:`save`.

        Raises:
            ConfigError: missing file, not an ESM file of this format, or a
                corrupt one (bad zip member CRC, truncated, arrays of unequal
                length, or arrays whose hash differs from the one stored).
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["metadata_json"]))
                arrays = {f: np.asarray(z[FILE_NAMES[f]], dtype=float) for f in ARRAY_FIELDS}
        except FileNotFoundError:
            raise ConfigError(f"{path}: ESM file not found") from None
        except Exception as exc:  # noqa: BLE001 - zip, zlib, JSON and numpy errors of a damaged file
            raise ConfigError(f"{path}: not an ESM file or damaged ({type(exc).__name__}: {exc})") from None
        if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
            version = meta.get("format_version") if isinstance(meta, dict) else None
            raise ConfigError(f"{path}: ESM format version {version}, expected {FORMAT_VERSION}")
        lengths = {a.shape for a in arrays.values()}
        if len(lengths) != 1 or len(next(iter(lengths))) != 1:
            raise ConfigError(f"{path}: damaged ESM file (arrays of shapes {sorted(lengths)})")
        stored = meta.get("arrays_sha256")
        if stored is not None and stored != arrays_digest(arrays[f] for f in ARRAY_FIELDS):
            raise ConfigError(f"{path}: damaged ESM file (the arrays do not match their stored hash)")
        try:
            return cls(**arrays, vehicle=Vehicle(**meta["vehicle"]), surface=Surface(**meta["surface"]),
                       settings=BuildSettings(**meta["settings"]),
                       failures=tuple((f["R_m"], f["beta_rad"]) for f in meta["failures"]),
                       stops=tuple((f["R_m"], f["beta_rad"], f["reason"]) for f in meta["branch_ends"]),
                       folds=tuple(meta.get("folds", ())))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{path}: damaged ESM metadata ({type(exc).__name__}: {exc})") from None


def arrays_digest(arrays) -> str:
    """SHA-256 (hex) of float64 arrays' bytes, in order (with their lengths)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def primary_sheet(R_m: np.ndarray, beta_rad: np.ndarray, v_mps: np.ndarray) -> np.ndarray:
    """True for the fastest of the equilibria sharing one ``(R, beta)``
    (radii and side-slips compared to 1e-9 relative / absolute)."""
    R = np.asarray(R_m, dtype=float)
    b = np.asarray(beta_rad, dtype=float)
    v = np.asarray(v_mps, dtype=float)
    if len(R) == 0:
        return np.zeros(0, dtype=bool)
    kr = np.round(R / 1e-6).astype(np.int64)
    kb = np.round(b / 1e-9).astype(np.int64)
    order = np.lexsort((-v, kb, kr))            # within each (R, beta): fastest first
    first = np.ones(len(R), dtype=bool)
    first[1:] = (kr[order][1:] != kr[order][:-1]) | (kb[order][1:] != kb[order][:-1])
    out = np.zeros(len(R), dtype=bool)
    out[order[first]] = True
    return out


def manifold_key(vehicle: Vehicle, surface: Surface, settings: BuildSettings) -> str:
    return params_key(vehicle, surface, settings, {"format_version": FORMAT_VERSION})


def build(vehicle: Vehicle, surface: Surface, settings: BuildSettings | None = None,
          progress: Callable[[int, int], None] | None = None) -> Manifold:
    """Solve the equilibria and return the :class:`Manifold`.

    Raises:
        SolveError: no equilibrium within the vehicle's bounds on any radius.
    """
    settings = settings or BuildSettings()
    where = (f"no equilibria within the bounds of vehicle '{vehicle.name}' on surface '{surface.name}' "
             f"for |R| in [{settings.radius_min_m}, {settings.radius_max_m}] m")
    v_cap = friction_speed_bound(vehicle, surface, settings.radius_max_m)
    if v_cap is not None and v_cap < vehicle.v_min_mps:
        raise SolveError(f"{where}: even the widest circle needs v <= sqrt(|D| g R_max) = {v_cap:.3g} m/s, "
                         f"below v_min_mps = {vehicle.v_min_mps} m/s")
    eq: EquilibriumSet = solve_equilibria(vehicle, surface, settings, progress)
    if len(eq) == 0:
        raise SolveError(where)
    return Manifold(**{f: getattr(eq, f) for f in ARRAY_FIELDS}, vehicle=vehicle, surface=surface,
                    settings=settings, failures=tuple(eq.failures), stops=tuple(eq.stops),
                    folds=tuple(dataclasses.asdict(f) for f in eq.folds))


def friction_speed_bound(vehicle: Vehicle, surface: Surface, radius_m: float) -> float | None:
    """The fastest any steady circle of radius ``radius_m`` (m) can be driven,
    m/s, from friction alone: ``sqrt(|D| g R)``, or ``None`` where the bound
    does not hold.

    A wheel's friction force is at most ``|D|`` times its load, and while
    both axle loads stay positive they add up to ``m g``. A steady circle
    needs a net force ``m v^2 / R`` (the model has no aerodynamic load), so
    ``v^2 <= |D| g R``. The loads stay positive whenever the body-x force
    ``|X| <= |D| m g`` cannot lift an axle, ``|D| < min(lf, lr) / h``; for
    grippier surfaces ``None`` is returned.
    """
    D = abs(surface.D)
    if D >= min(vehicle.lf_m, vehicle.lr_m) / vehicle.cog_height_m:
        return None
    return float(np.sqrt(D * vehicle.gravity_mps2 * abs(radius_m)))


def load_or_build(vehicle: Vehicle, surface: Surface, settings: BuildSettings | None = None,
                  cache_dir: str | Path | None = None) -> Manifold:
    """The manifold for these parameters: from the cache if built before
    (keyed by a hash of vehicle, surface and settings), else built and cached.
    A cached file that cannot be read back intact (corrupt, truncated, see
    :meth:`Manifold.load`) or holds other parameters is rebuilt and replaced,
    with a warning."""
    settings = settings or BuildSettings()
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"esm_{vehicle.name}_{surface.name}_{manifold_key(vehicle, surface, settings)}.npz"
    if path.is_file():
        try:
            m = Manifold.load(path)
        except ConfigError as exc:
            log.warning("cached ESM unreadable, rebuilding it: %s", exc)
        else:
            if m.key == manifold_key(vehicle, surface, settings):
                return m
            log.warning("cached ESM %s holds other parameters; rebuilding it", path)
    m = build(vehicle, surface, settings)
    try:
        m.save(path)
    except OSError as exc:   # a read-only cache is not fatal
        log.warning("could not cache ESM at %s: %s", path, exc)
    return m
