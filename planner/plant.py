"""The plant: the car the drive really drives, as data.

A plant file (YAML, strict: :mod:`esm.common.strict_yaml`) says what the
true car is (``vehicle:``, ``surface:``, shipped names or files relative to
the plant file; default the nominal ``reference_car`` on ``gravel``) and how
its inputs and measurements differ from the planner's ideal:

* ``steer_tau_s``, ``slip_tau_s``: first-order lags of the steering and of the
  rear slip (0 = none: the input acts at once);
* ``steer_rate_max_radps``: rate limit of the applied steering (0 = no limit;
  the strict loader takes finite numbers only, so "none" is spelled 0);
* ``dead_time_s``: both inputs act this long after they are commanded;
* ``noise_sigma``: standard deviations of Gaussian noise on each measured
  state, drawn from ``numpy.random.default_rng(noise_seed)``.

A file may start with ``base: NAME|FILE`` (a shipped plant of
``planner/plants`` or a path relative to the file) and give only the keys it
changes; inside ``noise_sigma`` too, key by key. A model mismatch (mass,
inertia, tyre coefficients) is a plant whose ``vehicle:`` or ``surface:``
names another file.

:func:`actuator_response` is the actuators' exact response to a held
command, shared by the plant (:class:`PlantSimulator`, the true car
integrated one control step at a time) and its controller
(:mod:`planner.tracking`).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from collections import deque
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from esm.common.errors import ConfigError
from esm.common.strict_yaml import (Field, check_mapping, check_partial, field, load_layered, resolve_named_file,
                                    schema_of)
from esm.model import STATE_NAMES, InputIndex, StateIndex, casadi_state_derivative
from esm.params import SURFACE_DIR, VEHICLE_DIR, Surface, Vehicle, load_surface, load_vehicle
from esm.simulate import rk4_step
from planner.errors import PlannerError

PLANT_DIR = Path(__file__).resolve().parent / "plants"
DEFAULT_PLANT = "ideal"
PLANT_SUBSTEPS = 10
"""RK4 steps of the true car per control step (2 ms at 50 Hz, the step of :func:`esm.simulate.simulate`)."""
N_STATES, N_INPUTS = len(StateIndex), len(InputIndex)


@dataclasses.dataclass(frozen=True)
class NoiseSigma:
    """Standard deviations of the measurement noise, one per state
    (ordered as :class:`esm.model.StateIndex`)."""

    x_m: float = field(float, "m", low=0.0, doc="global x of the CoG")
    y_m: float = field(float, "m", low=0.0, doc="global y of the CoG")
    psi_rad: float = field(float, "rad", low=0.0, doc="yaw angle")
    v_mps: float = field(float, "m/s", low=0.0, doc="speed")
    beta_rad: float = field(float, "rad", low=0.0, doc="side-slip angle")
    yaw_rate_radps: float = field(float, "rad/s", low=0.0, doc="yaw rate")

    def as_array(self) -> np.ndarray:
        """(6,) the sigmas ordered as :class:`esm.model.StateIndex` (the
        fields are named as :data:`esm.model.STATE_NAMES`)."""
        out = np.empty(N_STATES)
        for index, name in zip(StateIndex, STATE_NAMES):
            out[index] = getattr(self, name)
        return out

    @property
    def any(self) -> bool:
        """True if any state is measured with noise."""
        return bool(np.any(self.as_array() > 0.0))


#: The keys of a plant file (``base`` aside). ``vehicle``/``surface`` are
#: optional even in a complete file (default: the nominal car and surface).
PLANT_SCHEMA: dict[str, Field] = {
    "vehicle": Field(str, required=False, default="reference_car"),
    "surface": Field(str, required=False, default="gravel"),
    "steer_tau_s": Field(float, "s", low=0.0, high=10.0),
    "steer_rate_max_radps": Field(float, "rad/s", low=0.0),
    "slip_tau_s": Field(float, "s", low=0.0, high=10.0),
    "dead_time_s": Field(float, "s", low=0.0, high=1.0),
    "noise_sigma": Field(dict),
    "noise_seed": Field(int, "", low=0),
}


def _by_input(delta: float, lam: float) -> np.ndarray:
    """(2,) one value per input, ordered as :class:`esm.model.InputIndex`."""
    out = np.empty(N_INPUTS)
    out[InputIndex.DELTA], out[InputIndex.LAM] = delta, lam
    return out


@dataclasses.dataclass(frozen=True)
class Plant:
    """The true car and its actuators and sensors (see the module docstring)."""

    name: str
    """Name of the plant (its file's stem)."""
    file: str
    """The plant file it was loaded from."""
    vehicle: Vehicle
    """The true car the plant integrates (may differ from the planner's)."""
    surface: Surface
    """The true surface the plant integrates."""
    vehicle_file: str
    """``vehicle:`` as resolved: a shipped name or a file path."""
    surface_file: str
    """``surface:`` as resolved: a shipped name or a file path."""
    steer_tau_s: float
    """Time constant of the steering's first-order lag [s] (0 = no lag)."""
    steer_rate_max_radps: float
    """Largest rate of the applied steering [rad/s] (0 = no limit)."""
    slip_tau_s: float
    """Time constant of the rear slip's first-order lag [s] (0 = no lag)."""
    dead_time_s: float
    """Dead time of both inputs [s]: the plant applies the command issued this long before."""
    noise_sigma: NoiseSigma
    """Standard deviations of the Gaussian measurement noise, per state."""
    noise_seed: int
    """Seed of ``numpy.random.default_rng`` drawing the noise [-]."""

    @property
    def steer_rate_limit_radps(self) -> float:
        """The steering rate limit [rad/s], ``inf`` when there is none."""
        return self.steer_rate_max_radps if self.steer_rate_max_radps > 0 else math.inf

    @property
    def tau_s(self) -> np.ndarray:
        """(2,) lag time constants [s] ordered as :class:`esm.model.InputIndex`."""
        return _by_input(self.steer_tau_s, self.slip_tau_s)

    @property
    def rate_limit(self) -> np.ndarray:
        """(2,) rate limits of the applied inputs (per second) ordered as
        :class:`esm.model.InputIndex`; the rear slip has none (``inf``)."""
        return _by_input(self.steer_rate_limit_radps, math.inf)

    def is_perfect_for(self, vehicle: Vehicle, surface: Surface) -> bool:
        """True if this plant drives exactly what a planner for ``vehicle``
        on ``surface`` plans: no lag, rate limit, dead time or noise, and
        the same car and surface. The drive then uses perfect actuation."""
        return (self.steer_tau_s == 0.0 and self.slip_tau_s == 0.0 and self.steer_rate_max_radps == 0.0
                and self.dead_time_s == 0.0 and not self.noise_sigma.any
                and self.vehicle == vehicle and self.surface == surface)

    def on_nominal(self, vehicle: Vehicle, surface: Surface) -> "Plant":
        """This plant driving the planner's ``vehicle`` (``surface``) as its
        truth wherever the plant file left ``vehicle:`` (``surface:``) at the
        format's default: ``ideal`` and ``lagged`` name no car or surface of
        their own, so on snow they drive snow, not gravel. A plant that names
        a file (the mismatch plants) keeps its own truth."""
        changes: dict[str, Any] = {}
        if self.vehicle_file == PLANT_SCHEMA["vehicle"].default:
            changes |= {"vehicle": vehicle, "vehicle_file": vehicle.name}
        if self.surface_file == PLANT_SCHEMA["surface"].default:
            changes |= {"surface": surface, "surface_file": surface.name}
        return dataclasses.replace(self, **changes) if changes else self

    def to_dict(self) -> dict[str, Any]:
        """The resolved plant as plain data (for summary.json)."""
        return {"name": self.name, "file": self.file, "vehicle_file": self.vehicle_file,
                "surface_file": self.surface_file, "vehicle": self.vehicle.to_dict(),
                "surface": self.surface.to_dict(), "steer_tau_s": self.steer_tau_s,
                "steer_rate_max_radps": self.steer_rate_max_radps, "slip_tau_s": self.slip_tau_s,
                "dead_time_s": self.dead_time_s, "noise_sigma": dataclasses.asdict(self.noise_sigma),
                "noise_seed": self.noise_seed}


def _data_file(path: Path, key: str, value: str, folder: Path) -> str:
    """A ``vehicle:``/``surface:`` entry of the plant file ``path``: a
    shipped name stays as it is; a path is taken relative to the plant
    file's folder and must exist."""
    looks_like_path = Path(value).suffix in (".yaml", ".yml") or "/" in value or "\\" in value
    if not looks_like_path:
        if not (folder / f"{value}.yaml").is_file():
            shipped = ", ".join(sorted(p.stem for p in folder.glob("*.yaml")))
            raise ConfigError(f"{path}: field '{key}' is {value!r}, not a shipped {key} "
                              f"(shipped: {shipped}; or give a path to a .yaml file relative to this file)")
        return value
    target = Path(value) if Path(value).is_absolute() else path.parent / value
    if not target.is_file():
        raise ConfigError(f"{path}: field '{key}': file {value!r} not found ({target} is not a file)")
    return str(target)


def _check_plant_file(path: Path, data: dict[str, Any], complete: bool) -> dict[str, Any]:
    """The checked own keys of one plant file (see :func:`load_plant`)."""
    where = str(path)
    values = check_mapping(where, data, PLANT_SCHEMA) if complete else check_partial(where, data, PLANT_SCHEMA)
    for key, folder in (("vehicle", VEHICLE_DIR), ("surface", SURFACE_DIR)):
        if key in data:
            values[key] = _data_file(path, key, values[key], folder)
    if "noise_sigma" in values:
        sigma_where = f"{where} [noise_sigma]"
        schema = schema_of(NoiseSigma)
        values["noise_sigma"] = (check_mapping(sigma_where, values["noise_sigma"], schema) if complete
                                 else check_partial(sigma_where, values["noise_sigma"], schema))
    return values


def load_plant(name_or_path: str | Path = DEFAULT_PLANT) -> Plant:
    """Load a :class:`Plant` by shipped name (``ideal``, ``lagged``) or from
    a YAML file, following its ``base:`` chain.

    Raises:
        ConfigError: unknown or missing key, wrong type, value out of range
            (e.g. a negative time constant), a missing base or data file, a
            base cycle; the message names the file and the field. Errors in
            the vehicle or surface file name that file.
    """
    path = resolve_named_file(name_or_path, PLANT_DIR, "plant")
    values = load_layered(path, shipped_dir=PLANT_DIR, kind="plant", check=_check_plant_file)
    sigma = NoiseSigma(**values["noise_sigma"])
    vehicle, surface = load_vehicle(values["vehicle"]), load_surface(values["surface"])
    return Plant(name=path.stem, file=str(path), vehicle=vehicle, surface=surface,
                 vehicle_file=values["vehicle"], surface_file=values["surface"],
                 steer_tau_s=values["steer_tau_s"], steer_rate_max_radps=values["steer_rate_max_radps"],
                 slip_tau_s=values["slip_tau_s"], dead_time_s=values["dead_time_s"], noise_sigma=sigma,
                 noise_seed=values["noise_seed"])


def dead_time_steps(plant: Plant, step_s: float) -> int:
    """The plant's dead time in control steps of ``step_s`` [s].

    Raises:
        ConfigError: the dead time is not a whole multiple of the step
            (naming the plant file and the field).
    """
    q = plant.dead_time_s / step_s
    n = int(round(q))
    if abs(q - n) > 1e-9 * max(1.0, q):
        raise ConfigError(f"{plant.file}: field 'dead_time_s' [s] ({plant.dead_time_s}) must be a whole "
                          f"multiple of the control step {step_s} s")
    return n


def actuator_response(a0: np.ndarray, target: np.ndarray, t_s: np.ndarray, tau_s: np.ndarray,
                      rate_max: np.ndarray) -> np.ndarray:
    """Applied inputs at times ``t_s`` after a command ``target`` started to
    act on actuators at ``a0``: a first-order lag (time constant ``tau_s``)
    whose rate is limited to ``rate_max`` (per second), solved exactly.

    The rate limit binds while ``|target - a| > rate_max tau``: the input
    ramps at ``rate_max`` until that gap, then closes it exponentially. With
    ``tau = 0`` the input jumps (ramps at the rate limit, if finite) to the
    target; at ``t = 0`` it then already holds the target (the value right
    after the command acts).

    Args:
        a0, target, tau_s, rate_max: (2,) per input (:class:`esm.model.InputIndex`).
        t_s: (n,) times since the command started to act [s], >= 0.

    Returns:
        (n, 2) the applied inputs.
    """
    t = np.asarray(t_s, dtype=float)[:, None]
    a0, target = np.asarray(a0, dtype=float), np.asarray(target, dtype=float)
    gap = target - a0
    sign, size = np.sign(gap), np.abs(gap)
    rate = np.asarray(rate_max, dtype=float)
    tau = np.asarray(tau_s, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        knee = np.where(np.isfinite(rate), rate * tau, math.inf)          # gap below which the lag is free
        t_ramp = np.where(size > knee, (size - knee) / rate, 0.0)         # time spent on the rate limit
        ramp = a0 + sign * np.minimum(np.where(np.isfinite(rate), rate * t, math.inf), size)
        free_gap = np.minimum(size, knee)
        decay = np.where(tau > 0, np.exp(-np.maximum(t - t_ramp, 0.0) / np.where(tau > 0, tau, 1.0)), 0.0)
        lagged = target - sign * free_gap * decay
    out = np.where(t < t_ramp, ramp, lagged)
    return np.where(size == 0.0, a0, out)


def through_dead_time(buffer: deque, command: np.ndarray) -> np.ndarray:
    """The command that acts from now when ``command`` is issued now: with
    a dead time, the oldest one in ``buffer`` (its commands still travelling,
    one per control step), which ``command`` joins; without one (an empty
    buffer), ``command`` itself."""
    if not buffer:
        return command
    buffer.append(command)
    return buffer.popleft()


@functools.lru_cache(maxsize=16)
def plant_step_function(vehicle: Vehicle, surface: Surface, step_s: float,
                        substeps: int = PLANT_SUBSTEPS) -> ca.Function:
    """CasADi function ``(x0 (6), U (2 x (2 substeps + 1))) -> x1 (6)``: the
    full model over one step of ``step_s`` [s], ``substeps`` RK4 steps of
    :func:`esm.simulate.rk4_step`. ``U`` holds the applied inputs at every
    half sub-step (its columns at ``0, h/2, h, ..., substeps h``), the RK4
    stages' inputs. Built once per car, surface, step and substeps in a
    process (a CasADi function never changes; :mod:`esm.common.memo` says why)."""
    h = step_s / substeps
    x0 = ca.SX.sym("x0", N_STATES)
    U = ca.SX.sym("U", N_INPUTS, 2 * substeps + 1)
    x = x0
    for i in range(substeps):
        stage = {0.0: U[:, 2 * i], 0.5 * h: U[:, 2 * i + 1], h: U[:, 2 * i + 2]}
        x = rk4_step(lambda t, xs, stage=stage: casadi_state_derivative(vehicle, surface, xs, stage[t]), 0.0, x, h)
    return ca.Function("plant_step", [x0, U], [x], ["x0", "U"], ["x1"])



class PlantSimulator:
    """The true car of a :class:`Plant`, stepped one control step at a time.

    State: the true car's state, the applied inputs (the lags' outputs), the
    commands still in the dead-time buffer, and the noise generator. Each
    step: :meth:`issue` a command (it enters the buffer; the one that leaves
    it acts from now on), then :meth:`advance` integrates the true car
    (``substeps`` RK4 steps of :func:`plant_step_function`) with the inputs
    the actuators apply along the way (:func:`actuator_response`, exact).

    Args:
        plant: the plant.
        step_s: control step [s] (the dead time must be a whole number of them).
        x0: (6,) true state at the start (:class:`esm.model.StateIndex`).
        a0: (2,) applied inputs at the start; the buffer starts full of them.
        substeps: RK4 steps per control step.
    """

    def __init__(self, plant: Plant, step_s: float, x0: np.ndarray, a0: np.ndarray,
                 substeps: int = PLANT_SUBSTEPS):
        self.plant, self.step_s = plant, float(step_s)
        self.delay = dead_time_steps(plant, self.step_s)
        self._step = plant_step_function(plant.vehicle, plant.surface, self.step_s, substeps)
        self.stage_t = 0.5 * (self.step_s / substeps) * np.arange(2 * substeps + 1)
        self.tau, self.rate = plant.tau_s, plant.rate_limit
        self._sigma = plant.noise_sigma.as_array()
        self._rng = np.random.default_rng(plant.noise_seed)
        self.x = np.asarray(x0, dtype=float).copy()
        self.a = np.asarray(a0, dtype=float).copy()
        self.buffer: deque[np.ndarray] = deque(self.a.copy() for _ in range(self.delay))
        self.acting = self.a.copy()

    def issue(self, command: np.ndarray) -> np.ndarray:
        """Issue ``command`` (2,) now; return the command that acts from now
        (the one issued ``dead_time_s`` ago)."""
        self.acting = through_dead_time(self.buffer, np.asarray(command, dtype=float).copy())
        return self.acting

    def applied(self) -> np.ndarray:
        """(2,) the applied inputs right after the acting command took over
        (with no lag and no rate limit: that command itself)."""
        return actuator_response(self.a, self.acting, np.zeros(1), self.tau, self.rate)[0]

    def advance(self) -> np.ndarray:
        """Integrate one control step under the acting command; return the
        new true state (6,).

        Raises:
            PlannerError: the speed left the model's domain (v <= 0) or the
                state is not finite.
        """
        U = actuator_response(self.a, self.acting, self.stage_t, self.tau, self.rate)
        x1 = np.asarray(self._step(self.x, U.T)).ravel()
        if not (np.all(np.isfinite(x1)) and x1[StateIndex.V] > 0):
            raise PlannerError(f"plant: the true car's speed fell to {x1[StateIndex.V]:.3g} m/s; "
                               "the model needs v > 0")
        self.x, self.a = x1, U[-1]
        return self.x.copy()

    def measure(self) -> np.ndarray:
        """(6,) the measured state: the true state plus Gaussian noise of
        the plant's sigmas (one draw of six normals per call when any sigma
        is positive)."""
        if not np.any(self._sigma > 0):
            return self.x.copy()
        return self.x + self._rng.normal(0.0, 1.0, len(StateIndex)) * self._sigma


__all__ = ["DEFAULT_PLANT", "NoiseSigma", "PLANT_DIR", "PLANT_SCHEMA", "PLANT_SUBSTEPS", "Plant", "PlantSimulator",
           "actuator_response", "dead_time_steps", "load_plant", "plant_step_function", "through_dead_time"]
