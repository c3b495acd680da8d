"""Hybrid A* search over motion primitives: one planning cycle.

Formulation. The goal is the largest progress ``s`` along the road at the
fixed horizon of ``k_hor`` primitives. As a cost to minimise, each primitive
costs the distance it loses against driving at top speed,
``c = v_max Ts - ds`` (metres), so ``g = v_max t - progress``; the heuristic
is ``h = v_max T_rem - D(v, T_rem)`` with ``D`` the distance the car could
still cover in the remaining time ``T_rem`` accelerating at the traction
limit along the centreline up to ``v_max``. Up to the constant
``v_max k_hor Ts`` this is exactly ``f = -(progress) - D``, i.e. the plain
search maximises progress with an optimistic bound on the rest and is
admissible (the bound is exact on a straight at top speed). Caveat: on the
inside of a bend ``s`` grows faster than the path length by ``1/(1 - kappa
d)``, so the bound is exact along the centreline, as specified, and slightly
optimistic-breaking there; the augmentations break admissibility anyway.

Optional augmentations (each with its weight in the config, 0 = off, all off
with ``augmentations_enabled: false``): a cost on the changes of ``v, beta,
r`` per primitive, a cost near the road edge, a cost for nodes with few
feasible siblings, and a heuristic weight > 1 (greedier, deeper search).

Grid: cells over (depth, s, d, psi, v, beta, r); positions in the Frenet
frame. Nodes keep the continuous state they really reached (hybrid A*); a
child whose cell already holds a node with a lower or equal cost is dropped,
otherwise it replaces it (lazy deletion in the binary heap). The search stops
when a node at the horizon is selected, OPEN is empty, or ``max_expansions``
nodes have been closed; it returns the best node found (the selected horizon
node, else the deepest, then furthest along ``s``) and its path.
"""
from __future__ import annotations

import dataclasses
import heapq
import logging
import math
import time
from typing import Any, Hashable

import numpy as np

from esm.limits import longitudinal_limits
from esm.manifold import Manifold
from esm.model import InputIndex, StateIndex
from esm.params import Surface, Vehicle
from planner.config import PlannerConfig
from planner.heuristic import EnvelopeBound, TopSpeedBound
from planner.primitives import PrimitiveLibrary, StartKey
from planner.raster import RoadRaster
from planner.road import Road
from planner.state import State

log = logging.getLogger(__name__)


class OpenList:
    """Binary-heap OPEN list with decrease-key by lazy deletion.

    Each entry belongs to a grid cell. :meth:`push` keeps, per cell, only the
    cheapest cost-to-come ``g``: a worse duplicate is refused, a better one
    replaces the old entry (which stays in the heap, marked stale, and is
    skipped by :meth:`pop`). Ties in ``f`` pop in insertion order, so the
    search is deterministic.
    """

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, Hashable, Any]] = []
        self._best: dict[Hashable, tuple[float, int]] = {}
        self._count = 0
        self._live = 0

    def __len__(self) -> int:
        return self._live

    def best_g(self, cell: Hashable) -> float:
        """Lowest ``g`` pushed for ``cell`` (inf if none)."""
        entry = self._best.get(cell)
        return math.inf if entry is None else entry[0]

    def push(self, cell: Hashable, f: float, g: float, item: Any) -> bool:
        """Insert ``item`` for ``cell`` unless the cell already holds a node
        with ``g`` lower or equal; return True if inserted."""
        old = self._best.get(cell)
        if old is not None and old[0] <= g:
            return False
        if old is None or old[1] < 0:
            self._live += 1
        self._count += 1
        self._best[cell] = (g, self._count)
        heapq.heappush(self._heap, (f, self._count, cell, item))
        return True

    def pop(self) -> tuple[Hashable, Any, float]:
        """Remove and return ``(cell, item, f)`` of the lowest ``f``.

        Raises:
            IndexError: when empty.
        """
        heap, best = self._heap, self._best
        while heap:
            f, count, cell, item = heapq.heappop(heap)
            entry = best.get(cell)
            if entry is not None and entry[1] == count:
                best[cell] = (entry[0], -1)       # popped: cell no longer in OPEN
                self._live -= 1
                return cell, item, f
        raise IndexError("pop from an empty OpenList")


@dataclasses.dataclass(frozen=True)
class PlanStats:
    """Figures of one search.

    Attributes:
        nodes_expanded: closed nodes.
        nodes_generated: children inserted into OPEN.
        primitives_evaluated: children checked against the road.
        wall_time_ms: time of :meth:`Planner.plan` [ms].
        depth: primitives in the returned plan.
        stop_reason: ``horizon``, ``open_empty`` or ``budget``.
        cache_hits, cache_misses: primitive-cache use during this search.
    """

    nodes_expanded: int
    nodes_generated: int
    primitives_evaluated: int
    wall_time_ms: float
    depth: int
    stop_reason: str
    cache_hits: int
    cache_misses: int


@dataclasses.dataclass(frozen=True)
class ExploredTree:
    """The search tree of one cycle, for pictures.

    Attributes:
        edge_x_m, edge_y_m: (E, K+1) polylines of every generated primitive
            (parent CoG, then the check sub-steps).
        closed_x_m, closed_y_m: (N,) CoG of the closed nodes.
        closed_psi_rad: (N,) yaw of the closed nodes.
    """

    edge_x_m: np.ndarray
    edge_y_m: np.ndarray
    closed_x_m: np.ndarray
    closed_y_m: np.ndarray
    closed_psi_rad: np.ndarray


@dataclasses.dataclass(frozen=True)
class Plan:
    """Result of one planning cycle: a full reference.

    Attributes:
        t_s: (N,) times [s] (the root at ``t_s[0]``), spaced by the integration step.
        states: (N, 6) states ordered as :class:`esm.model.StateIndex`.
        inputs: (N, 2) inputs ordered as :class:`esm.model.InputIndex`.
        s_m, d_m: (N,) Frenet coordinates (s unwrapped, continuous with the root's reference).
        node_states: (depth+1, 6) states at the primitive boundaries.
        families: (depth,) :class:`planner.primitives.Family` of each primitive.
        tree: explored tree (only if asked for).
        stats: :class:`PlanStats`.
    """

    t_s: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    s_m: np.ndarray
    d_m: np.ndarray
    node_states: np.ndarray
    families: np.ndarray
    tree: ExploredTree | None
    stats: PlanStats

    @property
    def depth(self) -> int:
        """Number of primitives."""
        return len(self.families)

    @property
    def feasible(self) -> bool:
        """True if the plan holds at least one primitive."""
        return self.depth >= 1

    def state(self, index: StateIndex) -> np.ndarray:
        """One state column by name."""
        return self.states[:, index]


# Bit widths of the packed cell key: depth, s, d, psi, v, beta, r.
_KEY_BITS = (5, 14, 9, 10, 9, 8, 8)


def _pack_cells(cols: list[np.ndarray]) -> np.ndarray:
    """Pack integer cell indices (signed, clipped to their field) into one int64."""
    key = np.zeros(len(cols[0]), dtype=np.int64)
    for c, bits in zip(cols, _KEY_BITS):
        half = 1 << (bits - 1)
        key = (key << bits) | (np.clip(c, -half, half - 1) + half)
    return key


class Planner:
    """Hybrid A* planner on the ESM.

    Args:
        manifold: the car's ESM on the surface.
        road: the road.
        vehicle, surface: car and surface (limits, footprint, linear tyre).
        config: planner settings.
    """

    def __init__(self, manifold: Manifold, road: Road, vehicle: Vehicle, surface: Surface,
                 config: PlannerConfig):
        self.manifold = manifold
        self.road = road
        self.vehicle = vehicle
        self.surface = surface
        self.config = config
        self.limits = longitudinal_limits(vehicle, surface)
        self.library = PrimitiveLibrary(manifold, vehicle, surface, config, self.limits)
        self.raster = RoadRaster(road, config.road.raster_cell_m)
        self.top_speed_bound = TopSpeedBound(self.limits.accel_max_mps2, vehicle.v_max_mps,
                                             config.timing.primitive_duration_s)
        self.envelope_bound = None
        if config.costs.heuristic_envelope:
            self.envelope_bound = EnvelopeBound(
                road, manifold, self.limits.accel_max_mps2, self.limits.brake_max_mps2, vehicle.v_max_mps,
                vehicle.width_m, config.timing.primitive_duration_s, config.timing.horizon_primitives,
                window_m=config.costs.envelope_window_m, width_share=config.costs.envelope_width_share,
                beta_max_rad=config.costs.envelope_beta_max_rad)
        half_l, half_w = 0.5 * vehicle.length_m, 0.5 * vehicle.width_m
        self._corner_a = np.array([half_l, half_l, -half_l, -half_l])
        self._corner_b = np.array([half_w, -half_w, -half_w, half_w])
        #: Largest steady lateral acceleration of the ESM [m/s^2], times the config share.
        self.lateral_accel_mps2 = config.costs.lateral_accel_share * float(
            np.max(manifold.v_mps * np.abs(manifold.yaw_rate_radps)))

    # ----------------------------------------------------------------- utils

    def heuristic_m(self, s_m: np.ndarray, v_mps: np.ndarray, depth: int, plain: bool = False) -> np.ndarray:
        """Cost-to-go [m] at ``depth``: the distance lost against ``v_max``
        over the remaining horizon by the bound (admissible with the top-speed
        bound, which ``plain`` forces)."""
        cfg = self.config
        k_rem = cfg.timing.horizon_primitives - int(depth)
        bound = self.top_speed_bound if (plain or self.envelope_bound is None) else self.envelope_bound
        h = self.vehicle.v_max_mps * k_rem * cfg.timing.primitive_duration_s - bound.distance(s_m, v_mps, k_rem)
        if bound is self.envelope_bound and cfg.costs.w_overspeed_m_per_mps > 0.0:
            h = h + cfg.costs.w_overspeed_m_per_mps * bound.overspeed_mps(s_m, v_mps)
        return h

    def terminal_cost_m(self, s_m: np.ndarray, psi_rad: np.ndarray, v_mps: np.ndarray,
                        beta_rad: np.ndarray, r_radps: np.ndarray) -> np.ndarray:
        """Terminal-viability cost [m] of nodes at the horizon: how badly the
        state suits the road that follows.

        With ``k`` the mean curvature over ``[s, s + v T]`` (``T`` =
        ``terminal_lookahead_s``, 5 samples) and ``sgn`` its sign (0 when
        ``|k|`` is below ``terminal_kappa_straight_1pm``), the cost is
        ``w_beta b^2 + w_r (r - v k)^2 + w_course (psi + beta - theta(s))^2``
        where the unwanted side-slip ``b`` is ``max(0, |beta| - beta_free)``
        when the car drifts into the curve ahead (``sgn beta < 0``: left
        curves need ``beta < 0``) and ``|beta|`` otherwise; plus, with the
        envelope, ``w_v max(0, v - share v_env(s))^2`` (``share`` =
        ``terminal_envelope_share``). 0 with all weights 0.
        """
        cfg = self.config
        s = np.asarray(s_m, dtype=float)
        v = np.asarray(v_mps, dtype=float)
        beta = np.asarray(beta_rad, dtype=float)
        cost = np.zeros(np.broadcast(s, v, beta).shape)
        w_b, w_r, w_c = cfg.terminal.w_term_beta_m_per_rad2, cfg.terminal.w_term_r_m_per_radps2, cfg.terminal.w_term_course_m_per_rad2
        w_v = cfg.terminal.w_term_overspeed_m_per_mps2 if self.envelope_bound is not None else 0.0
        if w_v > 0.0:
            share = cfg.terminal.terminal_envelope_share
            over = share * self.envelope_bound.overspeed_mps(s, v / share)
            cost = cost + w_v * over * over
        if w_b == 0.0 and w_r == 0.0 and w_c == 0.0:
            return cost
        road = self.road
        frac = np.linspace(0.0, 1.0, 5)
        sa = s[..., None] + (v * cfg.terminal.terminal_lookahead_s)[..., None] * frac
        k_ahead = np.mean(road.kappa(road.wrap_s(sa) if road.closed else sa), axis=-1)
        if w_b > 0.0:
            sgn = np.where(np.abs(k_ahead) < cfg.terminal.terminal_kappa_straight_1pm, 0.0, np.sign(k_ahead))
            b = np.where(sgn * beta < 0.0, np.maximum(0.0, np.abs(beta) - cfg.terminal.terminal_beta_free_rad),
                         np.abs(beta))
            cost = cost + w_b * b * b
        if w_r > 0.0:
            cost = cost + w_r * np.square(np.asarray(r_radps, dtype=float) - v * k_ahead)
        if w_c > 0.0:
            th = road.theta(road.wrap_s(s) if road.closed else s)
            err = np.mod(np.asarray(psi_rad, dtype=float) + beta - th + math.pi, 2.0 * math.pi) - math.pi
            cost = cost + w_c * err * err
        return cost

    def _has_viable_child(self, pose: tuple[float, float, float, float], key: StartKey,
                          prune_env: EnvelopeBound | None) -> bool:
        """True if at least one primitive from ``key`` at ``pose`` keeps the
        footprint on the road (with the search margin) and, with
        ``prune_env``, ends within the braking envelope."""
        batch = self.library.batch(key)
        if len(batch) == 0:
            return False
        x0, y0, psi0, s0 = pose
        Xc, Yc, _, e_min = self._place(batch, x0, y0, psi0)
        ok = e_min >= self.config.road.road_margin_m
        if not np.any(ok) or prune_env is None:
            return bool(np.any(ok))
        rows = np.flatnonzero(ok)
        se, _, _ = self.raster.frenet(Xc[rows, -1], Yc[rows, -1])
        se = self._unwrap(se, s0)
        return bool(np.any(prune_env.overspeed_mps(se, batch.v_mps[rows]) <= 0.0))

    def _unwrap(self, s: np.ndarray, ref: float | np.ndarray) -> np.ndarray:
        if not self.road.closed:
            return s
        L = self.road.length_m
        return ref + (np.mod(s - ref + 0.5 * L, L) - 0.5 * L)

    def _place(self, batch, x0: float, y0: float, psi0: float):
        """A batch of children placed at a node's pose: CoG positions ``(C, K)``
        [m] and yaw [rad] at the check sub-steps, and each child's smallest
        distance [m] from a footprint corner to the road edge."""
        c0, s0n = math.cos(psi0), math.sin(psi0)
        Xc = x0 + c0 * batch.xc_m - s0n * batch.yc_m                    # (C, K)
        Yc = y0 + s0n * batch.xc_m + c0 * batch.yc_m
        Pc = psi0 + batch.psic_rad
        cp, sp = np.cos(Pc)[..., None], np.sin(Pc)[..., None]
        ca, cb = self._corner_a, self._corner_b
        cx = Xc[..., None] + ca * cp - cb * sp                            # (C, K, 4)
        cy = Yc[..., None] + ca * sp + cb * cp
        e_min = self.raster.edge_distance(cx, cy).reshape(len(batch), -1).min(axis=1)
        return Xc, Yc, Pc, e_min

    def laterally_viable(self, s_m: np.ndarray, d_m: np.ndarray, course_rad: np.ndarray,
                         v_mps: np.ndarray) -> np.ndarray:
        """True where the car can still null its speed towards the nearer
        road edge before its footprint reaches it.

        With ``u = v sin(course - theta(s))`` the lateral speed (positive
        towards the left edge), ``D`` the room between the footprint and that
        edge, and ``a`` the largest steady lateral acceleration of the ESM,
        the car needs ``u^2 <= 2 D (a + kappa v^2)`` towards the left edge and
        ``u^2 <= 2 D (a - kappa v^2)`` towards the right one (the road's
        own curvature ``kappa`` helps on the inside and costs on the outside).
        A child that fails is as good as off the road: it is dropped like a
        collision.
        """
        road = self.road
        sw = road.wrap_s(s_m) if road.closed else s_m
        kap = road.kappa(sw)
        u = v_mps * np.sin(course_rad - road.theta(sw))
        half = 0.5 * self.vehicle.width_m
        room_left = np.maximum(road.w_left(sw) - d_m - half, 0.0)
        room_right = np.maximum(road.w_right(sw) + d_m - half, 0.0)
        a = self.lateral_accel_mps2
        kv2 = kap * v_mps ** 2
        left_ok = u * u <= 2.0 * room_left * np.maximum(a + kv2, 0.0)
        right_ok = u * u <= 2.0 * room_right * np.maximum(a - kv2, 0.0)
        return np.where(u > 0.0, left_ok, right_ok)

    # ------------------------------------------------------------------ plan

    def plan(self, state: State, t0_s: float = 0.0, s_ref_m: float | None = None,
             keep_tree: bool = False) -> Plan:
        """Plan from ``state`` (at time ``t0_s``).

        Args:
            state: the root state (with the inputs applied at that instant).
            t0_s: time of the root [s].
            s_ref_m: unwrapped progress near the root [m] (closed roads: picks
                the lap); default: the root's own station.
            keep_tree: also return the explored tree (for pictures).

        Returns:
            :class:`Plan` (``feasible`` False if no primitive from the root
            stays on the road).
        """
        cfg = self.config
        t_start = time.perf_counter()
        lib = self.library
        hits0, miss0 = lib.cache_hits, lib.cache_misses
        aug = cfg.costs.augmentations_enabled
        plain = not aug
        w_h = cfg.costs.heuristic_weight if aug else 1.0
        w_edge = cfg.costs.w_edge_m if aug else 0.0
        w_sib = cfg.costs.w_siblings_m if aug else 0.0
        band = cfg.costs.edge_band_m
        margin = cfg.road.road_margin_m
        k_hor = cfg.timing.horizon_primitives
        Ts = cfg.timing.primitive_duration_s
        vmax = self.vehicle.v_max_mps
        loss_per_prim = vmax * Ts
        raster = self.raster
        prune_env = self.envelope_bound if (aug and cfg.costs.prune_overspeed) else None
        prune_lat = aug and cfg.costs.prune_lateral
        use_term = aug and (cfg.terminal.w_term_beta_m_per_rad2 > 0.0 or cfg.terminal.w_term_r_m_per_radps2 > 0.0
                            or cfg.terminal.w_term_course_m_per_rad2 > 0.0 or cfg.terminal.w_term_overspeed_m_per_mps2 > 0.0)
        term_all = cfg.terminal.terminal_every_depth

        s_root, d_root, _ = raster.frenet(np.array([state.x_m]), np.array([state.y_m]))
        s_root = float(s_root[0])
        if s_ref_m is not None:
            s_root = float(self._unwrap(np.array(s_root), s_ref_m))
        elif self.road.closed:
            s_root = float(np.mod(s_root, self.road.length_m))
        inv = np.array([1.0 / cfg.grid.cell_s_m, 1.0 / cfg.grid.cell_d_m, 1.0 / cfg.grid.cell_psi_rad,
                        1.0 / cfg.grid.cell_v_mps, 1.0 / cfg.grid.cell_beta_rad, 1.0 / cfg.grid.cell_r_radps])

        # Node storage (struct of lists, index = node id).
        N_parent = [-1]; N_depth = [0]; N_key = [None]; N_row = [-1]
        N_pose = [(state.x_m, state.y_m, state.psi_rad, s_root)]
        N_start = [StartKey(state.v_mps, state.beta_rad, state.r_radps, state.delta_rad, state.lam)]
        N_g = [0.0]
        edges_x: list[np.ndarray] = []; edges_y: list[np.ndarray] = []
        closed_ids: list[int] = []

        open_list = OpenList()
        root_cell = -1
        open_list.push(root_cell, float(w_h * self.heuristic_m(s_root, state.v_mps, 0, plain)), 0.0, 0)
        closed: set[int] = set()
        best_id, best_rank = 0, (0, s_root)
        expanded = generated = evaluated = 0
        stop = "open_empty"
        goal_id = None
        goal_look = aug and cfg.terminal.goal_lookahead
        dead_ends = 0
        while len(open_list):
            if expanded >= cfg.timing.max_expansions:
                stop = "budget"
                break
            cell, nid, _ = open_list.pop()
            if cell in closed:
                continue
            closed.add(cell)
            depth = N_depth[nid]
            if depth >= k_hor:
                if goal_look and not self._has_viable_child(N_pose[nid], N_start[nid], prune_env):
                    dead_ends += 1
                    expanded += 1                   # the look-ahead costs about one expansion
                    continue
                stop = "horizon"
                goal_id = nid
                break
            expanded += 1
            if keep_tree:
                closed_ids.append(nid)
            x0, y0, psi0, s0 = N_pose[nid]
            key = N_start[nid]
            batch = lib.batch(key)
            C = len(batch)
            if C == 0:
                continue
            evaluated += C
            Xc, Yc, Pc, e_min = self._place(batch, x0, y0, psi0)
            ok = e_min >= margin
            n_ok = int(np.count_nonzero(ok))
            if n_ok == 0:
                continue
            rows = np.flatnonzero(ok)
            xe, ye = Xc[rows, -1], Yc[rows, -1]
            pe = Pc[rows, -1]
            se, de, _ = raster.frenet(xe, ye)
            se = self._unwrap(se, s0)
            ve, be, re = batch.v_mps[rows], batch.beta_rad[rows], batch.r_radps[rows]
            # Children that are as good as off the road: heading for an edge
            # faster than they can turn away (prune_lateral), or above the
            # braking envelope, so unable to slow down for the next corner
            # even braking flat out (prune_overspeed).
            keep = None
            if prune_lat:
                keep = self.laterally_viable(se, de, pe + be, ve)
            if prune_env is not None:
                under = prune_env.overspeed_mps(se, ve) <= 0.0
                keep = under if keep is None else keep & under
            if keep is not None and not np.all(keep):
                rows, xe, ye, pe, se, de = rows[keep], xe[keep], ye[keep], pe[keep], se[keep], de[keep]
                ve, be, re = ve[keep], be[keep], re[keep]
                n_ok = len(rows)
                if n_ok == 0:
                    continue
            step = loss_per_prim - (se - s0) + batch.change_cost_m[rows]
            if w_edge > 0.0:
                step = step + w_edge * np.square(np.maximum(0.0, 1.0 - (e_min[rows] - margin) / band))
            if w_sib > 0.0:
                step = step + w_sib * (1.0 - n_ok / C)
            d1 = depth + 1
            if use_term and d1 == k_hor:
                step = step + self.terminal_cost_m(se, pe, ve, be, re)
            g = N_g[nid] + step
            f = g + w_h * self.heuristic_m(se, ve, d1, plain)
            if use_term and term_all and d1 < k_hor:
                f = f + self.terminal_cost_m(se, pe, ve, be, re)
            cells = _pack_cells([np.full(len(rows), d1), np.floor((se - s_root) * inv[0]).astype(np.int64),
                                 np.floor(de * inv[1]).astype(np.int64),
                                 np.floor((pe - state.psi_rad) * inv[2]).astype(np.int64),
                                 np.floor(ve * inv[3]).astype(np.int64),
                                 np.floor(be * inv[4]).astype(np.int64),
                                 np.floor(re * inv[5]).astype(np.int64)])
            if keep_tree:
                edges_x.append(np.column_stack([np.full(n_ok, x0), Xc[rows]]))
                edges_y.append(np.column_stack([np.full(n_ok, y0), Yc[rows]]))
            cells_l = cells.tolist(); f_l = f.tolist(); g_l = g.tolist()
            xe_l, ye_l, pe_l, se_l = xe.tolist(), ye.tolist(), pe.tolist(), se.tolist()
            ve_l, be_l, re_l = ve.tolist(), be.tolist(), re.tolist()
            de_l, le_l = batch.delta_rad[rows].tolist(), batch.lam[rows].tolist()
            rows_l = rows.tolist()
            for i in range(n_ok):
                c = cells_l[i]
                if c in closed:
                    continue
                new_id = len(N_parent)
                if not open_list.push(c, f_l[i], g_l[i], new_id):
                    continue
                generated += 1
                N_parent.append(nid); N_depth.append(d1); N_key.append(key); N_row.append(rows_l[i])
                N_pose.append((xe_l[i], ye_l[i], pe_l[i], se_l[i]))
                N_start.append(StartKey(ve_l[i], be_l[i], re_l[i], de_l[i], le_l[i]))
                N_g.append(g_l[i])
                rank = (d1, se_l[i])
                if rank > best_rank:
                    best_rank, best_id = rank, new_id
        chosen = goal_id if goal_id is not None else best_id

        # Path: regenerate each primitive at the integration step.
        chain = []
        nid = chosen
        while N_parent[nid] >= 0:
            chain.append(nid)
            nid = N_parent[nid]
        chain.reverse()
        plan = self._assemble(state, t0_s, s_root, chain, N_parent, N_key, N_row, N_pose)
        tree = None
        if keep_tree:
            K1 = len(lib.check_idx) + 1
            tree = ExploredTree(
                edge_x_m=np.vstack(edges_x) if edges_x else np.zeros((0, K1)),
                edge_y_m=np.vstack(edges_y) if edges_y else np.zeros((0, K1)),
                closed_x_m=np.array([N_pose[i][0] for i in closed_ids]),
                closed_y_m=np.array([N_pose[i][1] for i in closed_ids]),
                closed_psi_rad=np.array([N_pose[i][2] for i in closed_ids]))
        stats = PlanStats(expanded, generated, evaluated, 1e3 * (time.perf_counter() - t_start),
                          len(chain), stop, lib.cache_hits - hits0, lib.cache_misses - miss0)
        log.debug("plan: depth %d, %s, %d expanded, %d evaluated, %d dead-end goals, %.1f ms", len(chain),
                  stop, expanded, evaluated, dead_ends, stats.wall_time_ms)
        return dataclasses.replace(plan, tree=tree, stats=stats)

    def _assemble(self, root: State, t0_s: float, s_root: float, chain: list[int], N_parent, N_key,
                  N_row, N_pose) -> Plan:
        """States, inputs and Frenet coordinates along a chain of nodes."""
        cfg = self.config
        S, U = StateIndex, InputIndex
        M = cfg.timing.steps_per_primitive
        n = len(chain) * M + 1
        states = np.empty((n, len(S)))
        inputs = np.empty((n, len(U)))
        states[0] = root.to_array()
        inputs[0] = root.inputs_array()
        families = np.empty(len(chain), dtype=np.int8)
        node_states = np.empty((len(chain) + 1, len(S)))
        node_states[0] = states[0]
        for j, nid in enumerate(chain):
            parent = N_parent[nid]
            x0, y0, psi0, _ = N_pose[parent]
            fs = self.library.fine(N_key[nid], N_row[nid])
            c, s = math.cos(psi0), math.sin(psi0)
            sl = slice(j * M + 1, (j + 1) * M + 1)
            states[sl, S.X] = x0 + c * fs.x_m[1:] - s * fs.y_m[1:]
            states[sl, S.Y] = y0 + s * fs.x_m[1:] + c * fs.y_m[1:]
            states[sl, S.PSI] = psi0 + fs.psi_rad[1:]
            states[sl, S.V] = fs.v_mps[1:]
            states[sl, S.BETA] = fs.beta_rad[1:]
            states[sl, S.R] = fs.r_radps[1:]
            inputs[sl, U.DELTA] = fs.delta_rad[1:]
            inputs[sl, U.LAM] = fs.lam[1:]
            # The node's pose is the primitive's end, exactly.
            states[(j + 1) * M, S.X], states[(j + 1) * M, S.Y], states[(j + 1) * M, S.PSI] = N_pose[nid][:3]
            node_states[j + 1] = states[(j + 1) * M]
            families[j] = self.library.batch(N_key[nid]).family[N_row[nid]]
        t = t0_s + np.arange(n) * cfg.timing.integration_step_s
        s_approx, _, _ = self.raster.frenet(states[:, S.X], states[:, S.Y])
        s_approx = self._unwrap(s_approx, s_root)
        s_ex, d_ex = self.road.to_frenet(states[:, S.X], states[:, S.Y], s_hint=self.road.wrap_s(s_approx))
        s_ex = self._unwrap(s_ex, s_approx)
        return Plan(t, states, inputs, s_ex, d_ex, node_states, families, None,
                    PlanStats(0, 0, 0, 0.0, len(chain), "", 0, 0))
