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

Optional augmentations (each with its weight in the ``costs`` and
``terminal`` sections of the config, 0 = off, all off with
``costs.augmentations_enabled: false``): a cost on the changes of ``v, beta,
r`` per primitive, a cost near the road edge, a cost for nodes with few
feasible siblings, an overspeed term in the heuristic, terminal-viability
terms at the horizon, and a heuristic weight > 1 (greedier, deeper search).
The terms are the functions of :mod:`planner.costs`.

One search, in named steps: :meth:`Planner._search` closes the cheapest open
node and :meth:`Planner._expand` expands it: :meth:`Planner._children` places
its primitives at its pose and keeps those that stay on the road and pass the
prunes, :meth:`Planner._child_costs` gives their ``g`` and ``f``,
:meth:`Planner._cell_keys` their grid cells, and :meth:`_Search.record`
inserts them into OPEN and the :class:`NodeStore`.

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
import os
import time
from typing import Any, Hashable

import numpy as np

from esm.limits import drift_braking_cached as _drift_braking, longitudinal_limits
from esm.manifold import Manifold
from esm.model import InputIndex, StateIndex
from esm.params import Surface, Vehicle
from planner.config import PlannerConfig
from planner.costs import (active_sections, change_cost_m, change_cost_on, edge_cost_m, overspeed_cost_m,
                           progress_lost_m, siblings_cost_m, terminal_cost_m, terminal_terms_on)
from planner.heuristic import EnvelopeBound, TopSpeedBound
from planner.primitives import Family, PrimitiveBatch, PrimitiveLibrary, StartKey
from planner.raster import RoadRaster
from planner.refine import HorizonRefiner, RefineOutcome
from planner.road import Road
from planner.road.edge_radius import InsideEdgeRadius
from planner.road.gates import ObstacleGates
from planner.road.obstacles import SweptCheck, footprint_clearance
from planner.road.racing_line import clear_of_obstacles, road_line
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
        stop_reason: ``horizon``, ``open_empty``, ``budget``, ``batches``
            (``timing.max_batches``) or ``late`` (the cycle's deadline) of the
            search whose plan is returned (an improvement search that stops
            on ``batches`` or ``late`` has no plan, and the one before it is
            returned); ``recovery`` for a fail-safe recovery
            (:meth:`Planner.recovery_plan`).
        cache_hits, cache_misses: primitive-cache use during this search.
        improved: improvement searches (``costs.improve_weights``) whose
            plan replaced the plan before them.
        cost_m: the cost ``g`` of the plan's last node [m] (distance lost
            against top speed plus the augmentation terms).
        late: a search of this cycle stopped on the wall-clock deadline
            (``timing.search_deadline_s`` or ``costs.improve_time_max_s``),
            so the plan depends on the machine's speed.

    The counts add up the first search and its improvement searches.
    """

    nodes_expanded: int
    nodes_generated: int
    primitives_evaluated: int
    wall_time_ms: float
    depth: int
    stop_reason: str
    cache_hits: int
    cache_misses: int
    improved: int = 0
    cost_m: float = math.nan
    late: bool = False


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
        tail_safe: True if the plan's last state has a recovery (the
            fail-safe tail, :meth:`Planner.has_recovery`), or the check is off.
        node_keys: (depth+1, 5) the start each primitive's children are
            computed from, ``(v, beta, r, delta, lam)`` as
            :class:`planner.primitives.StartKey`: the root's, then each
            node's (the model's end states snapped to the lattices). The
            next primitive of the plan starts from it; replanning from a node
            starts there too, so the committed plan's own next primitives are
            among the new search's children. None after a refinement
            (its boundaries are off the lattices: replanning starts from
            the sample itself).
        refinement: what the refinement did (:class:`planner.refine.RefineOutcome`,
            without its arrays), or None when it did not run.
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
    tail_safe: bool = True
    node_keys: np.ndarray | None = None
    refinement: RefineOutcome | None = None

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


_KEY_HALF = np.array([1 << (b - 1) for b in _KEY_BITS], dtype=np.int64)[:, None]
_KEY_SHIFT = np.array([sum(_KEY_BITS[i + 1:]) for i in range(len(_KEY_BITS))], dtype=np.int64)[:, None]


def _pack_cells(cols: list[np.ndarray]) -> np.ndarray:
    """Pack integer cell indices (signed, clipped to their field) into one
    int64: the fields side by side, the first in the highest bits (63 bits
    in all, so the sum of the shifted fields never overflows)."""
    c = np.minimum(np.maximum(np.array(cols, dtype=np.int64), -_KEY_HALF), _KEY_HALF - 1) + _KEY_HALF
    return np.bitwise_or.reduce(c << _KEY_SHIFT, axis=0)


class NodeStore:
    """The nodes of one search, as a struct of lists (index = node id; the
    root is node 0).

    Attributes:
        parent: id of the parent (-1 for the root).
        depth: primitives from the root.
        batch_key: start of the batch the node's primitive belongs to (its
            parent's ``start``; None for the root).
        row: row of the primitive in that batch (-1 for the root).
        pose: ``(x_m, y_m, psi_rad, s_m)`` of the node (s unwrapped).
        start: the node's dynamic state and inputs: the key of its children.
        g: cost-to-come [m].
    """

    def __init__(self, root_pose: tuple[float, float, float, float], root_start: StartKey):
        self.parent: list[int] = [-1]
        self.depth: list[int] = [0]
        self.batch_key: list[StartKey | None] = [None]
        self.row: list[int] = [-1]
        self.pose: list[tuple[float, float, float, float]] = [root_pose]
        self.start: list[StartKey] = [root_start]
        self.g: list[float] = [0.0]

    def __len__(self) -> int:
        return len(self.parent)

    def add(self, parent: int, batch_key: StartKey, row: int, pose: tuple[float, float, float, float],
            start: StartKey, g: float) -> int:
        """Store a child of ``parent``; return its id."""
        self.parent.append(parent)
        self.depth.append(self.depth[parent] + 1)
        self.batch_key.append(batch_key)
        self.row.append(row)
        self.pose.append(pose)
        self.start.append(start)
        self.g.append(g)
        return len(self.parent) - 1

    def path_to(self, nid: int) -> list[int]:
        """Ids from the root's child to ``nid`` (empty for the root)."""
        chain = []
        while self.parent[nid] >= 0:
            chain.append(nid)
            nid = self.parent[nid]
        chain.reverse()
        return chain


@dataclasses.dataclass(frozen=True)
class Children:
    """The children of one node that keep the footprint on the road and pass
    the prunes (``n`` of them), placed at the node's pose.

    Attributes:
        n_tried: children of the node's batch before the road check.
        rows: (n,) rows in the batch.
        x_m, y_m, psi_rad: (n,) end pose.
        s_m, d_m: (n,) Frenet coordinates of the end (s unwrapped near the node's).
        v_mps, beta_rad, r_radps: (n,) end dynamic state.
        delta_rad, lam: (n,) end inputs.
        edge_m: (n,) smallest distance [m] of a footprint corner to the road edge.
        placed_x_m, placed_y_m: (n_tried, K) CoG of every child of the batch
            at the check sub-steps (index with ``rows``; for the tree picture).
    """

    n_tried: int
    rows: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    psi_rad: np.ndarray
    s_m: np.ndarray
    d_m: np.ndarray
    v_mps: np.ndarray
    beta_rad: np.ndarray
    r_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    edge_m: np.ndarray
    placed_x_m: np.ndarray
    placed_y_m: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)

    def subset(self, keep: np.ndarray) -> "Children":
        """The children where ``keep`` is True."""
        per_child = {f.name: getattr(self, f.name)[keep] for f in dataclasses.fields(self)
                     if f.name not in ("n_tried", "placed_x_m", "placed_y_m")}
        return dataclasses.replace(self, **per_child)


def _link(key: StartKey, children: Children, i: int) -> tuple[StartKey, int, tuple[float, float, float, float],
                                                              StartKey]:
    """Child ``i`` of the batch of start ``key`` as a link of a chain:
    ``(batch key, row, end pose, end key)``."""
    ch = children
    return (key, int(ch.rows[i]), (ch.x_m[i], ch.y_m[i], ch.psi_rad[i], ch.s_m[i]),
            StartKey(ch.v_mps[i], ch.beta_rad[i], ch.r_radps[i], ch.delta_rad[i], ch.lam[i]))


class _Search:
    """Mutable state of one search: OPEN, CLOSED, the nodes, the counters,
    the best node so far and (with ``keep_tree``) the explored tree."""

    def __init__(self, nodes: NodeStore, keep_tree: bool, weight: float, bound_g: float = math.inf):
        self.open = OpenList()
        self.closed: set[int] = set()
        self.nodes = nodes
        self.keep_tree = keep_tree
        self.expanded = self.generated = self.evaluated = 0
        #: Horizon nodes found to have no recovery (or no viable child).
        self.dead_end_ids: set[int] = set()
        self.stop = "open_empty"
        self.goal_id: int | None = None
        self.best_id, self.best_rank = 0, (0, nodes.pose[0][3])
        self.edges_x: list[np.ndarray] = []
        self.edges_y: list[np.ndarray] = []
        self.closed_ids: list[int] = []
        #: The heuristic's weight in the priority, and the cost [m] of a
        #: horizon node already found (a child whose cost plus heuristic,
        #: unweighted, is not below it is dropped; inf in a first search).
        self.weight, self.bound_g = weight, bound_g
        #: Nodes whose subtrees the search no longer selects or expands
        #: (:meth:`Planner.alternative`); empty in a first search.
        self.blocked: set[int] = set()
        #: Parents of the blocked nodes.
        self.blocked_parents: set[int] = set()

    def in_blocked_subtree(self, nid: int) -> bool:
        """True if node ``nid`` or one of its ancestors is blocked."""
        parent = self.nodes.parent
        while nid >= 0:
            if nid in self.blocked:
                return True
            nid = parent[nid]
        return False

    @property
    def dead_ends(self) -> int:
        """Horizon nodes selected and rejected (no recovery, or no viable child)."""
        return len(self.dead_end_ids)

    @property
    def chosen(self) -> int:
        """The node the plan ends at: the selected horizon node, else the
        deepest, then furthest along s."""
        return self.goal_id if self.goal_id is not None else self.best_id

    def record(self, nid: int, children: Children, g: np.ndarray, f: np.ndarray, cells: list[int]) -> None:
        """Insert the children of node ``nid`` into OPEN and the node store
        (each unless its cell is closed or already holds a node with a lower
        or equal cost) and keep the best node."""
        key, depth = self.nodes.start[nid], self.nodes.depth[nid] + 1
        f_l, g_l = f.tolist(), g.tolist()
        xe_l, ye_l, pe_l, se_l = (children.x_m.tolist(), children.y_m.tolist(), children.psi_rad.tolist(),
                                  children.s_m.tolist())
        ve_l, be_l, re_l = children.v_mps.tolist(), children.beta_rad.tolist(), children.r_radps.tolist()
        de_l, le_l = children.delta_rad.tolist(), children.lam.tolist()
        rows_l = children.rows.tolist()
        for i in range(len(children)):
            c = cells[i]
            if c in self.closed or not self.open.push(c, f_l[i], g_l[i], len(self.nodes)):
                continue
            self.generated += 1
            new_id = self.nodes.add(nid, key, rows_l[i], (xe_l[i], ye_l[i], pe_l[i], se_l[i]),
                                    StartKey(ve_l[i], be_l[i], re_l[i], de_l[i], le_l[i]), g_l[i])
            rank = (depth, se_l[i])
            if rank > self.best_rank:
                self.best_rank, self.best_id = rank, new_id

    def record_edges(self, pose: tuple[float, float, float, float], children: Children) -> None:
        """Keep the polylines of the children for the tree picture."""
        n = len(children)
        self.edges_x.append(np.column_stack([np.full(n, pose[0]), children.placed_x_m[children.rows]]))
        self.edges_y.append(np.column_stack([np.full(n, pose[1]), children.placed_y_m[children.rows]]))

    def tree(self, n_points: int) -> ExploredTree:
        """The explored tree (polylines of ``n_points`` points)."""
        poses = [self.nodes.pose[i] for i in self.closed_ids]
        return ExploredTree(
            edge_x_m=np.vstack(self.edges_x) if self.edges_x else np.zeros((0, n_points)),
            edge_y_m=np.vstack(self.edges_y) if self.edges_y else np.zeros((0, n_points)),
            closed_x_m=np.array([p[0] for p in poses]),
            closed_y_m=np.array([p[1] for p in poses]),
            closed_psi_rad=np.array([p[2] for p in poses]))


@dataclasses.dataclass
class _Resumable:
    """What :meth:`Planner.alternative` needs to resume the last search:
    the search (with its weight and cost bound), its root (state, time [s],
    progress [m]) and the chain of node ids of the plan it last returned."""

    run: _Search
    root: State
    t0_s: float
    s_root: float
    chain: list[int]


class Planner:
    """Hybrid A* planner on the ESM.

    Args:
        manifold: the car's ESM on the surface.
        road: the road.
        vehicle, surface: car and surface (limits, footprint, linear tyre).
        config: planner settings.
        compiled: compile the transient rollouts to C (cached on disk; done
            here, never inside a planning cycle); False uses CasADi's virtual
            machine. The plans are the same either way, bit for bit.
        threads: threads that evaluate a batch of transient children
            (default: 2 if the machine has two cores or more, else 1). The
            plans are the same for any number; a process that already runs
            one planner per core (a sweep worker) should pass 1.
        tracked: the plans are tracked in closed loop by a controller (a
            plant other than perfect actuation): every primitive after a
            plan's first keeps ``closed_loop.extra_margin_m`` more clearance
            from the edges (:attr:`tracking_margin_m`).
    """

    def __init__(self, manifold: Manifold, road: Road, vehicle: Vehicle, surface: Surface,
                 config: PlannerConfig, compiled: bool = True, threads: int | None = None,
                 tracked: bool = False):
        self.manifold = manifold
        self.road = road
        self.vehicle = vehicle
        self.surface = surface
        self.config = config
        #: Extra clearance [m] beyond the search margin of every primitive
        #: after a plan's first: ``closed_loop.extra_margin_m`` when the plans are
        #: tracked in closed loop, else 0. The first primitive starts at the
        #: measured state, which tracking may have put nearer an edge than
        #: the last reference: its corners need only stay on the road over its
        #: first half and keep this clearance over its second (``ramp_m`` of
        #: :meth:`_children`), so such a root still has children while every
        #: primitive's end leaves room for the tracking error.
        self.tracking_margin_m = config.closed_loop.extra_margin_m if tracked else 0.0
        #: Cost and terminal sections as applied (augmentations off: see :func:`planner.costs.active_sections`).
        self.active_costs, self.active_terminal = active_sections(config)
        self.limits = longitudinal_limits(vehicle, surface)
        if threads is None:
            threads = 2 if (os.cpu_count() or 1) >= 2 else 1
        self.library = PrimitiveLibrary(manifold, vehicle, surface, config, self.limits, compiled=compiled,
                                        threads=threads)
        self.raster = RoadRaster(road, config.road.raster_cell_m, compiled=compiled)
        #: The obstacle test of every batch (:class:`planner.road.obstacles.SweptCheck`, keeping
        #: ``road.road_margin_m`` from every obstacle; in C with ``compiled``, the same answers);
        #: None without obstacles (the search as before).
        self.obstacle_check = (SweptCheck(road.obstacles, vehicle.length_m, vehicle.width_m,
                                          config.road.road_margin_m, compiled=compiled) if road.obstacles else None)
        timing, costs = config.timing, self.active_costs
        self.top_speed_bound = TopSpeedBound(self.limits.accel_max_mps2, vehicle.v_max_mps,
                                             timing.primitive_duration_s)
        smooth_line = None
        if costs.w_line_m_per_m2 > 0.0 or (costs.heuristic_envelope and costs.envelope_on_line):
            smooth_line = road_line(road, 0.5 * vehicle.width_m + costs.line_margin_m)
        self.envelope_bound = None
        #: The bound of the heuristic's progress: the envelope, or with
        #: ``costs.envelope_line_scope: heuristic`` the envelope on the line.
        self.distance_bound = None
        if costs.heuristic_envelope:
            drift = (_drift_braking(vehicle, surface, costs.envelope_beta_max_rad)
                     if costs.envelope_drift_braking else None)

            def envelope(line):
                return EnvelopeBound(
                    road, manifold, self.limits.accel_max_mps2, self.limits.brake_max_mps2, vehicle.v_max_mps,
                    vehicle.width_m, timing.primitive_duration_s,
                    timing.horizon_primitives + costs.terminal_extra_primitives,
                    window_m=costs.envelope_window_m, width_share=costs.envelope_width_share,
                    beta_max_rad=costs.envelope_beta_max_rad, lam_brake=self._peak_braking_slip(), line=line,
                    drift_braking=drift)

            everywhere = costs.envelope_on_line and costs.envelope_line_scope == "all"
            self.envelope_bound = envelope(smooth_line if everywhere else None)
            self.distance_bound = (envelope(smooth_line) if costs.envelope_on_line and not everywhere
                                   else self.envelope_bound)
        #: The road's smooth racing line for the line guidance
        #: (``costs.w_line_m_per_m2``): stations and lateral offsets [m], and
        #: the weight [-] per station, 0 within ``costs.obstacle_reach_m`` of an
        #: obstacle (None where no station is near one); None when it is off.
        self.line = None
        if costs.w_line_m_per_m2 > 0.0:
            s_line, d_line = smooth_line
            clear = clear_of_obstacles(road, s_line, costs.obstacle_reach_m)
            self.line = (s_line, d_line, None if clear.all() else clear.astype(float))
        #: Tightest radius [m] of an inside road edge near a node (inf where
        #: no bend is near): a chord between two checked corner positions can
        #: cut into an inside edge by at most chord^2 / (8 R); floored at 1 m.
        #: Near means within a primitive's reach of the node (the fastest
        #: child's travel, the footprint's half-diagonal and 5 m for the
        #: chords), so that one hairpin does not set the clearance of every
        #: straight (:mod:`planner.road.edge_radius`).
        prim = config.primitives
        reach = ((vehicle.v_max_mps + max(prim.transient_speed_margin_mps, 0.0)) * config.timing.primitive_duration_s
                 + 0.5 * math.hypot(vehicle.length_m, vehicle.width_m) + 5.0)
        self.edge_radius = InsideEdgeRadius(road, reach)
        #: Whether the clearance uses :attr:`edge_radius` (the bend near each
        #: node) or the road's tightest: a tracked car keeps the latter unless
        #: ``closed_loop.local_sagitta``.
        self.local_sagitta = not tracked or config.closed_loop.local_sagitta
        #: The road's tightest inside edge [m] (floored at 1 m; inf on a straight road).
        self.inside_edge_radius_m = self.edge_radius.global_m
        grid = config.grid
        #: Inverse cell sizes of (s, d, psi, v, beta, r).
        self._inv_cell = np.array([1.0 / grid.cell_s_m, 1.0 / grid.cell_d_m, 1.0 / grid.cell_psi_rad,
                                   1.0 / grid.cell_v_mps, 1.0 / grid.cell_beta_rad, 1.0 / grid.cell_r_radps])
        #: The tyres' friction limit D g [m/s^2], times the config share: the
        #: largest acceleration any motion of the car has (the Magic Formula
        #: peaks at D, and the axle loads add up to m g).
        self.lateral_accel_mps2 = costs.lateral_accel_share * surface.D * vehicle.gravity_mps2
        #: The obstacles as gates (:class:`planner.road.gates.ObstacleGates`): a child that can reach
        #: neither side of one ahead is dropped (``costs.prune_obstacles``); None without obstacles.
        self.obstacle_gates = (ObstacleGates(road, 0.5 * vehicle.width_m, config.road.road_margin_m,
                                             costs.obstacle_reach_m, surface.D * vehicle.gravity_mps2)
                               if road.obstacles and self.active_costs.prune_obstacles else None)
        #: The horizon NLP that refines each searched plan (None with ``refine.enabled`` false).
        self.refiner = HorizonRefiner(vehicle, surface, config, compiled=compiled) if config.refine.enabled else None
        #: The last search, for :meth:`alternative` (None before the first
        #: plan and when the last search reached no horizon node).
        self._last: _Resumable | None = None

    # ------------------------------------------------------------ costs

    def heuristic_m(self, s_m: np.ndarray, v_mps: np.ndarray, depth: int, plain: bool = False) -> np.ndarray:
        """Cost-to-go [m] at ``depth``: the distance lost against ``v_max``
        over the remaining horizon by the bound (admissible with the top-speed
        bound, which ``plain`` forces), plus the overspeed term with the
        envelope. The remaining horizon includes ``costs.terminal_extra_primitives``
        beyond the horizon (the terminal value, :meth:`_child_costs`)."""
        k_rem = self.config.timing.horizon_primitives - int(depth) + self.active_costs.terminal_extra_primitives
        enveloped = not plain and self.envelope_bound is not None
        bound = self.distance_bound if enveloped else self.top_speed_bound
        h = progress_lost_m(bound.distance(s_m, v_mps, k_rem), self.vehicle.v_max_mps, self.config.timing, k_rem)
        if enveloped and self.active_costs.w_overspeed_m_per_mps > 0.0:
            h = h + overspeed_cost_m(self.envelope_bound.overspeed_mps(s_m, v_mps), self.active_costs)
        return h

    def line_at(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The line guidance's racing line at the stations ``s_m`` [m]
        (unwrapped ok; linear between its stations, periodic on a closed
        road, held beyond the ends of an open one): its lateral offset [m]
        and its weight [-] (0 near an obstacle, where the line says nothing)."""
        s_line, d_line, weight = self.line
        s, period = (self.road.wrap_s(s_m), self.road.length_m) if self.road.closed else (s_m, None)
        d = np.interp(s, s_line, d_line, period=period)
        return d, (1.0 if weight is None else np.interp(s, s_line, weight, period=period))

    def terminal_cost_m(self, s_m: np.ndarray, psi_rad: np.ndarray, v_mps: np.ndarray,
                        beta_rad: np.ndarray, r_radps: np.ndarray) -> np.ndarray:
        """Terminal-viability cost [m] of nodes at the horizon
        (:func:`planner.costs.terminal_cost_m` on this road and envelope)."""
        return terminal_cost_m(self.road, self.envelope_bound, s_m, psi_rad, v_mps, beta_rad, r_radps,
                               self.active_terminal)

    def _child_costs(self, nid: int, nodes: NodeStore, children: Children, use_terminal: bool,
                     weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cost-to-come ``g``, priority ``f`` (with the heuristic times
        ``weight``) and heuristic ``h`` [m] of the children of node ``nid``."""
        costs, terminal, k_hor = self.active_costs, self.active_terminal, self.config.timing.horizon_primitives
        key, s0, depth = nodes.start[nid], nodes.pose[nid][3], nodes.depth[nid] + 1
        ch = children
        step = progress_lost_m(ch.s_m - s0, self.vehicle.v_max_mps, self.config.timing)
        if change_cost_on(costs):
            step = step + change_cost_m(ch.v_mps - key.v_mps, ch.beta_rad - key.beta_rad, ch.r_radps - key.r_radps,
                                        costs)
        if costs.w_edge_m > 0.0:
            step = step + edge_cost_m(ch.edge_m, self.config.road.road_margin_m, costs)
        if costs.w_siblings_m > 0.0:
            step = step + siblings_cost_m(len(ch), ch.n_tried, costs)
        if self.line is not None:
            d_line, on_line = self.line_at(ch.s_m)
            step = step + costs.w_line_m_per_m2 * on_line * (ch.d_m - d_line) ** 2
        if use_terminal and depth == k_hor:
            step = step + self.terminal_cost_m(ch.s_m, ch.psi_rad, ch.v_mps, ch.beta_rad, ch.r_radps)
        h = self.heuristic_m(ch.s_m, ch.v_mps, depth)
        if depth == k_hor and costs.terminal_extra_primitives > 0:
            # the terminal value: the bound's loss over the extra primitives
            # is the horizon node's own cost, not an estimate still to come
            step, h = step + h, np.zeros_like(h)
        g = nodes.g[nid] + step
        f = g + weight * h
        if use_terminal and terminal.terminal_every_depth and depth < k_hor:
            f = f + self.terminal_cost_m(ch.s_m, ch.psi_rad, ch.v_mps, ch.beta_rad, ch.r_radps)
        return g, f, h

    # ----------------------------------------------------------- children

    def _place(self, batch: PrimitiveBatch, x0: float, y0: float, psi0: float):
        """A batch of children placed at a node's pose: CoG positions ``(C, K)``
        [m] at the check sub-steps, and each child's smallest distance [m]
        from a footprint corner to the road edge. The corners are the
        batch's own (start frame), rotated and shifted to the pose."""
        c0, s0n = math.cos(psi0), math.sin(psi0)
        Xc = x0 + c0 * batch.xc_m - s0n * batch.yc_m                    # (C, K)
        Yc = y0 + s0n * batch.xc_m + c0 * batch.yc_m
        e_min = self.raster.placed_min_edge(x0, y0, c0, s0n, batch.corner_x_m, batch.corner_y_m)
        return Xc, Yc, e_min

    def _children(self, pose: tuple[float, float, float, float], key: StartKey,
                  prune_env: EnvelopeBound | None, prune_lateral: bool,
                  extra_m: float = 0.0, ramp_m: float | None = None,
                  prune_gates: bool = False, local_sagitta: bool | None = None,
                  side_bound: bool = True) -> tuple[int, Children | None]:
        """The children of start ``key`` placed at ``pose``: the road check
        (footprint within the search margin at every check sub-step), then the
        prunes of the children that are as good as off the road: heading for
        an edge faster than they can turn away (``prune_lateral``), unable to
        pass an obstacle ahead on either side (``prune_gates``, with
        :attr:`obstacle_gates`), or above
        the braking envelope ``prune_env``, so unable to slow down for the
        next corner even braking flat out. Returns the number of children
        tried and the survivors (None if none). ``extra_m``: clearance [m]
        on top of the search margin (:attr:`tracking_margin_m` below the root).

        ``ramp_m`` given (the root's children in closed loop): the
        clearance ramps up within the primitive instead. Over its first half
        the corners need only stay on the road (the stray between checks, no
        margin), since the root is the measured car, which tracking may have
        put nearer an edge than any margin; over its second half they keep
        the search margin plus ``ramp_m``, so that the primitive's end, the
        next plan's root, leaves room for the tracking error again.
        ``local_sagitta``: see :meth:`required_clearance_m`. ``side_bound``:
        drop the children whose sideways speed passes
        ``primitives.side_speed_max_mps`` (where that is above 0)."""
        batch = self.library.batch(key)
        n_tried = len(batch)
        if n_tried == 0:
            return 0, None
        x0, y0, psi0, s0 = pose
        Xc, Yc, e_min = self._place(batch, x0, y0, psi0)
        need = self.required_clearance_m(batch, x0, y0, local_sagitta)
        if ramp_m is not None:
            k_half = 4 * (batch.xc_m.shape[1] // 2)          # the corners of the second half's sub-steps
            c0, s0n = math.cos(psi0), math.sin(psi0)
            e_late = self.raster.placed_min_edge(x0, y0, c0, s0n, batch.corner_x_m[:, k_half:],
                                                 batch.corner_y_m[:, k_half:])
            rows = np.flatnonzero((e_min >= need - self.config.road.road_margin_m) & (e_late >= need + ramp_m))
        else:
            rows = np.flatnonzero(e_min >= need + extra_m)
        side_max = self.config.primitives.side_speed_max_mps
        if side_bound and side_max > 0.0 and len(rows):
            rows = rows[batch.side_speed_max_mps[rows] <= side_max]
        if len(rows) and self.obstacle_check is not None:
            rows = rows[self.obstacle_check.clear(batch, rows, x0, y0, psi0, extra_m)]
        if len(rows) == 0:
            return n_tried, None
        xe, ye = Xc[rows, -1], Yc[rows, -1]
        se, de, _ = self.raster.frenet(xe, ye)
        children = Children(n_tried, rows, xe, ye, psi0 + batch.psi_rad[rows], self.road.unwrap_progress(se, s0), de,
                            batch.v_mps[rows], batch.beta_rad[rows], batch.r_radps[rows],
                            batch.delta_rad[rows], batch.lam[rows], e_min[rows], Xc, Yc)
        keep = None
        if prune_lateral:
            keep = self.laterally_viable(children.s_m, children.d_m, children.psi_rad + children.beta_rad,
                                         children.v_mps)
        if prune_gates and self.obstacle_gates is not None:
            rel = children.psi_rad + children.beta_rad - self.road.theta(self.road.wrap_s(children.s_m))
            gates = self.obstacle_gates.passable(children.s_m, children.d_m, children.v_mps * np.sin(rel),
                                                 children.v_mps * np.cos(rel))
            keep = gates if keep is None else keep & gates
        if prune_env is not None:
            under = prune_env.overspeed_mps(children.s_m, children.v_mps) <= 0.0
            keep = under if keep is None else keep & under
        if keep is not None and not np.all(keep):
            children = children.subset(keep)
            if len(children) == 0:
                return n_tried, None
        return n_tried, children

    def _side_bound_binds(self, key: StartKey) -> bool:
        """True if ``primitives.side_speed_max_mps`` is on and some child of
        start ``key`` goes sideways faster than it: only then can a ladder of
        the measured car's children without the bound find a child that the
        same ladder with it did not."""
        side_max = self.config.primitives.side_speed_max_mps
        if side_max <= 0.0:
            return False
        return bool(np.any(self.library.batch(key).side_speed_max_mps > side_max))

    def _peak_braking_slip(self) -> float | None:
        """The straight-line braking slip if it sits at the tyre's friction
        peak inside the slip bounds (snow, tarmac): braking alone then uses
        all the friction, and the envelope's braking before a corner keeps
        only the friction circle's remainder (:func:`planner.heuristic.rear_braking_share`).
        None where the slip bound limits braking (gravel): the plain braking
        pass. (The circle on gravel too was measured: mixed_circuit then
        ended in no_plan.)"""
        lam = self.limits.lam_brake
        return lam if lam > self.vehicle.lam_min + 1e-9 else None

    def required_clearance_m(self, batch: PrimitiveBatch, x0_m: float | None = None,
                             y0_m: float | None = None, local_sagitta: bool | None = None) -> np.ndarray:
        """(C,) how far inside the edges [m] each child's corners must be at
        the check sub-steps so that they are on the road at every integration
        step: the search margin, plus the corners' stray from the chords
        between checks, plus the chords' sagitta against the tightest inside
        edge within reach of the node at ``(x0_m, y0_m)`` [m] (the road's
        tightest when no node is given, or for a tracked car without
        ``closed_loop.local_sagitta``; see
        :meth:`planner.primitives.PrimitiveLibrary._between_checks`).
        ``local_sagitta``: True/False overrides the planner's own choice
        (:attr:`local_sagitta`)."""
        local = self.local_sagitta if local_sagitta is None else local_sagitta
        radius = (self.edge_radius.at(x0_m, y0_m) if local and x0_m is not None and y0_m is not None
                  else self.inside_edge_radius_m)
        return self.config.road.road_margin_m + batch.stray_m + batch.chord_m ** 2 / (8.0 * radius)

    def has_recovery(self, pose: tuple[float, float, float, float], key: StartKey) -> bool:
        """Fail-safe tail: True if, from a node at ``pose`` with start ``key``,
        a chain of at most ``failsafe_depth`` primitives stays on the road and
        within the braking envelope and ends calm (``|beta| <=
        failsafe_beta_max_rad``). Each level follows the ``failsafe_breadth``
        calmest children (smallest ``|beta|``; ties keep the batch order)."""
        return self._recovery_chain(pose, key) is not None

    def _recovery_chain(self, pose: tuple[float, float, float, float], key: StartKey,
                        chained: bool = False) -> list[tuple[StartKey, int, tuple[float, float, float, float],
                                                             StartKey]] | None:
        """The recovery :meth:`has_recovery` finds from ``pose`` and ``key``,
        as its primitives in order, each ``(batch key, row, end pose, end
        key)``, ending at a calm child of the first level that has one: the
        calmest, or with ``chained`` the one furthest along the road (of the
        ``failsafe_breadth`` furthest) that has a recovery of its own, so
        that the car can go on from there (else the calmest). None when
        there is none."""
        term = self.config.terminal
        frontier = [(pose, key, ())]
        for _ in range(term.failsafe_depth):
            nxt = []
            for p, k, path in frontier:
                children = self._children(p, k, self.envelope_bound, prune_lateral=False,
                                          extra_m=self.tracking_margin_m)[1]
                if children is None:
                    continue
                calm = np.abs(children.beta_rad)
                order = np.argsort(calm, kind="stable")
                if calm[order[0]] <= term.failsafe_beta_max_rad:
                    if not chained:
                        return list(path) + [_link(k, children, int(order[0]))]
                    ok = np.flatnonzero(calm <= term.failsafe_beta_max_rad)
                    for i in ok[np.argsort(-children.s_m[ok], kind="stable")][:term.failsafe_breadth].tolist():
                        link = _link(k, children, i)
                        if self.has_recovery(link[2], link[3]):
                            return list(path) + [link]
                    return list(path) + [_link(k, children, int(order[0]))]
                for i in order[:term.failsafe_breadth].tolist():
                    link = _link(k, children, i)
                    nxt.append((link[2], link[3], path + (link,)))
            frontier = nxt[:term.failsafe_breadth]
            if not frontier:
                return None
        return None

    def recovery_plan(self, state: State, t0_s: float = 0.0, s_ref_m: float | None = None) -> Plan | None:
        """The fail-safe recovery from ``state`` (at time ``t0_s`` [s]) as a
        plan: the chain of at most ``terminal.failsafe_depth`` primitives on
        the road and within the braking envelope to a calm state that the
        fail-safe tail requires of every committed plan's end
        (:meth:`has_recovery`; it ends at the calm child furthest along the
        road that has a recovery of its own, else at the calmest). A drive
        appends it to a committed reference that would otherwise run out
        (``terminal.failsafe_extend``). ``s_ref_m``: as in :meth:`plan`.

        Returns:
            The plan (``stats.stop_reason`` ``"recovery"``), or None when ``state``
            has no recovery, or the extension is off (``terminal.failsafe_extend``
            false, or the plain search, which has no fail-safe tail).
        """
        term = self.active_terminal
        if not (term.failsafe_enabled and term.failsafe_extend):
            return None
        t_start = time.perf_counter()
        s_root = self._root_progress(state, s_ref_m)
        pose = (state.x_m, state.y_m, state.psi_rad, s_root)
        nodes = NodeStore(pose, StartKey(state.v_mps, state.beta_rad, state.r_radps, state.delta_rad, state.lam))
        chain = self._recovery_chain(pose, nodes.start[0], chained=True)
        if chain is None:
            return None
        ids = [0]
        for batch_key, row, end, end_key in chain:
            ids.append(nodes.add(ids[-1], batch_key, row, end, end_key, 0.0))
        plan = self._assemble(state, t0_s, s_root, ids[1:], nodes)
        return dataclasses.replace(plan, stats=PlanStats(0, 0, 0, 1e3 * (time.perf_counter() - t_start),
                                                         len(chain), "recovery", 0, 0))

    def _has_viable_child(self, pose: tuple[float, float, float, float], key: StartKey,
                          prune_env: EnvelopeBound | None) -> bool:
        """True if at least one primitive from ``key`` at ``pose`` keeps the
        footprint on the road (with the search margin) and, with
        ``prune_env``, ends within the braking envelope."""
        return self._children(pose, key, prune_env, prune_lateral=False,
                              extra_m=self.tracking_margin_m)[1] is not None

    def _cell_keys(self, children: Children, depth: int, s_root: float, psi_root: float) -> list[int]:
        """Packed grid cells (depth, s, d, psi, v, beta, r) of the children;
        s and psi relative to the root's."""
        inv, ch = self._inv_cell, children
        return _pack_cells([np.full(len(ch), depth), np.floor((ch.s_m - s_root) * inv[0]).astype(np.int64),
                            np.floor(ch.d_m * inv[1]).astype(np.int64),
                            np.floor((ch.psi_rad - psi_root) * inv[2]).astype(np.int64),
                            np.floor(ch.v_mps * inv[3]).astype(np.int64),
                            np.floor(ch.beta_rad * inv[4]).astype(np.int64),
                            np.floor(ch.r_radps * inv[5]).astype(np.int64)]).tolist()

    def laterally_viable(self, s_m: np.ndarray, d_m: np.ndarray, course_rad: np.ndarray,
                         v_mps: np.ndarray) -> np.ndarray:
        """True where the car can still null its speed towards the nearer
        road edge before its footprint reaches it.

        With ``u = v sin(course - theta(s))`` the lateral speed (positive
        towards the left edge), ``D`` the room between the footprint and that
        edge, and ``a`` the tyres' friction limit ``D_MF g`` (times
        ``costs.lateral_accel_share``), the car needs ``u^2 <= 2 D (a + kappa
        v^2)`` towards the left edge and ``u^2 <= 2 D (a - kappa v^2)``
        towards the right one (the road's own curvature ``kappa`` helps on
        the inside and costs on the outside). A child that fails is as good
        as off the road: it is dropped like a collision. With the share at 1
        the acceleration is physical: no transient turns harder than the
        friction allows. (The ESM's largest steady lateral acceleration is
        lower, 4.23 m/s^2 against 5.89 on gravel: transients exceed it, so it
        would drop children that can still turn away.) The rule holds the
        speed: braking, which lowers the lateral acceleration a bend needs,
        is not counted, so a dropped child might still have been saved.
        """
        road = self.road
        kap, theta, w_left, w_right = road.lateral_profile(road.wrap_s(s_m))
        u = v_mps * np.sin(course_rad - theta)
        half = 0.5 * self.vehicle.width_m
        room_left = np.maximum(w_left - d_m - half, 0.0)
        room_right = np.maximum(w_right + d_m - half, 0.0)
        a = self.lateral_accel_mps2
        kv2 = kap * v_mps ** 2
        left_ok = u * u <= 2.0 * room_left * np.maximum(a + kv2, 0.0)
        right_ok = u * u <= 2.0 * room_right * np.maximum(a - kv2, 0.0)
        return np.where(u > 0.0, left_ok, right_ok)

    # ------------------------------------------------------------------ plan

    def plan(self, state: State, t0_s: float = 0.0, s_ref_m: float | None = None,
             keep_tree: bool = False, realtime: bool = True, deadline_s: float | None = None) -> Plan:
        """Plan from ``state`` (at time ``t0_s``).

        Args:
            state: the root state (with the inputs applied at that instant).
            t0_s: time of the root [s].
            s_ref_m: unwrapped progress near the root [m] (closed roads: picks
                the lap); default: the root's own station.
            keep_tree: also return the explored tree (for pictures).
            realtime: stop the searches at ``timing.search_deadline_s``
                after the call (False: no deadline, e.g. for the plan made
                before the start, while the car waits).
            deadline_s: with ``realtime``, the ``time.perf_counter()`` [s]
                at which the searches stop instead (a second search of the
                same cycle keeps the cycle's deadline); None = the call's
                start plus ``timing.search_deadline_s``.

        Returns:
            :class:`Plan` (``feasible`` False if no primitive from the root
            stays on the road).
        """
        t_start = time.perf_counter()
        lib = self.library
        hits0, miss0 = lib.cache_hits, lib.cache_misses
        s_root = self._root_progress(state, s_ref_m)
        nodes = NodeStore((state.x_m, state.y_m, state.psi_rad, s_root),
                          StartKey(state.v_mps, state.beta_rad, state.r_radps, state.delta_rad, state.lam))
        costs = self.active_costs
        h_root = float(self.heuristic_m(s_root, state.v_mps, 0))
        run = _Search(nodes, keep_tree, costs.heuristic_weight)
        run.open.push(-1, costs.heuristic_weight * h_root, 0.0, 0)
        timing = self.config.timing
        deadline = math.inf
        if realtime and timing.search_deadline_s > 0:
            deadline = t_start + timing.search_deadline_s if deadline_s is None else float(deadline_s)
        self._search(run, s_root, state.psi_rad, max_batches=timing.max_batches or None, deadline=deadline)
        counts = [run.expanded, run.generated, run.evaluated]
        improved, late = 0, run.stop == "late"
        cycle_cap = costs.cycle_max_batches if costs.cycle_max_batches > 0 else math.inf
        for weight in costs.improve_weights:
            if run.goal_id is None:
                break
            batches_left = min(costs.improve_max_batches, cycle_cap - (lib.cache_misses - miss0))
            if batches_left <= 0:
                break
            g_best = nodes.g[run.goal_id]
            nodes_w = NodeStore(nodes.pose[0], nodes.start[0])
            run_w = _Search(nodes_w, keep_tree, weight, bound_g=g_best)
            run_w.open.push(-1, weight * h_root, 0.0, 0)
            self._search(run_w, s_root, state.psi_rad,
                         max_batches=int(batches_left),
                         deadline=min(deadline, t_start + costs.improve_time_max_s if costs.improve_time_max_s > 0
                                      else math.inf))
            counts = [c + n for c, n in zip(counts, (run_w.expanded, run_w.generated, run_w.evaluated))]
            late = late or run_w.stop == "late"
            if run_w.goal_id is not None and nodes_w.g[run_w.goal_id] < g_best:
                run, nodes = run_w, nodes_w
                improved += 1
        chosen, tail_safe = run.chosen, True
        if self.active_terminal.failsafe_enabled and run.goal_id is None and chosen > 0:
            # no safe horizon node was found: the best partial plan with a recovery
            chosen, tail_safe = self._safe_partial(run)
        chain = nodes.path_to(chosen)
        plan = self._assemble(state, t0_s, s_root, chain, nodes)
        if not tail_safe:
            plan = dataclasses.replace(plan, tail_safe=False)
        self._last = (_Resumable(run, state, t0_s, s_root, chain)
                      if run.goal_id is not None else None)
        plan = self._maybe_refined(plan, t_start)
        tree = run.tree(len(lib.check_idx) + 1) if keep_tree else None
        stats = PlanStats(*counts, 1e3 * (time.perf_counter() - t_start), len(chain), run.stop,
                          lib.cache_hits - hits0, lib.cache_misses - miss0, improved,
                          float(nodes.g[chosen]), late)
        log.debug("plan: depth %d, %s, %d expanded, %d evaluated, %d dead-end goals, %.1f ms", len(chain),
                  run.stop, run.expanded, run.evaluated, run.dead_ends, stats.wall_time_ms)
        return dataclasses.replace(plan, tree=tree, stats=stats)

    def _safe_partial(self, run: _Search) -> tuple[int, bool]:
        """The end node of the plan of a search that selected no safe
        horizon node, and whether it has a recovery: of the search's deepest
        nodes, the furthest along the road (the search's own choice,
        :attr:`_Search.chosen`, first) that has one, trying at most
        ``terminal.failsafe_partial_candidates`` of them; else the search's
        choice, without one. Horizon nodes the search already found without
        a recovery count as tried, without trying them again."""
        nodes, best = run.nodes, run.best_id
        k, depth = self.active_terminal.failsafe_partial_candidates, nodes.depth[best]
        same = (sorted((i for i in range(1, len(nodes)) if nodes.depth[i] == depth and i != best),
                       key=lambda i: -nodes.pose[i][3]) if k > 1 else [])
        for nid in ([best] + same)[:k]:
            if nid not in run.dead_end_ids and self.has_recovery(nodes.pose[nid], nodes.start[nid]):
                return nid, True
        return best, False

    def _maybe_refined(self, plan: Plan, t_start: float) -> Plan:
        """``plan`` refined when the refinement is on, the plan reaches the
        horizon with a safe tail and the search (since ``t_start``,
        ``time.perf_counter()`` [s]) left time for it."""
        if self.refiner is not None and plan.depth == self.config.timing.horizon_primitives and plan.tail_safe:
            if time.perf_counter() - t_start > self.config.refine.search_time_max_s:
                return dataclasses.replace(plan, refinement=RefineOutcome("late", "", 0, 0.0, math.nan))
            return self._refined(plan)
        return plan

    def alternative(self, fault_sample: int, max_expansions: int, deadline: float = math.inf) -> Plan | None:
        """The next plan of the last search, one that leaves the primitive
        the fault lies in: the search of the last :meth:`plan` (or of the
        last call of this method) resumes with the subtree of the node that
        ends that primitive of its last plan blocked (or, when a sibling of
        that node was blocked before, of the primitive before, and so on:
        the fault then lies in the state the earlier primitives left), until it selects
        another horizon node (with the same look-ahead and fail-safe
        checks), has closed ``max_expansions`` more nodes or reaches
        ``deadline`` (``time.perf_counter()`` [s]).

        A closed-loop drive calls this when the controller, driving a plan
        on the nominal car, takes it off the road or beyond the side-slip
        bound (``fault_sample``: the first sample of the plan where it
        does, counted from its root): the search's next best plan is
        usually the same up to the primitive before.

        Returns:
            The plan (its ``stats`` count this resumption alone), or None
            when the last search reached no horizon node, or the resumed
            one found none.
        """
        last = self._last
        if last is None or not last.chain:
            return None
        t_start = time.perf_counter()
        lib, run = self.library, last.run
        hits0, miss0 = lib.cache_hits, lib.cache_misses
        counts0 = (run.expanded, run.generated, run.evaluated)
        M = self.config.timing.steps_per_primitive
        j = min(max(int(fault_sample) - 1, 0) // M, len(last.chain) - 1)
        # A fault again in a primitive whose sibling was blocked before lies
        # in the state the primitives before it left: block one level up.
        parent = run.nodes.parent
        while j > 0 and parent[last.chain[j]] in run.blocked_parents:
            j -= 1
        run.blocked.add(last.chain[j])
        run.blocked_parents.add(parent[last.chain[j]])
        run.goal_id, run.stop = None, "open_empty"
        self._search(run, last.s_root, last.root.psi_rad,
                     deadline=deadline, budget=run.expanded + max_expansions)
        if run.goal_id is None:
            self._last = None
            return None
        last.chain = run.nodes.path_to(run.goal_id)
        plan = self._assemble(last.root, last.t0_s, last.s_root, last.chain, run.nodes)
        plan = self._maybe_refined(plan, t_start)
        counts = [n - c for n, c in zip((run.expanded, run.generated, run.evaluated), counts0)]
        stats = PlanStats(*counts, 1e3 * (time.perf_counter() - t_start), len(last.chain), run.stop,
                          lib.cache_hits - hits0, lib.cache_misses - miss0, 0, float(run.nodes.g[run.goal_id]))
        return dataclasses.replace(plan, stats=stats)

    def _refined(self, plan: Plan) -> Plan:
        """The searched ``plan`` refined (:mod:`planner.refine`) if the
        refined one passes every check, else the searched one; either way
        with the :class:`planner.refine.RefineOutcome` attached."""
        S, U = StateIndex, InputIndex
        veh, road = self.vehicle, self.road

        def has_recovery(x: np.ndarray, u: np.ndarray, s_m: float) -> bool:
            key = StartKey(float(x[S.V]), float(x[S.BETA]), float(x[S.R]), float(u[U.DELTA]), float(u[U.LAM]))
            return self.has_recovery((float(x[S.X]), float(x[S.Y]), float(x[S.PSI]), s_m), key)

        def on_road(x: np.ndarray, s_hint: np.ndarray) -> np.ndarray:
            ok = road.footprint_on_road(x[:, S.X], x[:, S.Y], x[:, S.PSI], veh.length_m, veh.width_m,
                                        s_hint=road.wrap_s(s_hint))
            # The refinement's obstacle rows hold on its NLP path; what is
            # committed is the rollout, so it is checked exactly here as well.
            if road.obstacles:
                ok = ok & (footprint_clearance(road.obstacles, x[:, S.X], x[:, S.Y], x[:, S.PSI], veh.length_m,
                                               veh.width_m, horizon_m=1.0) > 0.0)
            return ok

        envelope = self.envelope_bound.envelope_mps if self.envelope_bound is not None else None
        out = self.refiner.refine(road, plan.states, plan.inputs, plan.s_m, plan.d_m, envelope_mps=envelope,
                                  has_recovery=has_recovery if self.active_terminal.failsafe_enabled else
                                  (lambda x, u, s: True), on_road=on_road)
        info = dataclasses.replace(out, states=None, inputs=None, s_m=None, d_m=None)
        if not out.refined:
            log.debug("refinement not committed: %s (%s, %d iterations)", out.status, out.solver_status,
                      out.iterations)
            return dataclasses.replace(plan, refinement=info)
        M = self.config.timing.steps_per_primitive
        return dataclasses.replace(plan, states=out.states, inputs=out.inputs, s_m=out.s_m, d_m=out.d_m,
                                   node_states=out.states[::M].copy(), node_keys=None, refinement=info,
                                   families=np.full(plan.depth, Family.REFINED, dtype=np.int8))

    def _root_progress(self, state: State, s_ref_m: float | None) -> float:
        """Station [m] of the root: near ``s_ref_m`` if given, else wrapped
        into the lap."""
        s, _, _ = self.raster.frenet(np.array([state.x_m]), np.array([state.y_m]))
        if s_ref_m is not None:
            return float(self.road.unwrap_progress(float(s[0]), s_ref_m))
        return float(self.road.wrap_s(float(s[0])))

    def _search(self, run: _Search, s_root: float, psi_root: float, max_batches: int | None = None,
                deadline: float = math.inf, budget: int | None = None) -> None:
        """The A* loop: close the cheapest open node, expand it, until a
        horizon node is selected, OPEN is empty or the budget is spent.

        The heuristic's weight and the cost bound are the run's
        (:class:`_Search`). ``max_batches``: stop (``batches``) once the search
        has computed this many primitive batches (cache misses).
        ``deadline``: stop (``late``) at this ``time.perf_counter()`` [s],
        once the search has closed at least one node (a first search late
        from the start still has its root's children).
        ``budget``: stop (``budget``) when ``run.expanded`` reaches it
        (default ``timing.max_expansions``)."""
        k_hor = self.config.timing.horizon_primitives
        budget = self.config.timing.max_expansions if budget is None else budget
        prune_env = self.envelope_bound if self.active_costs.prune_overspeed else None
        use_terminal = terminal_terms_on(self.active_terminal)
        nodes = run.nodes
        lib = self.library
        miss_limit = math.inf if max_batches is None else lib.cache_misses + max_batches
        while len(run.open):
            if run.expanded >= budget:
                run.stop = "budget"
                break
            if lib.cache_misses >= miss_limit:
                run.stop = "batches"
                break
            if deadline < math.inf and run.expanded > 0 and time.perf_counter() >= deadline:
                run.stop = "late"
                break
            cell, nid, _ = run.open.pop()
            if cell in run.closed:
                continue
            if run.blocked and run.in_blocked_subtree(nid):
                continue                                # resumed search: a subtree already rejected
            run.closed.add(cell)
            if nodes.depth[nid] >= k_hor:
                if (self.active_terminal.goal_lookahead
                        and not self._has_viable_child(nodes.pose[nid], nodes.start[nid], prune_env)):
                    run.dead_end_ids.add(nid)
                    run.expanded += 1                   # the look-ahead costs about one expansion
                    continue
                if (self.active_terminal.failsafe_enabled
                        and not self.has_recovery(nodes.pose[nid], nodes.start[nid])):
                    run.dead_end_ids.add(nid)
                    run.expanded += 1                   # counted like an expansion against the budget
                    continue
                run.stop, run.goal_id = "horizon", nid
                break
            run.expanded += 1
            if run.keep_tree:
                run.closed_ids.append(nid)
            self._expand(run, nid, prune_env, use_terminal, s_root, psi_root)

    def _expand(self, run: _Search, nid: int, prune_env: EnvelopeBound | None, use_terminal: bool,
                s_root: float, psi_root: float) -> None:
        """Generate the children of node ``nid``, cost them (with the run's
        heuristic weight) and record those whose cost plus heuristic is
        below the run's cost bound."""
        nodes, weight, bound_g = run.nodes, run.weight, run.bound_g
        root = nodes.depth[nid] == 0
        measured = root and self.tracking_margin_m > 0.0     # the root of a tracked plan: the measured car

        lateral = self.active_costs.prune_lateral

        def children_of(lateral: bool = lateral, side: bool = True, **rule):
            return self._children(nodes.pose[nid], nodes.start[nid], prune_env, lateral, prune_gates=True,
                                  side_bound=side, **rule)

        cl = self.config.closed_loop

        def measured_children(lateral: bool, side: bool):
            # The measured car's children keep the extra clearance over the
            # second half of their primitive; if none does (and with
            # closed_loop.root_margin_fallback), those that keep the search
            # margin alone (the plan is still realised and checked on the road).
            n, ch = children_of(lateral, side, extra_m=0.0, ramp_m=self.tracking_margin_m)
            if ch is None and cl.root_margin_fallback:
                n, ch = children_of(lateral, side)
            return n, ch

        def measured_ladder(side: bool):
            n, ch = measured_children(lateral, side)
            if ch is None and cl.root_local_sagitta and not self.local_sagitta:
                # Still none: the road-wide sagitta (the tightest inside edge of
                # the whole road) may be what no child of a measured car near an
                # edge can keep. Check the root's children against the bends near
                # it instead, on the road over the first half of the primitive and
                # with the search margin over the second.
                n, ch = children_of(side=side, ramp_m=0.0, local_sagitta=True)
            if ch is None and lateral and cl.root_lateral_fallback:
                # Every child that keeps the road heads for an edge faster than
                # it could turn away at constant speed (the lateral prune, which
                # does not count braking). The measured car is where it is: let
                # its children brake and turn; their own children are pruned again.
                n, ch = measured_children(False, side)
                if ch is not None:
                    log.debug("root: every child fails the lateral prune; %d kept without it", len(ch))
            return n, ch

        if not measured:
            n_tried, children = children_of(extra_m=0.0 if root else self.tracking_margin_m)
        else:
            n_tried, children = measured_ladder(True)
            if children is None and self._side_bound_binds(nodes.start[nid]):
                # The measured car may be sliding past the sideways-speed bound
                # already (or be bound to: a car rotating fast at speed): it is
                # where it is, so its own children are not held to the bound;
                # theirs are again. (When the bound removed none of them, the
                # ladder without it would find none either, so it is not run.)
                n_tried, children = measured_ladder(False)
                if children is not None:
                    log.debug("root: no child within the sideways-speed bound; %d kept without it", len(children))
        run.evaluated += n_tried
        if children is None:
            return
        g, f, h = self._child_costs(nid, nodes, children, use_terminal, weight)
        if math.isfinite(bound_g):
            keep = g + h < bound_g
            if not np.any(keep):
                return
            if not np.all(keep):
                children, g, f = children.subset(keep), g[keep], f[keep]
        cells = self._cell_keys(children, nodes.depth[nid] + 1, s_root, psi_root)
        if run.keep_tree:
            run.record_edges(nodes.pose[nid], children)
        run.record(nid, children, g, f, cells)

    def _assemble(self, root: State, t0_s: float, s_root: float, chain: list[int], nodes: NodeStore) -> Plan:
        """States, inputs and Frenet coordinates along a chain of nodes."""
        S, U = StateIndex, InputIndex
        M = self.config.timing.steps_per_primitive
        n = len(chain) * M + 1
        states = np.empty((n, len(S)))
        inputs = np.empty((n, len(U)))
        states[0] = root.to_array()
        inputs[0] = root.inputs_array()
        families = np.empty(len(chain), dtype=np.int8)
        node_states = np.empty((len(chain) + 1, len(S)))
        node_states[0] = states[0]
        for j, nid in enumerate(chain):
            x0, y0, psi0, _ = nodes.pose[nodes.parent[nid]]
            fs = self.library.fine(nodes.batch_key[nid], nodes.row[nid])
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
            states[(j + 1) * M, S.X], states[(j + 1) * M, S.Y], states[(j + 1) * M, S.PSI] = nodes.pose[nid][:3]
            node_states[j + 1] = states[(j + 1) * M]
            families[j] = self.library.batch(nodes.batch_key[nid]).family[nodes.row[nid]]
        t = t0_s + np.arange(n) * self.config.timing.integration_step_s
        s_approx, _, _ = self.raster.frenet(states[:, S.X], states[:, S.Y])
        s_approx = self.road.unwrap_progress(s_approx, s_root)
        s_ex, d_ex = self.road.to_frenet(states[:, S.X], states[:, S.Y], s_hint=self.road.wrap_s(s_approx))
        s_ex = self.road.unwrap_progress(s_ex, s_approx)
        node_keys = np.array([tuple(nodes.start[0])] + [tuple(nodes.start[nid]) for nid in chain], dtype=float)
        return Plan(t, states, inputs, s_ex, d_ex, node_states, families, None,
                    PlanStats(0, 0, 0, 0.0, len(chain), "", 0, 0), node_keys=node_keys)
