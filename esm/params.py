"""Typed vehicle and surface parameters, loaded from YAML data files.

Shipped files live in ``esm/data/vehicles`` and ``esm/data/surfaces``; users
add their own cars and surfaces as YAML without touching Python. Every key
carries its unit in its name (SI units throughout).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from esm.common.strict_yaml import field, load_dataclass, resolve_named_file
from esm.common.errors import ConfigError

DATA_DIR = Path(__file__).resolve().parent / "data"
VEHICLE_DIR = DATA_DIR / "vehicles"
SURFACE_DIR = DATA_DIR / "surfaces"


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """Planar single-track rear-wheel-drive car (MODEL.md section 1)."""

    name: str = field(str, doc="identifier of the car")
    mass_kg: float = field(float, "kg", positive=True, doc="total mass m")
    yaw_inertia_kgm2: float = field(float, "kg m^2", positive=True, doc="yaw moment of inertia Jz")
    lf_m: float = field(float, "m", positive=True, doc="CoG to front axle")
    lr_m: float = field(float, "m", positive=True, doc="CoG to rear axle")
    cog_height_m: float = field(float, "m", low=0.0, doc="CoG height h (load transfer)")
    gravity_mps2: float = field(float, "m/s^2", positive=True, doc="gravitational acceleration g")
    length_m: float = field(float, "m", positive=True, doc="footprint length, centred on the CoG")
    width_m: float = field(float, "m", positive=True, doc="footprint width, centred on the CoG")
    delta_max_rad: float = field(float, "rad", positive=True, high=1.5, doc="steering bound |delta| <= delta_max")
    lam_min: float = field(float, "", low=-0.99, doc="lower bound of rear longitudinal slip")
    lam_max: float = field(float, "", doc="upper bound of rear longitudinal slip")
    v_min_mps: float = field(float, "m/s", positive=True, doc="lowest modelled speed")
    v_max_mps: float = field(float, "m/s", positive=True, doc="top speed of the car")

    def validate(self, where: str) -> None:
        """Cross-field checks; raise :class:`ConfigError` naming ``where``."""
        if not self.lam_min < self.lam_max:
            raise ConfigError(f"{where}: field 'lam_min' ({self.lam_min}) must be < 'lam_max' ({self.lam_max})")
        if not self.v_min_mps < self.v_max_mps:
            raise ConfigError(f"{where}: field 'v_min_mps' ({self.v_min_mps}) must be < 'v_max_mps' ({self.v_max_mps})")

    @property
    def wheelbase_m(self) -> float:
        """L = lf + lr [m]."""
        return self.lf_m + self.lr_m

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Surface:
    """Road surface as isotropic combined-slip Magic Formula coefficients.

    MF(s) = D sin(C atan(B s - E (B s - atan(B s)))), s the combined slip.
    """

    name: str = field(str, doc="identifier of the surface")
    B: float = field(float, "", positive=True, doc="stiffness factor")
    C: float = field(float, "", positive=True, doc="shape factor")
    D: float = field(float, "", positive=True, high=3.0, doc="peak friction coefficient")
    E: float = field(float, "", high=1.0, doc="curvature factor")
    source: str = field(str, doc="where the coefficients come from (citation)")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def load_vehicle(name_or_path: str | Path = "reference_car") -> Vehicle:
    """Load a :class:`Vehicle` by shipped name or from a YAML path."""
    return load_dataclass(Vehicle, resolve_named_file(name_or_path, VEHICLE_DIR, "vehicle"))


def load_surface(name_or_path: str | Path = "gravel") -> Surface:
    """Load a :class:`Surface` by shipped name or from a YAML path."""
    return load_dataclass(Surface, resolve_named_file(name_or_path, SURFACE_DIR, "surface"))


def params_key(*objs: object) -> str:
    """Short stable hash of parameter dataclasses / dicts (cache keys)."""
    blob = json.dumps([o.to_dict() if hasattr(o, "to_dict") else o for o in objs], sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
