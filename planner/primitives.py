"""Motion primitives: the children of a node, in the node's body frame.

Four families (the first three after the paper's section "Node expansion"):

* **ESM** -- new steady states ``(beta, r)`` sampled around the current one
  on a pattern that is denser near it, snapped to a fixed lattice, ``v`` from
  the ESM map (plus optional offsets); samples outside the manifold, on the
  ``beta * r > 0`` branch, or with ``|dv| / Ts`` beyond the car's traction or
  braking limit (:func:`esm.limits.longitudinal_limits`) are rejected. The
  dynamic states move linearly from the start to the target over the
  primitive; the inputs ramp linearly from the start's inputs to the target
  equilibrium's (from the maps).
* **straight** -- the limit ``beta = r = 0`` with a range of speeds (the ESM
  needs ``|R| >= 10 m`` and masks the strip around ``r = 0``), so the car can
  speed up to ``v_max`` and brake on straights; the rear slip is the one that
  produces the primitive's constant acceleration on the straight (full model).
  With ``primitives.straight_slip_ramp`` (tracked plans) the slip instead
  ramps from the start's at its rate limit and the speed follows the
  straight-line acceleration along that ramp, so the child's inputs
  reproduce its speed.
* **bicycle** -- near straight driving (``|beta| < beta_lin``, ``|r| <
  r_lin``): constant ``(delta, lam)`` over the ranges of the ESM's linear
  region, integrated (RK4) with the linear-tyre single-track model
  (:func:`esm.model.linear_dynamics`, stiffnesses from the Magic Formula).

* **transient** -- full-model ramp-and-hold inputs over the whole input box
  (:mod:`planner.transient`): drift entries, flips and exits, exact for
  their inputs; end states snapped to the lattices.

For the first three families ``x, y, psi`` follow from the kinematics (MODEL.md eq. 1),
integrated with the trapezoid rule at the integration step. Everything here
depends only on the start's dynamic state and inputs, not on its pose, so a
:class:`PrimitiveLibrary` caches one :class:`PrimitiveBatch` per start. The
targets of the ESM and straight families lie on a lattice, so the dynamic
states of most nodes repeat exactly and the cache hits often; the cache is
exact (no rounding of the start state).
"""
from __future__ import annotations

import dataclasses
import enum
import logging
from typing import Callable, NamedTuple

import numpy as np

from esm.limits import LongitudinalLimits, longitudinal_limits
from esm.manifold import Manifold
from esm.model import StateIndex as S
from esm.model import dynamics, kinematics, linear_dynamics, linear_tyre
from esm.params import Surface, Vehicle
from esm.simulate import rk4_step
from planner.config import PlannerConfig
from planner.ramp_kernel import RampKernel
from planner.road.footprint import footprint_corners_xy
from planner.transient import TransientModel

log = logging.getLogger(__name__)


class Family(enum.IntEnum):
    """Which family a primitive belongs to."""

    ESM = 0
    STRAIGHT = 1
    BICYCLE = 2
    TRANSIENT = 3
    #: Not a primitive: a stretch of a refined plan (:mod:`planner.refine`),
    #: so the family share of a drive counts the time driven on refined plans.
    REFINED = 4
    #: Not a primitive: the first stretch of a closed-loop plan searched from
    #: where the controller brings the measured car back onto the committed
    #: reference (``closed_loop.recovery_root``; :mod:`planner.drive`).
    TRACKED = 5


class StartKey(NamedTuple):
    """Dynamic state and inputs a primitive starts from (the cache key)."""

    v_mps: float
    beta_rad: float
    r_radps: float
    delta_rad: float
    lam: float


@dataclasses.dataclass(frozen=True)
class PrimitiveBatch:
    """All children of one start, in the start's body frame (origin at the
    start CoG, x axis along the start heading). Arrays have one row per child
    (``C`` rows); ``K`` columns are the road-check sub-steps (the last one is
    the end of the primitive).

    Attributes:
        family: (C,) :class:`Family` values.
        v_mps, beta_rad, r_radps, delta_rad, lam: (C,) end dynamic state and inputs.
        x_m, y_m, psi_rad: (C,) end pose relative to the start.
        xc_m, yc_m, psic_rad: (C, K) poses at the check sub-steps.
        stray_m: (C,) largest distance of a footprint corner, at any
            integration step, from the chord between the two road checks
            around it [m] (see :meth:`PrimitiveLibrary._between_checks`).
        chord_m: (C,) longest such chord [m].
        corner_x_m, corner_y_m: (C, 4K) the footprint's corners at the check
            sub-steps (corner by corner within each sub-step, as
            :func:`planner.road.footprint.footprint_corners_xy`); placing the
            batch at a node's pose is then a rotation and a shift of these.
        side_speed_max_mps: (C,) largest sideways speed ``v |sin(beta)|``
            (the body-frame lateral velocity) over every output sample [m/s],
            which the search bounds with ``primitives.side_speed_max_mps``
            (NaN when that is 0: not computed).
    """

    family: np.ndarray
    v_mps: np.ndarray
    beta_rad: np.ndarray
    r_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    psi_rad: np.ndarray
    xc_m: np.ndarray
    yc_m: np.ndarray
    psic_rad: np.ndarray
    stray_m: np.ndarray
    chord_m: np.ndarray
    corner_x_m: np.ndarray
    corner_y_m: np.ndarray
    side_speed_max_mps: np.ndarray

    def __len__(self) -> int:
        return len(self.family)


@dataclasses.dataclass(frozen=True)
class FineSamples:
    """One primitive at every integration step, relative to its start pose.

    Attributes:
        x_m, y_m, psi_rad: (M+1,) pose relative to the start.
        v_mps, beta_rad, r_radps: (M+1,) dynamic states.
        delta_rad, lam: (M+1,) inputs.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    psi_rad: np.ndarray
    v_mps: np.ndarray
    beta_rad: np.ndarray
    r_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray


def _mirrored(offsets: tuple[float, ...]) -> np.ndarray:
    """Sorted unique values ``{-o, +o}`` of non-negative offsets."""
    a = np.abs(np.asarray(offsets, dtype=float))
    return np.unique(np.concatenate([-a, a]))


class PrimitiveLibrary:
    """Generates (and caches) the children of a start dynamic state.

    Args:
        manifold: the ESM of the car on the surface.
        vehicle, surface: the car and the surface (for the limits, the linear
            tyre and the straight-line slip).
        config: planner settings.
        limits: longitudinal limits (computed from the model if not given).
        max_cache_entries: the cache is cleared when it grows beyond this.
        compiled: compile the transient rollouts and the ramp families' rules
            (:mod:`planner.ramp_kernel`) to C (cached on disk, see
            :mod:`esm.common.compiled`); False runs the rollouts in CasADi's
            virtual machine and the ramp rules in numpy (the reference). The
            transients are the same either way, bit for bit, and so are the
            ramp poses; the drivability gap agrees to rounding.
        threads: threads that evaluate a transient batch (the same children
            for any number).
    """

    def __init__(self, manifold: Manifold, vehicle: Vehicle, surface: Surface, config: PlannerConfig,
                 limits: LongitudinalLimits | None = None, max_cache_entries: int = 20000,
                 compiled: bool = True, threads: int = 1):
        self.config = config
        self.vehicle = vehicle
        self.surface = surface
        self.maps = manifold.maps
        self.limits = limits or longitudinal_limits(vehicle, surface)
        self.tyre = linear_tyre(vehicle, surface)
        cfg = config
        self.Ts = cfg.timing.primitive_duration_s
        self.dt = cfg.timing.integration_step_s
        self.M = cfg.timing.steps_per_primitive
        self.check_stride = int(round(cfg.timing.check_step_s / self.dt))
        self.check_idx = np.arange(self.check_stride, self.M + 1, self.check_stride)
        # Input grid over the whole input box for the drivability check.
        # The grid always holds the zero input (holding speed on a straight).
        du = np.union1d(np.linspace(-vehicle.delta_max_rad, vehicle.delta_max_rad, cfg.primitives.feasibility_n_delta), [0.0])
        dl = np.union1d(np.linspace(vehicle.lam_min, vehicle.lam_max, cfg.primitives.feasibility_n_lam),
                        [0.0] if vehicle.lam_min <= 0.0 <= vehicle.lam_max else [])
        self._input_grid = (du, dl)
        #: Lever [m] that scales a yaw-acceleration gap to m/s^2 in :meth:`ramp_inputs`: the
        #: wheelbase (measured on U-turn plans: a shorter lever, such as the radius of
        #: gyration, leaves larger heading errors, a longer one gains little).
        self._yaw_lever_m = float(vehicle.wheelbase_m)
        #: Largest input change [rad, -] within one primitive at the rate limits.
        self.delta_reach_rad = cfg.primitives.delta_rate_max_radps * self.Ts
        self.lam_reach = cfg.primitives.lam_rate_max_ps * self.Ts
        self.dv_up_max = self.limits.accel_max_mps2 * cfg.primitives.accel_limit_scale * self.Ts
        self.dv_down_max = self.limits.brake_max_mps2 * cfg.primitives.brake_limit_scale * self.Ts
        # Target pattern, in lattice steps.
        rb = np.rint(_mirrored(cfg.primitives.esm_beta_offsets_rad) / cfg.primitives.lattice_beta_rad).astype(np.int64)
        rr = np.rint(_mirrored(cfg.primitives.esm_r_offsets_radps) / cfg.primitives.lattice_r_radps).astype(np.int64)
        gb, gr = np.meshgrid(np.unique(rb), np.unique(rr), indexing="ij")
        self._pat_b, self._pat_r = gb.ravel(), gr.ravel()
        self._speed_off = np.asarray(cfg.primitives.esm_speed_offsets_mps, dtype=float)
        self._straight_frac = np.unique(np.asarray(cfg.primitives.straight_speed_fractions, dtype=float))
        # Bicycle inputs over the ESM's linear region.
        self.bicycle_inputs: tuple[np.ndarray, np.ndarray] | None = None
        if cfg.primitives.bicycle_enabled:
            d_lo, d_hi, l_lo, l_hi = manifold.linear_region_inputs(cfg.primitives.bicycle_beta_lin_rad, cfg.primitives.bicycle_r_lin_radps)
            dd = np.linspace(d_lo, d_hi, cfg.primitives.bicycle_n_delta) if cfg.primitives.bicycle_n_delta > 1 else np.array([0.5 * (d_lo + d_hi)])
            ll = np.linspace(l_lo, l_hi, cfg.primitives.bicycle_n_lam) if cfg.primitives.bicycle_n_lam > 1 else np.array([0.5 * (l_lo + l_hi)])
            D, L = np.meshgrid(dd, ll, indexing="ij")
            self.bicycle_inputs = (D.ravel(), L.ravel())
            #: The linear region's input ranges, with the zero input, ``(delta_lo, delta_hi,
            #: lam_lo, lam_hi)``: a start whose inputs lie outside has no bicycle children
            #: (the inputs ramp from the start's, and the linear tyres hold only inside).
            self.bicycle_input_box = (min(d_lo, 0.0), max(d_hi, 0.0), min(l_lo, 0.0), max(l_hi, 0.0))
            sel = (np.abs(manifold.beta_rad) < cfg.primitives.bicycle_beta_lin_rad) & (np.abs(manifold.yaw_rate_radps) < cfg.primitives.bicycle_r_lin_radps)
            #: Largest lateral acceleration |v r| [m/s^2] of the ESM's linear-region equilibria.
            self.bicycle_a_lat_max = float(np.max(np.abs(manifold.v_mps[sel] * manifold.yaw_rate_radps[sel])))
        # Rear slip -> acceleration on the straight (full model), inverted.
        lam = np.linspace(self.limits.lam_brake, self.limits.lam_accel, 801)
        z = np.zeros_like(lam)
        acc = dynamics(vehicle, surface, np.full_like(lam, 10.0), z, z, z, lam).v_dot
        acc = np.maximum.accumulate(acc)          # monotone for the inversion
        self._acc_table, self._lam_table = acc, lam
        if cfg.primitives.straight_slip_ramp:
            #: The straight-line acceleration [m/s^2] over the whole rear-slip box
            #: (not made monotone: beyond the peak slip it falls), for the speed
            #: along a slip ramp (``primitives.straight_slip_ramp``).
            self._box_lam = np.linspace(vehicle.lam_min, vehicle.lam_max, 801)
            zb = np.zeros_like(self._box_lam)
            self._box_acc = dynamics(vehicle, surface, np.full_like(zb, 10.0), zb, zb, zb, self._box_lam).v_dot
            #: Candidate end slips of the straight family's slip ramps (where the
            #: acceleration rises with the slip, so the end speed does too).
            self._ramp_lam = np.linspace(self.limits.lam_brake, self.limits.lam_accel, 161)
        # Transient family: targets on an even grid over the whole input box.
        p = cfg.primitives
        self.transient: TransientModel | None = None
        if p.transient_enabled:
            ramp_steps = int(round(p.transient_ramp_s / self.dt))
            D, L = np.meshgrid(np.linspace(-vehicle.delta_max_rad, vehicle.delta_max_rad, p.transient_n_delta),
                               np.linspace(vehicle.lam_min, vehicle.lam_max, p.transient_n_lam), indexing="ij")
            self._transient_targets = (D.ravel(), L.ravel())
            substeps = int(round(p.transient_rk4_step_s / self.dt))
            self.transient = TransientModel(vehicle, surface, self.dt, self.M, ramp_steps,
                                            compiled=compiled, substeps=substeps, check_stride=self.check_stride,
                                            threads=threads, delta_rate_max_radps=p.delta_rate_max_radps,
                                            lam_rate_max_ps=p.lam_rate_max_ps)
        #: The ramp families' drivability, poses and stray, compiled (None:
        #: the numpy rules of this class, the reference).
        self.ramp_kernel: RampKernel | None = None
        if compiled:
            self.ramp_kernel = RampKernel(vehicle, surface, self.dt, self.M, self.check_stride, self._input_grid)
        self._cache: dict[StartKey, PrimitiveBatch] = {}
        self._fine_cache: dict[tuple[StartKey, int], FineSamples] = {}
        self._esm_target_cache: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}
        self._max_cache = int(max_cache_entries)
        self.cache_hits = 0
        self.cache_misses = 0

    # ------------------------------------------------------------ helpers

    def lam_for_acceleration(self, a_mps2: np.ndarray) -> np.ndarray:
        """Rear slip [-] giving the acceleration ``a`` [m/s^2] on the straight."""
        return np.interp(a_mps2, self._acc_table, self._lam_table)

    def _esm_targets(self, ib0: int, ir0: int) -> tuple[np.ndarray, ...]:
        """The ESM family's lattice targets around the lattice point
        ``(ib0, ir0)`` (indices of beta and r): ``(beta1, r1, v, delta,
        lam)`` of the equilibria there that turn the way they slip. They
        depend on the lattice point alone, so each is looked up once
        (cached; read-only arrays)."""
        hit = self._esm_target_cache.get((ib0, ir0))
        if hit is not None:
            return hit
        p = self.config.primitives
        beta1 = (ib0 + self._pat_b) * p.lattice_beta_rad
        r1 = (ir0 + self._pat_r) * p.lattice_r_radps
        keep = (beta1 * r1 < 0.0)
        beta1, r1 = beta1[keep], r1[keep]
        v_esm, d_esm, l_esm, valid = self.maps.lookup(beta1, r1)
        out = tuple(a[valid] for a in (beta1, r1, v_esm, d_esm, l_esm))
        for a in out:
            a.flags.writeable = False
        self._esm_target_cache[(ib0, ir0)] = out
        return out

    def _ramp_targets(self, k: StartKey):
        """Targets of the ESM and straight families: arrays
        ``(family, v1, beta1, r1, delta1, lam_start, lam1)``."""
        cfg = self.config
        v0 = k.v_mps
        fam, V, B, R, D1, LS, L1 = [], [], [], [], [], [], []
        # ESM: lattice around the nearest lattice point of the start.
        beta1, r1, v_esm, d_esm, l_esm = self._esm_targets(int(np.rint(k.beta_rad / cfg.primitives.lattice_beta_rad)),
                                                           int(np.rint(k.r_radps / cfg.primitives.lattice_r_radps)))
        if len(beta1):
            n_off = len(self._speed_off)
            v1 = (v_esm[:, None] + self._speed_off[None, :]).ravel()
            rep = lambda a: np.repeat(a, n_off)
            beta1, r1, d_esm, l_esm = rep(beta1), rep(r1), rep(d_esm), rep(l_esm)
            ok = ((v1 - v0 <= self.dv_up_max) & (v0 - v1 <= self.dv_down_max)
                  & (v1 >= self.vehicle.v_min_mps) & (v1 <= self.vehicle.v_max_mps)
                  & self._inputs_reachable(k, d_esm, l_esm))
            n = int(ok.sum())
            fam.append(np.full(n, Family.ESM, dtype=np.int8))
            V.append(v1[ok]); B.append(beta1[ok]); R.append(r1[ok]); D1.append(d_esm[ok])
            LS.append(np.full(n, k.lam)); L1.append(l_esm[ok])
        # Straight family: from any start within the configured reach of the
        # origin (the drivability check decides whether the car can really
        # straighten out within one primitive).
        if (abs(k.beta_rad) <= cfg.primitives.straight_reach_beta_rad + 1e-12
                and abs(k.r_radps) <= cfg.primitives.straight_reach_r_radps + 1e-12):
            q = cfg.primitives.lattice_v_mps
            frac = self._straight_frac
            raw = v0 + np.where(frac > 0, frac * self.dv_up_max, frac * self.dv_down_max)
            idx = np.where(frac > 0, np.floor(raw / q + 1e-9), np.where(frac < 0, np.ceil(raw / q - 1e-9), np.rint(raw / q)))
            v1 = np.unique(np.clip(idx * q, self.vehicle.v_min_mps, self.vehicle.v_max_mps))
            v1 = v1[(v1 - v0 <= self.dv_up_max + 1e-9) & (v0 - v1 <= self.dv_down_max + 1e-9)]
            if cfg.primitives.straight_slip_ramp:
                v1, lam_a = self._slip_ramp_targets(k, v1)
            else:
                lam_a = self.lam_for_acceleration((v1 - v0) / self.Ts)
            reach = self._inputs_reachable(k, np.zeros_like(v1), lam_a)
            v1, lam_a = v1[reach], lam_a[reach]
            n = len(v1)
            fam.append(np.full(n, Family.STRAIGHT, dtype=np.int8))
            V.append(v1); B.append(np.zeros(n)); R.append(np.zeros(n)); D1.append(np.zeros(n))
            LS.append(lam_a); L1.append(lam_a)
        if not fam:
            e = np.zeros(0)
            return np.zeros(0, dtype=np.int8), e, e, e, e, e, e
        return tuple(np.concatenate(a) for a in (fam, V, B, R, D1, LS, L1))

    def slip_ramp(self, k: StartKey, lam_end: np.ndarray) -> np.ndarray:
        """(C, M+1) rear slip [-] ramping from the start's ``k.lam`` to each
        ``lam_end`` at ``primitives.lam_rate_max_ps``, then held."""
        t = np.arange(self.M + 1) * self.dt
        c = self.config.primitives.lam_rate_max_ps * t
        return k.lam + np.clip(np.asarray(lam_end, dtype=float)[:, None] - k.lam, -c, c)

    def _slip_ramp_speeds(self, k: StartKey, lam_end: np.ndarray) -> np.ndarray:
        """(C, M+1) speed [m/s] from ``k.v_mps`` under :meth:`slip_ramp`: the
        straight-line acceleration of each slip, by the trapezoid rule."""
        a = np.interp(self.slip_ramp(k, lam_end), self._box_lam, self._box_acc)
        V = np.empty_like(a)
        V[:, 0] = k.v_mps
        V[:, 1:] = k.v_mps + np.cumsum(0.5 * (a[:, 1:] + a[:, :-1]) * self.dt, axis=1)
        return V

    def _slip_ramp_targets(self, k: StartKey, v1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The straight family's targets under ``primitives.straight_slip_ramp``:
        end speeds [m/s] (on the speed lattice) and the end slips whose ramps
        reach them. A target beyond what any ramp from ``k.lam`` reaches
        in one primitive is replaced by the reachable extreme, on the lattice
        inside it (from full throttle, full braking arrives only after the
        slip has come down)."""
        q = self.config.primitives.lattice_v_mps
        v_end = np.maximum.accumulate(self._slip_ramp_speeds(k, self._ramp_lam)[:, -1])
        lo, hi = np.ceil(v_end[0] / q - 1e-9) * q, np.floor(v_end[-1] / q + 1e-9) * q
        if lo > hi:
            e = np.zeros(0)
            return e, e
        v1 = np.unique(np.clip(v1, lo, hi))
        # v_end rises with the end slip; where it is flat, interp takes the first.
        return v1, np.interp(v1, v_end, self._ramp_lam)

    def _slip_ramp_profile(self, k: StartKey, v1: np.ndarray, lam_end: np.ndarray) -> np.ndarray:
        """(C, M+1) speed of straight children under the slip ramp, ending
        exactly on their lattice speeds ``v1`` (the interpolation's gap,
        well under a mm/s, spread linearly over the primitive)."""
        V = self._slip_ramp_speeds(k, lam_end)
        tau = np.arange(self.M + 1) / self.M
        return V + (np.asarray(v1, dtype=float) - V[:, -1])[:, None] * tau

    def _inputs_reachable(self, k: StartKey, delta_rad: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """(C,) True where the inputs ``(delta, lam)`` are within the rate
        limits' reach of the start's inputs in one primitive."""
        return ((np.abs(delta_rad - k.delta_rad) <= self.delta_reach_rad + 1e-12)
                & (np.abs(lam - k.lam) <= self.lam_reach + 1e-12))

    def rate_limited(self, u: np.ndarray, rate_max: float) -> np.ndarray:
        """The sequence (M+1,) nearest to ``u`` sample by sample whose steps
        stay within ``rate_max`` [1/s] times the output step, with the same
        first and last sample (which must be within reach of each other).

        Each sample is clipped into the band that both ends can reach at the
        limit and to within one step of the previous sample; the band keeps
        that range non-empty, so the sequence ends on ``u[-1]`` exactly.
        """
        c = rate_max * self.dt
        M = len(u) - 1
        j = np.arange(M + 1)
        lo = np.maximum(u[0] - c * j, u[-1] - c * (M - j))
        hi = np.minimum(u[0] + c * j, u[-1] + c * (M - j))
        out = np.empty_like(u)
        out[0] = u[0]
        for i in range(1, M + 1):
            out[i] = min(max(u[i], lo[i], out[i - 1] - c), hi[i], out[i - 1] + c)
        out[-1] = u[-1]
        return out

    def allowed_inputs(self, delta_rad: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Input sequences (M+1,) clipped to the input box, then
        :meth:`rate_limited` at the configured limits (the ends kept)."""
        pc, veh = self.config.primitives, self.vehicle
        d = np.clip(delta_rad, -veh.delta_max_rad, veh.delta_max_rad)
        lm = np.clip(lam, veh.lam_min, veh.lam_max)
        return self.rate_limited(d, pc.delta_rate_max_radps), self.rate_limited(lm, pc.lam_rate_max_ps)

    def drivable(self, V: np.ndarray, B: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(C,) True where each ramp's mean accelerations are within
        ``feasibility_tol_mps2`` of what the full model can produce at its
        states at the check fractions of the primitive (inputs searched over
        a grid of the input box)."""
        cfg = self.config
        C = V.shape[0]
        if C == 0:
            return np.zeros(0, dtype=bool)
        tol2 = cfg.primitives.feasibility_tol_mps2 ** 2
        # The tyres cannot accelerate the car harder than D g (|MF| <= D), so a
        # need beyond that plus the tolerance fails without the model; each
        # later check point is evaluated only on the children still standing.
        # Both only skip work: the answer is the same as checking everything.
        cap2 = (self.surface.D * self.vehicle.gravity_mps2 + cfg.primitives.feasibility_tol_mps2) ** 2
        ok = np.ones(C, dtype=bool)
        for frac in cfg.primitives.feasibility_check_fractions:
            j = int(np.rint(frac * self.M))
            idx = np.flatnonzero(ok)
            v, b, r = V[idx, j], B[idx, j], R[idx, j]
            need_long = (V[idx, -1] - V[idx, 0]) / self.Ts
            need_lat = v * (r + (B[idx, -1] - B[idx, 0]) / self.Ts)
            possible = need_long ** 2 + need_lat ** 2 <= cap2
            ok[idx[~possible]] = False
            idx, v, b, r = idx[possible], v[possible], b[possible], r[possible]
            need_long, need_lat = need_long[possible], need_lat[possible]
            if len(idx) == 0:
                break
            ok[idx] = self._grid_gap2(v, b, r, need_long, need_lat) <= tol2
        return ok

    def _grid_gap2(self, v: np.ndarray, b: np.ndarray, r: np.ndarray, need_long: np.ndarray,
                   need_lat: np.ndarray) -> np.ndarray:
        """(n,) smallest squared gap [(m/s^2)^2] between the needed
        accelerations (along, across the path) and the model's at ``(v, b,
        r)`` over the input grid: compiled (:class:`planner.ramp_kernel.RampKernel`),
        or numpy (the reference)."""
        if self.ramp_kernel is not None:
            return self.ramp_kernel.gap2(v, b, r, need_long, need_lat)
        # Inputs as a (delta column) x (lam row) grid: each tyre is then
        # evaluated on its own axis only (the front depends on delta, the
        # rear on lam), and just the loads and rigid-body sums on the grid.
        du, dl = self._input_grid
        s3 = (slice(None), None, None)
        dyn = dynamics(self.vehicle, self.surface, v[s3], b[s3], r[s3], du[:, None], dl[None, :])
        gx = dyn.v_dot - need_long[s3]
        gy = v[s3] * (dyn.beta_dot + r[s3]) - need_lat[s3]
        return np.min(gx * gx + gy * gy, axis=(1, 2))

    def _ramp_residual(self, v, b, r, dv, db, dr, delta, lam) -> np.ndarray:
        """(..., 3) gap [m/s^2] between the model's derivatives at ``(v, b,
        r)`` under ``(delta, lam)`` and the ramp's ``(dv, db, dr)``: along
        the path ``v' - dv``, across it ``v (beta' - db)``, and the yaw
        acceleration gap times the wheelbase."""
        dyn = dynamics(self.vehicle, self.surface, v, b, r, delta, lam)
        return np.stack([dyn.v_dot - dv, v * (dyn.beta_dot - db), (dyn.r_dot - dr) * self._yaw_lever_m], axis=-1)

    def ramp_inputs(self, V: np.ndarray, B: np.ndarray, R: np.ndarray, iterations: int = 8,
                    dv: np.ndarray | None = None):
        """Inputs ``(delta, lam)`` (M+1,) that drive a linear ramp of ``(v,
        beta, r)`` (M+1,) on the full model: at each sample, the admissible
        input whose derivatives come nearest the ramp's (least squares of
        :meth:`_ramp_residual`), from the best point of the drivability
        check's input grid, refined by projected Gauss-Newton steps. ``dv``:
        the speed's rate [m/s^2] per sample where the speed is not a linear
        ramp (default: the ramp's constant rate)."""
        veh = self.vehicle
        db, dr = ((A[-1] - A[0]) / self.Ts for A in (B, R))
        s3 = (slice(None), None, None)
        if dv is None:
            dv = dv3 = (V[-1] - V[0]) / self.Ts
        else:
            dv = np.asarray(dv, dtype=float)
            dv3 = dv[s3]
        du, dl = self._input_grid
        g = self._ramp_residual(V[s3], B[s3], R[s3], dv3, db, dr, du[:, None], dl[None, :])
        best = np.argmin(np.sum(g * g, axis=-1).reshape(len(V), -1), axis=1)
        lo, hi = np.array([-veh.delta_max_rad, veh.lam_min]), np.array([veh.delta_max_rad, veh.lam_max])
        u = np.column_stack([du[best // len(dl)], dl[best % len(dl)]]).astype(float)
        eps = 1e-6
        e = self._ramp_residual(V, B, R, dv, db, dr, u[:, 0], u[:, 1])
        for _ in range(iterations):
            J = np.stack([(self._ramp_residual(V, B, R, dv, db, dr, u[:, 0] + eps, u[:, 1]) - e) / eps,
                          (self._ramp_residual(V, B, R, dv, db, dr, u[:, 0], u[:, 1] + eps) - e) / eps], axis=-1)
            JtJ = np.einsum("nki,nkj->nij", J, J) + 1e-9 * np.eye(2)
            step = np.linalg.solve(JtJ, -np.einsum("nki,nk->ni", J, e)[..., None])[..., 0]
            u_new = np.clip(u + step, lo, hi)
            e_new = self._ramp_residual(V, B, R, dv, db, dr, u_new[:, 0], u_new[:, 1])
            better = np.sum(e_new ** 2, axis=-1) <= np.sum(e * e, axis=-1)
            u = np.where(better[:, None], u_new, u)
            e = np.where(better[:, None], e_new, e)             # the residual at the kept inputs
        return u[:, 0], u[:, 1]

    def bicycle_input_at(self, k: StartKey, delta_rad: np.ndarray, lam: np.ndarray, t_s):
        """Inputs of bicycle children at time ``t_s`` [s] into the primitive:
        from the start's inputs towards the children's ``(delta, lam)`` at
        the rate limits, then held (``t_s`` a number, or (M+1,) for (C, M+1))."""
        pc = self.config.primitives
        t = np.asarray(t_s, dtype=float)
        delta_rad, lam = np.asarray(delta_rad, dtype=float), np.asarray(lam, dtype=float)
        if t.ndim:
            delta_rad, lam = delta_rad[:, None], lam[:, None]
        d = k.delta_rad + np.clip(delta_rad - k.delta_rad, -pc.delta_rate_max_radps * t, pc.delta_rate_max_radps * t)
        lm = k.lam + np.clip(lam - k.lam, -pc.lam_rate_max_ps * t, pc.lam_rate_max_ps * t)
        return d, lm

    def _bicycle(self, k: StartKey, inputs: tuple[np.ndarray, np.ndarray] | None = None):
        """Bicycle family: (delta, lam, V, B, R) with V, B, R of shape (C, M+1),
        for the configured inputs (or the given ``(delta, lam)`` arrays): the
        inputs move from the start's to these at the rate limits, then hold
        (children beyond the limits' reach within a primitive are dropped)."""
        cfg = self.config
        if (self.bicycle_inputs is None or abs(k.beta_rad) >= cfg.primitives.bicycle_beta_lin_rad
                or abs(k.r_radps) >= cfg.primitives.bicycle_r_lin_radps):
            return None
        d_lo, d_hi, l_lo, l_hi = self.bicycle_input_box
        if not (d_lo - 1e-9 <= k.delta_rad <= d_hi + 1e-9 and l_lo - 1e-9 <= k.lam <= l_hi + 1e-9):
            return None
        delta, lam = self.bicycle_inputs if inputs is None else inputs
        reach = self._inputs_reachable(k, delta, lam)
        delta, lam = delta[reach], lam[reach]
        n = len(delta)
        h = cfg.primitives.bicycle_dt_s
        nb = int(round(self.Ts / h))
        x = np.empty((n, 3))
        x[:, 0], x[:, 1], x[:, 2] = k.v_mps, k.beta_rad, k.r_radps
        Vb, Bb, Rb = [x[:, 0]], [x[:, 1]], [x[:, 2]]
        vmin = self.vehicle.v_min_mps

        def f(t: float, x_: np.ndarray) -> np.ndarray:
            d_t, l_t = self.bicycle_input_at(k, delta, lam, t)
            return np.stack(linear_dynamics(self.vehicle, self.tyre, np.maximum(x_[:, 0], vmin), x_[:, 1], x_[:, 2],
                                            d_t, l_t), axis=-1)

        for j in range(nb):
            x = rk4_step(f, j * h, x, h)
            Vb.append(x[:, 0]); Bb.append(x[:, 1]); Rb.append(x[:, 2])
        v, b, r = x[:, 0], x[:, 1], x[:, 2]
        Vb, Bb, Rb = (np.stack(a, axis=1) for a in (Vb, Bb, Rb))       # (n, nb+1)
        # Linear interpolation onto the integration steps.
        m = self.M // nb
        j = np.arange(self.M + 1)
        lo = np.minimum(j // m, nb - 1)
        w = (j - lo * m) / m
        interp = lambda A: A[:, lo] * (1.0 - w) + A[:, lo + 1] * w
        # Keep the children inside the linear region the model is valid in:
        # end state within (beta_lin, r_lin), lateral acceleration never above
        # the largest of the ESM's equilibria in that region.
        a_lat = np.max(np.abs(Vb * Rb), axis=1)
        ok = ((v >= vmin) & (v <= self.vehicle.v_max_mps) & np.all(np.isfinite(Vb), axis=1)
              & (np.abs(b) < cfg.primitives.bicycle_beta_lin_rad) & (np.abs(r) < cfg.primitives.bicycle_r_lin_radps)
              & (a_lat <= self.bicycle_a_lat_max))
        return delta[ok], lam[ok], interp(Vb)[ok], interp(Bb)[ok], interp(Rb)[ok]

    def _compute(self, k: StartKey) -> PrimitiveBatch:
        """All children of ``k``: end states, check sub-steps, strays."""
        cfg = self.config
        # The transient rollouts start first: with threads they run on helper
        # threads while the ramp families are computed here. They are always
        # finished, so no helper works on a batch that is gone.
        pending = self._start_transient(k)
        try:
            parts = self._ramp_parts(k)
        finally:
            tr = self._finish_transient(pending)
        if tr is not None:
            # The model's end states are snapped to the lattices, so that the
            # children of a transient child share starts (and the cache).
            p = cfg.primitives
            snap = lambda a, q: np.rint(a / q) * q
            more = dict(family=np.full(len(tr.stray_m), Family.TRANSIENT, dtype=np.int8),
                        v_mps=snap(tr.v_end_mps, p.lattice_v_mps), beta_rad=snap(tr.beta_end_rad, p.lattice_beta_rad),
                        r_radps=snap(tr.r_end_radps, p.lattice_r_radps), delta_rad=tr.delta_end_rad, lam=tr.lam_end,
                        xc_m=tr.xc_m, yc_m=tr.yc_m, psic_rad=tr.psic_rad, stray_m=tr.stray_m, chord_m=tr.chord_m,
                        corner_x_m=tr.corner_x_m, corner_y_m=tr.corner_y_m,
                        side_speed_max_mps=self._side_speed_peaks(len(tr.stray_m), lambda: tr.side_speed_max_mps))
            parts = {name: np.concatenate([a, more[name]]) for name, a in parts.items()}
        else:
            parts = {name: a.copy() for name, a in parts.items()}
        xc, yc, pc = parts["xc_m"], parts["yc_m"], parts["psic_rad"]
        return PrimitiveBatch(x_m=xc[:, -1].copy(), y_m=yc[:, -1].copy(), psi_rad=pc[:, -1].copy(), **parts)

    def _ramp_parts(self, k: StartKey) -> dict:
        """The ramp families' children of ``k`` (ESM, straight, bicycle) that
        pass the drivability check: the :class:`PrimitiveBatch` fields."""
        fam, v1, b1, r1, d1, ls, l1 = self._ramp_targets(k)
        V, B, R, Dl, Lm = self._ramps(k, v1, b1, r1, d1, ls, l1, straight=fam == Family.STRAIGHT)
        bike = self._bicycle(k)
        if bike is not None:
            bd, bl, bV, bB, bR = bike
            nbk = len(bd)
            fam = np.concatenate([fam, np.full(nbk, Family.BICYCLE, dtype=np.int8)])
            V, B, R = np.vstack([V, bV]), np.vstack([B, bB]), np.vstack([R, bR])
            Dl = np.vstack([Dl, np.broadcast_to(bd[:, None], bV.shape)])
            Lm = np.vstack([Lm, np.broadcast_to(bl[:, None], bV.shape)])
        # Drivability: at check points along the ramp, the acceleration the
        # primitive asks for (v' along the path, v (r + beta') across it) must
        # be one the model can produce at that state with some admissible
        # input (delta, lam). Without this, a linear ramp of beta could swing
        # the velocity with no force to do it: e.g. turn the path right while
        # in a left-hand drift, where every tyre force points left of the
        # velocity.
        ci = self.check_idx
        feasible = self.drivable(V, B, R)
        if not np.all(feasible):
            fam, V, B, R, Dl, Lm = fam[feasible], V[feasible], B[feasible], R[feasible], Dl[feasible], Lm[feasible]
        if self.ramp_kernel is not None:
            rp = self.ramp_kernel.poses(V, B, R)                  # compiled: the same numbers as below
            xc, yc, pc, dev, chord = rp.xc_m, rp.yc_m, rp.psic_rad, rp.stray_m, rp.chord_m
            cx, cy = rp.corner_x_m, rp.corner_y_m
        else:
            X, Y, psi = self._poses(V, B, R)
            dev, chord = self._between_checks(X, Y, psi)
            xc, yc, pc = X[:, ci], Y[:, ci], psi[:, ci]
            cx, cy = (c.reshape(len(xc), 4 * len(ci)) for c in
                      footprint_corners_xy(xc, yc, pc, self.vehicle.length_m, self.vehicle.width_m))
        # End states of the ramp families lie on the lattices already.
        parts = dict(family=fam, v_mps=V[:, -1], beta_rad=B[:, -1], r_radps=R[:, -1], delta_rad=Dl[:, -1],
                     lam=Lm[:, -1], xc_m=xc, yc_m=yc, psic_rad=pc, stray_m=dev, chord_m=chord,
                     corner_x_m=cx, corner_y_m=cy,
                     side_speed_max_mps=self._side_speed_peaks(len(V), lambda: np.abs(V * np.sin(B)).max(axis=1)))
        return parts

    def _side_speed_peaks(self, n: int, peaks: Callable[[], np.ndarray]) -> np.ndarray:
        """(n,) the children's largest sideways speed ``v |sin(beta)|`` over
        their samples [m/s], as ``peaks()`` gives it; NaN when the bound is off
        (``primitives.side_speed_max_mps`` 0), without calling it."""
        if self.config.primitives.side_speed_max_mps <= 0.0:
            return np.full(n, np.nan)
        return peaks()

    def _ramps(self, k: StartKey, v1, b1, r1, d1, ls, l1, straight: np.ndarray | None = None):
        """Linear ramps (C, M+1) of ``v, beta, r`` from the start to the
        targets, and of the inputs from ``(k.delta, ls)`` to ``(d1, l1)``.
        With ``primitives.straight_slip_ramp``, the rows of ``straight``
        (a (C,) mask of straight children) take the speed of their slip
        ramp (:meth:`slip_ramp`) instead of a linear one."""
        tau = np.arange(self.M + 1) / self.M                               # (M+1,)
        V = k.v_mps + (v1 - k.v_mps)[:, None] * tau
        if straight is not None and self.config.primitives.straight_slip_ramp and np.any(straight):
            V[straight] = self._slip_ramp_profile(k, v1[straight], l1[straight])
        B = k.beta_rad + (b1 - k.beta_rad)[:, None] * tau
        R = k.r_radps + (r1 - k.r_radps)[:, None] * tau
        Dl = k.delta_rad + (d1 - k.delta_rad)[:, None] * tau
        Lm = ls[:, None] + (l1 - ls)[:, None] * tau
        return V, B, R, Dl, Lm

    def _poses(self, V: np.ndarray, B: np.ndarray, R: np.ndarray):
        """Pose ``(X, Y, psi)`` (C, M+1) relative to the start, from the
        dynamic states by the trapezoid rule (MODEL.md eq. 1)."""
        half_dt = 0.5 * self.dt
        psi = np.zeros_like(R)
        psi[:, 1:] = np.cumsum((R[:, 1:] + R[:, :-1]) * half_dt, axis=1)
        vx, vy = kinematics(V, B, psi)
        X = np.zeros_like(V); Y = np.zeros_like(V)
        X[:, 1:] = np.cumsum((vx[:, 1:] + vx[:, :-1]) * half_dt, axis=1)
        Y[:, 1:] = np.cumsum((vy[:, 1:] + vy[:, :-1]) * half_dt, axis=1)
        return X, Y, psi

    def _start_transient(self, k: StartKey):
        """Start the transient family's rollouts from ``k``
        (:meth:`planner.transient.TransientModel.start_summaries`); None when
        the family is off."""
        if self.transient is None:
            return None
        dT = np.append(self._transient_targets[0], k.delta_rad)        # the grid, and holding the start's inputs
        lT = np.append(self._transient_targets[1], k.lam)
        return self.transient.start_summaries(k.v_mps, k.beta_rad, k.r_radps, k.delta_rad, k.lam, dT, lT)

    def _finish_transient(self, pending):
        """Transient family: the :class:`planner.transient.TransientSummaries`
        of the children that stay within the speed range and end within the
        side-slip bound, or None when the family is off."""
        if pending is None:
            return None
        sm = pending.result()
        veh = self.vehicle
        finite = np.isfinite(sm.xc_m).all(axis=1) & np.isfinite(sm.yc_m).all(axis=1) & np.isfinite(sm.v_end_mps)
        pc = self.config.primitives
        v_top = veh.v_max_mps + pc.transient_speed_margin_mps
        ok = (finite & (sm.v_min_mps >= veh.v_min_mps) & (sm.v_max_mps <= v_top)
              & (np.abs(sm.beta_end_rad) <= pc.transient_beta_max_rad))
        if pc.transient_beta_peak_max_rad > 0.0:
            ok &= sm.beta_absmax_rad <= pc.transient_beta_peak_max_rad
        return dataclasses.replace(sm, **{f.name: getattr(sm, f.name)[ok] for f in dataclasses.fields(sm)})

    def _between_checks(self, X: np.ndarray, Y: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """How far a footprint corner strays between two road checks.

        The search checks the footprint only at the check sub-steps; the car
        is driven (and judged) at every integration step. Between two checks
        each corner follows a short path; this returns, per child, the largest
        distance of any corner sample from the chord between the two checks
        that enclose it, and the longest such chord [m]. Along a chord the
        edge distance is no lower than at its ends, less the chord's sagitta
        against the tightest inside edge (``chord^2 / (8 R_inside)``), so a
        child whose checked corners keep ``stray + chord^2/(8 R_inside)``
        inside the edges is on the road at every integration step.
        """
        C = X.shape[0]
        if C == 0:
            return np.zeros(0), np.zeros(0)
        cx, cy = footprint_corners_xy(X, Y, psi, self.vehicle.length_m, self.vehicle.width_m)   # (C, M+1, 4)
        st = self.check_stride
        idx = np.arange(len(self.check_idx))[:, None] * st + np.arange(st + 1)     # (K, st+1)
        px, py = cx[:, idx], cy[:, idx]                                           # (C, K, st+1, 4)
        ax, ay = px[:, :, :1], py[:, :, :1]
        ux, uy = px[:, :, -1:] - ax, py[:, :, -1:] - ay
        L2 = ux * ux + uy * uy
        t = np.clip(((px - ax) * ux + (py - ay) * uy) / np.maximum(L2, 1e-18), 0.0, 1.0)
        dev = np.hypot(px - ax - t * ux, py - ay - t * uy)
        return dev.reshape(C, -1).max(axis=1), np.sqrt(L2.reshape(C, -1).max(axis=1))

    # ---------------------------------------------------------------- API

    def batch(self, k: StartKey) -> PrimitiveBatch:
        """The children of start ``k`` (cached)."""
        hit = self._cache.get(k)
        if hit is not None:
            self.cache_hits += 1
            return hit
        self.cache_misses += 1
        if len(self._cache) >= self._max_cache:
            self._cache.clear()
        batch = self._compute(k)
        self._cache[k] = batch
        return batch

    def fine(self, k: StartKey, index: int) -> FineSamples:
        """Child ``index`` of start ``k`` at every integration step.

        Only that child is recomputed, from what its batch row holds (family,
        end state, end inputs): the same arithmetic as in the batch, so the
        samples at the check sub-steps and the end agree with the batch.
        Cached like the batches (a receding plan asks for its primitives again
        in the next cycles); the arrays are read-only.
        """
        b = self.batch(k)
        hit = self._fine_cache.get((k, index))
        if hit is not None:
            return hit
        if len(self._fine_cache) >= self._max_cache:
            self._fine_cache.clear()
        fs = self._fine(k, index, b)
        for f in dataclasses.fields(fs):
            getattr(fs, f.name).flags.writeable = False
        self._fine_cache[(k, index)] = fs
        return fs

    def _fine(self, k: StartKey, index: int, b: PrimitiveBatch) -> FineSamples:
        """:meth:`fine`, computed."""
        fam = Family(int(b.family[index]))
        one = lambda a: np.array([a[index]])
        if fam == Family.TRANSIENT:
            ro = self.transient.rollouts(k.v_mps, k.beta_rad, k.r_radps, k.delta_rad, k.lam,
                                         one(b.delta_rad), one(b.lam))
            st = ro.states[0]
            return FineSamples(st[:, S.X], st[:, S.Y], st[:, S.PSI], st[:, S.V], st[:, S.BETA], st[:, S.R],
                               ro.delta_rad[0], ro.lam[0])
        if fam == Family.BICYCLE:
            _, _, V, B, R = self._bicycle(k, (one(b.delta_rad), one(b.lam)))
            Dl, Lm = self.bicycle_input_at(k, one(b.delta_rad), one(b.lam), np.arange(self.M + 1) * self.dt)
        else:
            ls = np.array([k.lam]) if fam == Family.ESM else one(b.lam)
            V, B, R, Dl, Lm = self._ramps(k, one(b.v_mps), one(b.beta_rad), one(b.r_radps),
                                          one(b.delta_rad), ls, one(b.lam),
                                          straight=np.array([fam == Family.STRAIGHT]))
            if fam in (Family.ESM, Family.STRAIGHT):
                # The inputs that make the model follow the ramp as nearly as
                # it can, sample by sample (the drivability check's answer,
                # refined), not a blend of the two equilibria's inputs. The
                # first sample keeps the start's inputs (the previous
                # primitive's last), the last the end's own (the
                # equilibrium's, which the next primitive starts from), and in
                # between the inputs move no faster than the rate limits
                # (:meth:`allowed_inputs`). Fed open loop, they end about
                # 0.1 m from the ramp's end (bench/bench_reference.py): the
                # ramp itself is only drivable to the drivability tolerance.
                slip_ramp = fam == Family.STRAIGHT and self.config.primitives.straight_slip_ramp
                d, lm = self.ramp_inputs(V[0], B[0], R[0], dv=np.gradient(V[0], self.dt) if slip_ramp else None)
                d[0], lm[0] = k.delta_rad, k.lam
                d[-1], lm[-1] = b.delta_rad[index], b.lam[index]
                if slip_ramp:
                    # The slip is the ramp whose straight-line acceleration the speed follows.
                    lm = self.slip_ramp(k, one(b.lam))[0]
                d, lm = self.allowed_inputs(d, lm)
                Dl, Lm = d[None, :], lm[None, :]
        X, Y, psi = self._poses(V, B, R)
        return FineSamples(X[0], Y[0], psi[0], V[0], B[0], R[0], Dl[0], Lm[0])
