"""The receding-horizon loop, the config loader and the CLI's error path."""
import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from esm.common.errors import ConfigError
from esm.model import StateIndex
from esm.params import load_surface, load_vehicle
from planner.config import DEFAULT_CONFIG_PATH, load_planner_config
from planner.drive import drive, start_state
from planner.road import load_road
from planner.search import PlanStats, Planner

from machine_free import machine_free

S = StateIndex


@pytest.fixture(scope="module")
def planner(manifold):
    """The U-turn planner, without the searches' deadline (plans compared
    across drives must not depend on the machine)."""
    veh, sur = load_vehicle(), load_surface()
    return Planner(manifold, load_road("uturn"), veh, sur, machine_free())


class _Wrapped:
    """A planner wrapped for a drive: :meth:`plan` numbers the calls
    (cycles, 0-based) and hands each plan of the inner planner to
    :meth:`change`."""

    def __init__(self, inner, cycles):
        self.inner, self.cycles, self.calls = inner, set(cycles), 0
        self.road, self.config, self.vehicle = inner.road, inner.config, inner.vehicle

    def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False, realtime=True):
        k, self.calls = self.calls, self.calls + 1
        return self.change(k, self.inner.plan(state, t0_s, s_ref_m, keep_tree, realtime))

    def change(self, k, p):
        return p


class FlakyPlanner(_Wrapped):
    """Wraps a planner; returns no plan on the given cycles (0-based; -n:
    every cycle from n on)."""

    def change(self, k, p):
        if k in self.cycles or (self.cycles and min(self.cycles) < 0 and k >= -min(self.cycles)):
            return dataclasses.replace(p, t_s=p.t_s[:1], states=p.states[:1], inputs=p.inputs[:1],
                                       s_m=p.s_m[:1], d_m=p.d_m[:1], node_states=p.node_states[:1],
                                       families=p.families[:0],
                                       stats=PlanStats(0, 0, 0, 0.0, 0, "open_empty", 0, 0))
        return p


def test_drive_survives_a_cycle_without_plan(planner):
    flaky = FlakyPlanner(planner, {2})
    res = drive(flaky, start_state(planner.road, 12.0))
    assert res.failed_plans == 1
    assert res.status == "finished" and res.completed and res.on_road
    assert res.finish_time_s is not None and 9.0 < res.finish_time_s < 16.0
    assert len(res.plan_time_ms) == res.replans
    # the plan made before the start apart from the replanning cycles
    assert res.first_plan_ms == res.plan_time_ms[0] > 0.0
    np.testing.assert_array_equal(res.cycle_time_ms, res.plan_time_ms[1:])
    t = res.trajectory.t_s
    assert np.allclose(np.diff(t), planner.config.timing.integration_step_s)


def test_drive_stops_cleanly_when_nothing_is_left(planner):
    flaky = FlakyPlanner(planner, {-1})      # every cycle from cycle 1 on fails
    res = drive(flaky, start_state(planner.road, 12.0))
    assert res.status == "no_plan"
    assert not res.completed and res.finish_time_s is None
    # The car drove the whole first plan, then stopped.
    first = planner.plan(start_state(planner.road, 12.0))
    assert res.trajectory.t_s[-1] == pytest.approx(first.t_s[-1])


class _GivingUp(_Wrapped):
    """Wraps a planner; every call from the second on finds no plan (it
    searches from the root moved 40 m beside the road), and the fail-safe
    recovery is the inner planner's."""

    def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False, realtime=True):
        k, self.calls = self.calls, self.calls + 1
        if k > 0:
            state = dataclasses.replace(state, y_m=state.y_m + 40.0)
        return self.inner.plan(state, t0_s, s_ref_m, keep_tree, realtime)

    def recovery_plan(self, state, t0_s=0.0, s_ref_m=None):
        return self.inner.recovery_plan(state, t0_s=t0_s, s_ref_m=s_ref_m)


@pytest.mark.parametrize("extend", [True, False])
def test_a_reference_about_to_run_out_goes_on_into_the_recovery_from_its_end(planner, extend):
    """``terminal.failsafe_extend``: every cycle after the first plan finds
    nothing, so the committed reference is about to run out. The drive
    then appends the fail-safe recovery from its end
    (:meth:`Planner.recovery_plan`) and drives it: the samples after the
    first plan are that recovery's, exactly; each later extension starts
    where the last ended, calm, so the car drives on along the road until no
    recovery is left (2 m before the U-turn's end, where no primitive
    fits on the road any more), and the drive ends ``no_plan`` there, 44 m
    further and 6.4 s later, calm. Without the option the car stops at the
    first plan's end (as without a recovery)."""
    from planner.state import State

    cfg = planner.config.replace(terminal={"failsafe_extend": extend})
    inner = Planner(planner.manifold, planner.road, planner.vehicle, planner.surface, cfg)
    start = start_state(planner.road, 12.0)
    res = drive(_GivingUp(inner, ()), start)
    first = inner.plan(start)
    t = res.trajectory.t_s
    assert res.status == "no_plan" and res.on_road and not res.completed
    if not extend:
        assert res.extended_plans == 0 and t[-1] == pytest.approx(first.t_s[-1])
        return
    end = State.from_arrays(first.states[-1], first.inputs[-1])
    end = dataclasses.replace(end, **dict(zip(("v_mps", "beta_rad", "r_radps", "delta_rad", "lam"),
                                              first.node_keys[-1].tolist())))
    tail = inner.recovery_plan(end, t0_s=float(first.t_s[-1]), s_ref_m=float(first.s_m[-1]))
    i0 = len(first.t_s) - 1
    n = len(tail.t_s)
    np.testing.assert_allclose(t[i0:i0 + n], tail.t_s, rtol=0.0, atol=1e-9)
    np.testing.assert_array_equal(res.trajectory.x_m[i0:i0 + n], tail.states[:, S.X])
    np.testing.assert_array_equal(res.trajectory.beta_rad[i0:i0 + n], tail.states[:, S.BETA])
    assert res.extended_plans >= 3 and res.failed_plans == res.replans - 1
    assert t[-1] > first.t_s[-1] + 5.0 and res.trajectory.s_m[-1] > first.s_m[-1] + 25.0
    assert res.trajectory.s_m[-1] > planner.road.finish_s_m - 5.0
    assert abs(res.trajectory.beta_rad[-1]) <= cfg.terminal.failsafe_beta_max_rad + cfg.primitives.lattice_beta_rad


def test_a_tracked_car_drives_on_into_the_realised_recovery(planner):
    """``terminal.failsafe_extend`` in closed loop, with the real executor:
    the lagged plant (lags, dead time, noise) tracks the first plan, then
    every cycle finds nothing. The recovery from the reference's end is
    realised (the nominal car under the controller) and appended, the LQR
    of the extended reference is designed, and the true car drives on into
    it, three times here: past the first plan's end (6.4 s) by more than
    two primitives, on the road, within 0.3 m of the reference it tracks."""
    from planner.drive import planner_for_plant
    from planner.plant import load_plant

    road, veh, sur = planner.road, planner.vehicle, planner.surface
    start = start_state(road, 12.0)
    inner, ex = planner_for_plant(planner.manifold, road, veh, sur, planner.config,
                                  load_plant("lagged").on_nominal(veh, sur), start)
    res = drive(_GivingUp(inner, ()), start, executor=ex)
    step = planner.config.timing.primitive_duration_s
    assert res.status == "no_plan" and res.on_road and res.extended_plans >= 1
    assert res.trajectory.t_s[-1] > planner.config.timing.horizon_primitives * step + 2 * step
    assert res.tracking.lateral_error_max_m < 0.3


class LatePlanner(_Wrapped):
    """Wraps a planner; marks its plans on the given cycles as late (a
    search stopped on the wall-clock deadline)."""

    def change(self, k, p):
        return dataclasses.replace(p, stats=dataclasses.replace(p.stats, late=True)) if k in self.cycles else p


def test_drive_counts_the_cycles_whose_search_was_late(planner):
    """``late_plans`` counts the cycles whose plan says a search stopped on
    the deadline, and nothing else (0 on the same drive without them)."""
    res = drive(LatePlanner(planner, {0, 3, 4}), start_state(planner.road, 12.0))
    assert res.status == "finished" and res.late_plans == 3
    assert drive(LatePlanner(planner, ()), start_state(planner.road, 12.0)).late_plans == 0


class WaitingPlanner(_Wrapped):
    """Wraps a planner; on the given cycles the plan waits 0.3 s before it
    returns (as a drive waits for a core on a loaded machine), and its
    wall time says so."""

    def change(self, k, p):
        import time

        if k not in self.cycles:
            return p
        time.sleep(0.3)
        return dataclasses.replace(p, stats=dataclasses.replace(p.stats, wall_time_ms=p.stats.wall_time_ms + 300.0))


def test_the_slowest_cycles_cpu_time_tells_waiting_from_computing(planner):
    """``cycle_cpu_ms`` holds the drive thread's CPU time in each replanning
    cycle (as many as ``cycle_time_ms``). A cycle that waited 0.3 s without
    computing shows the wait in its wall time and not in its CPU time. The
    slowest cycle by wall time reports its CPU time (``slowest_cycle_cpu_ms``,
    the sweep's ``plan_time_max_cpu_ms``) and, with perfect actuation, where
    a cycle's wall time is its searches' (``search_time_ms``), its search
    time. (Which cycle is the slowest depends on the machine and its load: a
    computing cycle on a slow or busy machine may take longer than the wait.)"""
    res = drive(WaitingPlanner(planner, {3}), start_state(planner.road, 12.0))
    wall, cpu = res.cycle_time_ms, res.cycle_cpu_ms
    assert res.completed and len(cpu) == len(wall) == res.replans - 1 and np.all(cpu > 0.0)
    assert wall[2] >= 300.0 and cpu[2] < wall[2] - 290.0
    slowest = int(np.argmax(wall))
    assert res.slowest_cycle_cpu_ms == cpu[slowest]
    # perfect actuation: a cycle is its searches
    assert res.slowest_cycle_search_ms == wall[slowest]
    np.testing.assert_array_equal(res.search_time_ms, res.plan_time_ms)


class CollectorWatch(_Wrapped):
    """Wraps a planner; records, per call, whether Python's cyclic garbage
    collector was on while the plan was made. ``config`` may replace the
    drive's config (the inner planner plans as before)."""

    def __init__(self, inner, config=None):
        super().__init__(inner, ())
        self.config = config or inner.config
        self.collector_on = []

    def change(self, k, p):
        import gc

        self.collector_on.append(gc.isenabled())
        return p


def test_the_garbage_collector_waits_between_replanning_cycles(planner):
    """``timing.collector_between_cycles`` (default true): every cycle's
    searches run with the collector paused, the plan made before the start
    with it on, and the drive leaves it on. The plans are the same bit for
    bit as with the option off, when the collector is on throughout. A
    caller who turned the collector off keeps it off."""
    import gc

    assert planner.config.timing.collector_between_cycles and gc.isenabled()
    paused = CollectorWatch(planner)
    a = drive(paused, start_state(planner.road, 12.0))
    assert a.completed and len(paused.collector_on) == a.replans >= 10
    assert paused.collector_on[0] and not any(paused.collector_on[1:]) and gc.isenabled()
    free = CollectorWatch(planner, planner.config.replace(timing={"collector_between_cycles": False}))
    b = drive(free, start_state(planner.road, 12.0))
    assert all(free.collector_on) and len(free.collector_on) == b.replans
    for name in ("t_s", "x_m", "y_m", "psi_rad", "v_mps", "beta_rad", "yaw_rate_radps", "delta_rad", "lam"):
        np.testing.assert_array_equal(getattr(a.trajectory, name), getattr(b.trajectory, name))
    gc.disable()
    try:
        off = CollectorWatch(planner)
        drive(off, start_state(planner.road, 12.0), max_time_s=3.0)
        assert not any(off.collector_on) and not gc.isenabled()
    finally:
        gc.enable()


def test_the_first_plan_is_made_without_the_deadline(manifold):
    """The plan made before the start (the car waits for it) ignores
    ``timing.search_deadline_s``; every later cycle keeps it. With a
    deadline spent at once, the first plan reaches the horizon and is not
    late; each later cycle's is late and one primitive deep."""
    veh, sur = load_vehicle(), load_surface()
    cfg = load_planner_config().replace(timing={"search_deadline_s": 1e-9})
    planner = Planner(manifold, load_road("uturn"), veh, sur, cfg)
    res = drive(planner, start_state(planner.road, 12.0), keep_plans=True)
    first, later = res.plans[0], res.plans[1:]
    assert not first.stats.late and first.depth == cfg.timing.horizon_primitives
    assert later and all(p.stats.late and p.depth == 1 for p in later)
    assert res.late_plans == res.replans - 1


def _write(tmp_path, text):
    p = tmp_path / "planner.yaml"
    p.write_text(text)
    return p


def test_config_rejects_negative_horizon(tmp_path):
    text = DEFAULT_CONFIG_PATH.read_text().replace("horizon_primitives: 8", "horizon_primitives: -8")
    with pytest.raises(ConfigError, match="horizon_primitives") as exc:
        load_planner_config(_write(tmp_path, text))
    assert "planner.yaml" in str(exc.value)


def test_config_rejects_unknown_and_missing_keys(tmp_path):
    text = DEFAULT_CONFIG_PATH.read_text()
    typo = text.replace("  max_expansions:", "  horizon_primitivs: 3\n  max_expansions:", 1)
    assert typo != text
    with pytest.raises(ConfigError, match=r"\[timing\].*horizon_primitivs.*allowed fields: primitive_duration_s"):
        load_planner_config(_write(tmp_path, typo))
    with pytest.raises(ConfigError, match="unknown section.*timming"):
        load_planner_config(_write(tmp_path, text + "\ntimming: {max_expansions: 3}\n"))
    missing = "\n".join(line for line in text.splitlines() if not line.strip().startswith("max_expansions"))
    with pytest.raises(ConfigError, match=r"\[timing\]: missing field 'max_expansions'"):
        load_planner_config(_write(tmp_path, missing))
    no_grid = text[:text.index("\ngrid:")] + text[text.index("\nprimitives:"):]
    with pytest.raises(ConfigError, match="missing section.*grid"):
        load_planner_config(_write(tmp_path, no_grid))
    with pytest.raises(ConfigError, match=r"\[primitives\]: field 'esm_r_offsets_radps'"):
        load_planner_config(_write(tmp_path, text.replace("esm_r_offsets_radps: [0.0,", "esm_r_offsets_radps: [x,")))


def test_config_cross_field_error_names_section_and_field(tmp_path):
    text = DEFAULT_CONFIG_PATH.read_text().replace("check_step_s: 0.1 ", "check_step_s: 0.06")
    with pytest.raises(ConfigError, match="planner.yaml: field 'timing.primitive_duration_s'.*'timing.check_step_s'"):
        load_planner_config(_write(tmp_path, text))
    text = DEFAULT_CONFIG_PATH.read_text().replace("bicycle_dt_s: 0.1 ", "bicycle_dt_s: 0.05")
    with pytest.raises(ConfigError, match="field 'primitives.bicycle_dt_s'"):
        load_planner_config(_write(tmp_path, text))


def test_default_config_loads():
    cfg = load_planner_config()
    assert cfg.timing.horizon_primitives == 8 and cfg.timing.primitive_duration_s == pytest.approx(0.8)
    assert cfg.timing.steps_per_primitive == 40
    assert cfg.primitives.esm_speed_offsets_mps == (-0.75, 0.0, 0.75)       # lists load as tuples
    d = cfg.to_dict()
    assert list(d) == ["timing", "grid", "primitives", "costs", "terminal", "road", "closed_loop", "refine"]
    assert cfg.refine.enabled is False                                      # opt-in (README, Refinement)
    assert d["primitives"]["feasibility_check_fractions"] == [0.25, 0.75]


def _sections_except(a, b, changed):
    """Every (section, field) where ``a`` and ``b`` differ, beyond ``changed``."""
    da, db = a.to_dict(), b.to_dict()
    return {(s, k) for s in da for k in da[s] if da[s][k] != db[s][k]} - set(changed)


def test_variant_with_base_equals_default_but_for_its_overrides(tmp_path):
    p = _write(tmp_path, "base: default\ntiming: {max_expansions: 50}\n"
                         "primitives:\n  esm_speed_offsets_mps: [0.0]\nroad: {}\n")
    cfg, default = load_planner_config(p), load_planner_config()
    assert cfg.timing.max_expansions == 50 and cfg.primitives.esm_speed_offsets_mps == (0.0,)
    assert not _sections_except(cfg, default, {("timing", "max_expansions"), ("primitives", "esm_speed_offsets_mps")})
    # A base given as a path relative to the variant, itself with a base.
    (tmp_path / "sub").mkdir()
    q = tmp_path / "sub" / "more.yaml"
    q.write_text("base: ../planner.yaml\ncosts: {w_edge_m: 2.5}\n")
    more = load_planner_config(q)
    assert more.costs.w_edge_m == 2.5 and more.timing.max_expansions == 50
    assert not _sections_except(more, cfg, {("costs", "w_edge_m")})


def test_shipped_terminal_viability_is_default_plus_seven_values():
    tv = load_planner_config(DEFAULT_CONFIG_PATH.parent / "terminal_viability.yaml")
    changed = {("timing", "max_expansions")} | {("terminal", k) for k in (
        "w_term_beta_m_per_rad2", "w_term_r_m_per_radps2", "w_term_course_m_per_rad2",
        "w_term_overspeed_m_per_mps2", "terminal_envelope_share", "terminal_lookahead_s")}
    assert _sections_except(tv, load_planner_config(), set()) == changed


def test_shipped_drift_braking_is_the_default_with_the_drift_braking_envelope():
    base = load_planner_config()
    db = load_planner_config(DEFAULT_CONFIG_PATH.parent / "drift_braking.yaml")
    assert not base.costs.envelope_drift_braking
    assert db == base.replace(costs={"envelope_drift_braking": True})


def test_shipped_no_deadline_is_the_default_without_the_deadline():
    """``planner/configs/no_deadline.yaml`` changes only
    ``timing.search_deadline_s`` (to 0, no deadline), as the tests' own
    machine-free config does; the default has one, below T_rep."""
    base = load_planner_config()
    nd = load_planner_config(DEFAULT_CONFIG_PATH.parent / "no_deadline.yaml")
    assert nd == base.replace(timing={"search_deadline_s": 0.0}) == machine_free()
    assert 0.0 < base.timing.search_deadline_s < base.timing.replan_period_s
    with pytest.raises(ConfigError, match="timing.search_deadline_s"):
        base.replace(timing={"search_deadline_s": base.timing.replan_period_s})


def test_a_config_argument_names_a_file_or_a_shipped_config(tmp_path):
    """``--config`` takes a file, or the name of one in planner/configs; a
    name that is neither stays a path, for the loader's error."""
    from planner.config import CONFIG_DIR, shipped_or_file
    own = tmp_path / "no_deadline"                 # a file of that name wins
    own.write_text("base: default\n")
    assert shipped_or_file("no_deadline") == CONFIG_DIR / "no_deadline.yaml"
    assert shipped_or_file(str(own)) == own
    assert shipped_or_file("nowhere") == Path("nowhere")
    with pytest.raises(ConfigError, match="nowhere"):
        load_planner_config(shipped_or_file("nowhere"))


def test_overrides_follow_the_rules_of_a_variant_file():
    base = load_planner_config()
    cfg = base.overridden("cli", {"costs": {"heuristic_weight": 2}, "primitives": {"esm_speed_offsets_mps": [0, 0.5]}})
    assert cfg.costs.heuristic_weight == 2.0 and isinstance(cfg.costs.heuristic_weight, float)
    assert cfg.primitives.esm_speed_offsets_mps == (0.0, 0.5)
    assert not _sections_except(cfg, base, {("costs", "heuristic_weight"), ("primitives", "esm_speed_offsets_mps")})
    for changes, match in [({"costs": {"heuristic_weight": 0.5}}, r"cli \[costs\]: field 'heuristic_weight' must be >= 1.0"),
                           ({"costs": {"nope": 1}}, r"cli \[costs\]: unknown field\(s\) nope"),
                           ({"grd": {"x": 1}}, r"cli: unknown section\(s\) grd; allowed: timing"),
                           ({"costs": {"prune_lateral": 1}}, r"field 'prune_lateral' must be true or false"),
                           ({"timing": {"check_step_s": 0.06}}, r"cli: field 'timing.primitive_duration_s'")]:
        with pytest.raises(ConfigError, match=match):
            base.overridden("cli", changes)


@pytest.mark.parametrize("body, match", [
    ("grd: {cell_s_m: 1.0}", r"variant.yaml: unknown section\(s\) grd; allowed: base, timing, grid"),
    ("grid: {cell_s: 1.0}", r"variant.yaml \[grid\]: unknown field\(s\) cell_s; allowed fields: cell_s_m"),
    ("grid: {cell_s_m: wide}", r"variant.yaml \[grid\]: field 'cell_s_m' \[m\] must be a number"),
    ("costs: {prune_lateral: 1}", r"variant.yaml \[costs\]: field 'prune_lateral' must be true or false"),
    ("primitives: {straight_speed_fractions: [2.0]}",
     r"variant.yaml \[primitives\]: field 'straight_speed_fractions' values must lie in \[-1.0, 1.0\]"),
    ("grid: [1, 2]", r"variant.yaml \[grid\]: expected a mapping"),
    ("timing: {check_step_s: 0.06}", r"variant.yaml: field 'timing.primitive_duration_s'"),
])
def test_variant_errors_name_file_section_and_field(tmp_path, body, match):
    p = tmp_path / "variant.yaml"
    p.write_text(f"base: default\n{body}\n")
    with pytest.raises(ConfigError, match=match):
        load_planner_config(p)


def test_base_cycles_and_missing_bases_are_clear_errors(tmp_path):
    own = _write(tmp_path, "base: planner.yaml\n")
    with pytest.raises(ConfigError, match="base cycle: .*planner.yaml -> .*planner.yaml"):
        load_planner_config(own)
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\ngrid: {cell_s_m: 2.0}\n")
    with pytest.raises(ConfigError, match="base cycle: .*a.yaml -> .*b.yaml -> .*a.yaml"):
        load_planner_config(tmp_path / "a.yaml")
    with pytest.raises(ConfigError, match="base 'defualt' is not a shipped planner config.*shipped: default"):
        load_planner_config(_write(tmp_path, "base: defualt\n"))
    with pytest.raises(ConfigError, match="base 'nowhere.yaml' not found"):
        load_planner_config(_write(tmp_path, "base: nowhere.yaml\n"))
    with pytest.raises(ConfigError, match="'base' must be a shipped planner config name or a path"):
        load_planner_config(_write(tmp_path, "base: [default]\n"))


def test_replace_changes_one_section_and_checks_timing():
    cfg = load_planner_config()
    plain = cfg.replace(costs={"augmentations_enabled": False})
    assert not plain.costs.augmentations_enabled and plain.timing == cfg.timing
    with pytest.raises(ConfigError, match="unknown section"):
        cfg.replace(cost={"w_edge_m": 1.0})
    with pytest.raises(ConfigError, match="timing.planning_time_s"):
        cfg.replace(timing={"planning_time_s": 1.6})


def test_cli_bad_input_exits_2_without_files(tmp_path):
    out = tmp_path / "out"
    bad_cfg = _write(tmp_path, DEFAULT_CONFIG_PATH.read_text().replace("horizon_primitives: 8", "horizon_primitives: -1"))
    for args in (["--track", "no_such_track"], ["--track", "uturn", "--config", str(bad_cfg)]):
        r = subprocess.run([sys.executable, "-m", "planner", "drive", *args, "--out", str(out)],
                           capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
        assert r.returncode == 2
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert not out.exists()


def test_replanning_at_a_boundary_starts_from_the_node_key(manifold):
    """At a primitive boundary the drive plans from the node's own start (the
    key the plan's next primitive was computed from), so that primitive is
    among the new search's children, exactly."""
    import math
    from esm.model import StateIndex as S
    from planner.drive import _Reference
    from planner.primitives import StartKey
    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    planner = Planner(manifold, road, veh, sur, load_planner_config())
    plan = planner.plan(start_state(road, 12.0))
    assert plan.depth >= 2
    M = planner.config.timing.steps_per_primitive
    ref = _Reference.of(plan)
    root = ref.start_at(M)
    key = StartKey(root.v_mps, root.beta_rad, root.r_radps, root.delta_rad, root.lam)
    assert tuple(plan.node_keys[1]) == tuple(key)
    # ... and the plan's second primitive is a child of that key, placed at the node's pose
    b = planner.library.batch(key)
    x0, y0, psi0 = plan.states[M, S.X], plan.states[M, S.Y], plan.states[M, S.PSI]
    c, s = math.cos(psi0), math.sin(psi0)
    xe = x0 + c * b.x_m - s * b.y_m
    ye = y0 + s * b.x_m + c * b.y_m
    err = np.hypot(xe - plan.states[2 * M, S.X], ye - plan.states[2 * M, S.Y])
    assert err.min() < 1e-9
    # between boundaries the drive plans from the sample itself
    mid = ref.start_at(M // 2)
    assert mid.v_mps == plan.states[M // 2, S.V]


class _SpinningPlant:
    """A closed-loop executor whose car follows the plan exactly until
    ``t_spin`` [s], then slides sideways (|beta| above 90 deg)."""

    def __init__(self, t_spin):
        self.t_spin, self.commands, self.x = t_spin, np.zeros((0, 2)), None
        self.starts = []                                     # each realisation's ``start`` (None: the plan's own)

    def execute(self, t_s, states, inputs):
        x = states.copy()
        x[t_s >= self.t_spin, 4] = 1.7                       # StateIndex.BETA
        self.commands, self.x = inputs.copy(), x[-1]
        return x, inputs

    def commit(self, t_s, states, inputs):
        self.commands, self.x = inputs[:1].copy(), states[0]

    def measured_state(self):
        return self.x

    def predict(self, inputs):
        return self.x

    def realise(self, t_s, states, inputs, nominal_ok=None, start=None):
        from planner.tracking import Realisation

        self.starts.append(None if start is None else np.array(start, dtype=float))
        x = np.array(states, dtype=float)
        if start is not None:
            x[0] = start                                     # a car that starts there, then follows the plan
        return Realisation(x, inputs)

    def stats(self):
        return {k: 0.0 for k in ("saturation_share", "control_step_ms_p50", "control_step_ms_p99",
                                 "riccati_ms_median", "riccati_ms_max")}


def test_a_car_that_spins_in_closed_loop_ends_the_drive_spin(planner):
    """Closed loop: once the true car's |beta| exceeds 90 deg the drive
    stops with status ``spin`` in the cycle where it happened, not later
    as ``off_road``."""
    from planner.drive import SPIN_BETA_RAD, is_closed_loop

    ex = _SpinningPlant(2.0)
    assert is_closed_loop(ex) and SPIN_BETA_RAD == pytest.approx(np.pi / 2)
    res = drive(planner, start_state(planner.road, 12.0), executor=ex)
    assert res.status == "spin" and not res.completed
    assert 2.0 <= res.trajectory.t_s[-1] <= 2.0 + planner.config.timing.replan_period_s + 1e-9


class _OffsetPrediction(_SpinningPlant):
    """A closed-loop executor whose car follows the plan exactly and whose
    prediction is the committed reference's state at the switch, except
    between ``t_from`` and ``t_to`` [s] (the switch's time), where it puts
    the car 40 m to the side of the road, where no plan can start."""

    def __init__(self, t_from, t_to):
        super().__init__(math.inf)
        self.t_from, self.t_to, self.t_last, self.ref = t_from, t_to, 0.0, None

    def execute(self, t_s, states, inputs):
        self.t_last = float(t_s[-1])
        return super().execute(t_s, states, inputs)

    def commit(self, t_s, states, inputs):
        super().commit(t_s, states, inputs)
        self.ref = (np.asarray(t_s), np.asarray(states))

    def predict(self, inputs):
        t_ref, x_ref = self.ref
        t_switch = self.t_last + len(inputs) * 0.02
        x = np.array(x_ref[int(np.argmin(np.abs(t_ref - t_switch)))], dtype=float)
        if self.t_from <= t_switch <= self.t_to:
            x[1] += 40.0                                     # StateIndex.Y: beside the road
        return x

    def predict_stretch(self, n_ahead, n):
        """The car back on its reference only after the stretch: its first
        state is the prediction (40 m beside the road in the window)."""
        t_ref, x_ref = self.ref
        i = int(np.argmin(np.abs(t_ref - (self.t_last + n_ahead * 0.02))))
        x = np.array(x_ref[i:i + n + 1], dtype=float)
        x[0] = self.predict(np.zeros((n_ahead, 2)))
        return x, np.zeros((len(x), 2))


@pytest.mark.parametrize("fallback,realised_from", [(True, "reference"), (True, "measured"),
                                                     (False, "measured")])
def test_no_plan_from_the_measured_state_plans_from_the_reference(planner, fallback, realised_from):
    """Closed loop: where the predicted state has no plan (here: beside the
    road, for the four switches at 1.6-4.0 s), ``closed_loop.reference_fallback``
    plans from the committed reference's state at the switch instead, and
    none of those cycles fails (``reference_plans``). Realised from the
    plan's own start (``fallback_realised_from: reference``), each of them
    is committed and the lap finishes on the road. Realised from the
    predicted car (``measured``, the car 40 m beside the road), each
    realisation starts exactly there, off the road, so none is committed
    (``unrealised_plans``) and the committed plan runs on. Without the
    fallback those cycles fail and the committed plan runs on (the
    recovery root, on by default, refuses each: the controller's stretch
    back starts beside the road)."""
    road = planner.road
    cfg = planner.config.replace(closed_loop={"reference_fallback": fallback,
                                              "fallback_realised_from": realised_from})
    p = Planner(planner.manifold, road, planner.vehicle, planner.surface, cfg)
    ex = _OffsetPrediction(1.5, 4.0)
    res = drive(p, start_state(road, 12.0), executor=ex)
    assert res.completed and res.on_road
    if not fallback:
        assert res.failed_plans == 4 and res.reference_plans == 0 and res.recovered_plans == 0
        assert all(x is None for x in ex.starts)
        return
    assert res.failed_plans == 0 and res.reference_plans == 4
    given = [x for x in ex.starts if x is not None]
    if realised_from == "reference":
        assert not given and res.unrealised_plans == 0
    else:
        assert len(given) == 4 and res.unrealised_plans == 4
        for x in given:                                      # the predicted car, 40 m beside its reference
            s_m, d_m = road.to_frenet(x[0], x[1])
            assert not bool(np.all(road.on_road(s_m, d_m)))


@pytest.mark.parametrize("realtime", [True, False])
def test_the_reference_fallback_search_keeps_the_cycles_deadline(planner, realtime):
    """A cycle whose measured car (here 40 m beside the road) has no plan
    searches again from the reference (``closed_loop.reference_fallback``)
    within the cycle's own deadline: the second search is given the first
    search's start plus ``timing.search_deadline_s`` (0.55 s), not a
    deadline of its own, so that the cycle keeps within T_rep. Before the
    start (``realtime`` False) neither search has a deadline."""
    import time

    from planner.drive import DriveCounters, _make_plan

    road = planner.road
    timed = Planner(planner.manifold, road, planner.vehicle, planner.surface,
                    planner.config.replace(timing={"search_deadline_s": 0.55}))

    class Recording:
        def __init__(self):
            self.road, self.config, self.vehicle, self.calls = road, timed.config, timed.vehicle, []

        def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False, realtime=True, **deadline):
            self.calls.append((time.perf_counter(), deadline))
            return timed.plan(state, t0_s, s_ref_m, keep_tree, realtime, **deadline)

    st = start_state(road, 12.0)
    beside = dataclasses.replace(st, y_m=st.y_m + 40.0)
    rec, counters = Recording(), DriveCounters()
    p = _make_plan(rec, counters, beside, 0.0, 0.0, 1, False, False, fallback=st, realtime=realtime)
    assert p.feasible and counters.reference == 1 and counters.failed == 0
    (t_first, first), (_, second) = rec.calls
    assert first == {}
    if realtime:
        assert set(second) == {"deadline_s"}
        assert t_first - 0.01 <= second["deadline_s"] - 0.55 <= t_first
    else:
        assert second == {}


class _RecoveringFollower(_OffsetPrediction):
    """A closed-loop executor whose car follows the plan exactly, and whose
    recovery stretch (:meth:`predict_stretch`) is the committed
    reference's own samples from the switch on (the car is on it)."""

    def __init__(self):
        super().__init__(math.inf, math.inf)

    def commit(self, t_s, states, inputs):
        super().commit(t_s, states, inputs)
        self.ref_inputs = np.asarray(inputs)

    def predict_stretch(self, n_ahead, n):
        t_ref, x_ref = self.ref
        i = int(np.argmin(np.abs(t_ref - (self.t_last + n_ahead * 0.02))))
        assert i + n < len(t_ref)
        return x_ref[i:i + n + 1].copy(), self.ref_inputs[i:i + n + 1].copy()


class _RefusingPlanner(_Wrapped):
    """A planner whose calls numbered in ``cycles`` find no plan: they search
    from the root moved 40 m beside the road instead."""

    def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False, realtime=True, **deadline):
        k, self.calls = self.calls, self.calls + 1
        if k in self.cycles:
            state = dataclasses.replace(state, y_m=state.y_m + 40.0)
        return self.inner.plan(state, t0_s, s_ref_m, keep_tree, realtime, **deadline)


@pytest.mark.parametrize("recovery", [False, True])
def test_no_plan_from_the_measured_state_plans_after_the_controllers_stretch_back(planner, recovery):
    """Closed loop, ``closed_loop.recovery_root``: a cycle with no plan from
    the predicted car (calls 2 and 4 of the planner fail) commits the
    controller's stretch back onto the committed reference, one
    primitive's time, then a plan searched from the stretch's end (the
    next call, which succeeds): no failed cycle, ``recovered_plans`` 2,
    and the lap finishes on the road. The committed plan's first segment
    is the stretch (family ``TRACKED``, start key unknown), the times stay
    evenly spaced, and the searched plan starts where the stretch ends.
    Without the option the two cycles fail and the committed plan runs on."""
    from planner.primitives import Family

    cfg = planner.config.replace(closed_loop={"recovery_root": recovery})
    p = _RefusingPlanner(Planner(planner.manifold, planner.road, planner.vehicle, planner.surface, cfg), {2, 4})
    res = drive(p, start_state(planner.road, 12.0), executor=_RecoveringFollower(), keep_plans=True)
    assert res.completed and res.on_road
    if not recovery:
        assert res.failed_plans == 2 and res.recovered_plans == 0 and "tracked" not in res.family_share
        return
    assert res.failed_plans == 0 and res.recovered_plans == 2
    assert res.family_share["tracked"] > 0.0
    M = cfg.timing.steps_per_primitive
    joined = [q for q in res.plans if q.feasible and q.families[0] == Family.TRACKED]
    assert len(joined) == 2
    for q in joined:
        assert np.allclose(np.diff(q.t_s), cfg.timing.integration_step_s, rtol=0.0, atol=1e-9)
        assert len(q.t_s) == q.depth * M + 1 and np.all(q.families[1:] != Family.TRACKED)
        assert np.all(np.isnan(q.node_keys[0])) and np.all(np.isfinite(q.node_keys[1:]))
        assert np.array_equal(q.node_states[1], q.states[M])


def test_a_recovery_stretch_that_leaves_the_road_or_spins_gives_no_root(planner):
    """:func:`planner.drive._recovery_stretch`: the committed reference's own
    samples are a stretch (on the road, within the side-slip bound); moved
    40 m beside the road from its 20th sample on, or with beta 1.4 rad there
    (past ``beta_max_rad``, 1.3), the stretch is refused (None: the cycle fails)."""
    from planner.drive import _Reference, _recovery_stretch

    plan = planner.plan(start_state(planner.road, 12.0))
    ref = _Reference.of(plan)

    class Fake:
        def __init__(self, dy=0.0, beta=None):
            self.dy, self.beta = dy, beta

        def predict_stretch(self, n_ahead, n):
            x = plan.states[n_ahead:n_ahead + n + 1].copy()
            x[20:, 1] += self.dy
            if self.beta is not None:
                x[20:, 4] = self.beta                        # StateIndex.BETA
            return x, plan.inputs[n_ahead:n_ahead + n + 1].copy()

    args = (ref, 10, 10, 40, planner.road, planner.vehicle, 1.3)
    ok = _recovery_stretch(Fake(), *args)
    assert ok is not None and len(ok.t_s) == 41 and np.array_equal(ok.states, plan.states[10:51])
    assert np.allclose(ok.t_s, plan.t_s[10:51], rtol=0.0, atol=1e-9)
    assert np.allclose(ok.s_m, plan.s_m[10:51], rtol=0.0, atol=1e-6)
    assert _recovery_stretch(Fake(dy=40.0), *args) is None
    assert _recovery_stretch(Fake(beta=1.4), *args) is None


class _PickyRealisation(_OffsetPrediction):
    """A closed-loop executor whose car follows the plan exactly (predicted
    as the committed reference's state at the switch), and whose
    realisation (taking ``delay_s`` [s]) puts the first plan of each cycle
    whose root lies in [``t_from``, ``t_to``] [s] beyond the side-slip bound
    at the middle of its fifth primitive; any other plan passes."""

    def __init__(self, t_from, t_to, delay_s):
        super().__init__(math.inf, math.inf)
        self.fault_from, self.fault_to, self.delay_s, self.roots, self.faulted = t_from, t_to, delay_s, set(), 0

    def realise(self, t_s, states, inputs, nominal_ok=None, start=None):
        import time

        from planner.tracking import Realisation

        time.sleep(self.delay_s)
        t0 = round(float(t_s[0]), 6)
        x = np.array(states, dtype=float)
        if self.fault_from <= t0 <= self.fault_to and t0 not in self.roots:
            self.roots.add(t0)
            x[4 * 40 + 20, 4] = 1.5                          # StateIndex.BETA, past closed_loop.beta_max_rad
            self.faulted += 1
        return Realisation(x, inputs)


@pytest.mark.parametrize("alternatives", [0, 2])
def test_a_plan_that_fails_its_realisation_gives_way_to_an_alternative(planner, alternatives):
    """Closed loop: a plan whose realisation fails is not committed; with
    ``closed_loop.alternatives`` the cycle resumes its search and commits
    the next plan, whose realisation passes (``alternative_plans``). A
    cycle's planning time includes its realisations."""
    road = planner.road
    cfg = planner.config.replace(closed_loop={"alternatives": alternatives, "alternatives_time_max_s": 5.0})
    p = Planner(planner.manifold, road, planner.vehicle, planner.surface, cfg)
    ex = _PickyRealisation(1.5, 4.0, 0.03)
    res = drive(p, start_state(road, 12.0), executor=ex)
    assert res.completed and res.on_road and ex.faulted == 4
    if alternatives:
        assert res.alternative_plans == 4 and res.unrealised_plans == 0
    else:
        assert res.alternative_plans == 0 and res.unrealised_plans == 4
    assert np.all(res.plan_time_ms[1:] >= 30.0)                 # every replanning cycle realised a plan


class _StressedCarSpins(_OffsetPrediction):
    """A closed-loop executor whose car follows the plan exactly, and whose
    realisation of every plan with its root in [``t_from``, ``t_to``] [s]
    passes on the nominal car but spins a stressed car (|beta| 1.5 rad)."""

    def __init__(self, t_from, t_to):
        super().__init__(math.inf, math.inf)
        self.fault_from, self.fault_to = t_from, t_to

    def realise(self, t_s, states, inputs, nominal_ok=None, start=None):
        from planner.tracking import Realisation

        stressed = np.array(states, dtype=float)
        if self.fault_from <= float(t_s[0]) <= self.fault_to:
            stressed[len(stressed) // 2:, 4] = 1.5               # StateIndex.BETA
        return Realisation(np.array(states, dtype=float), inputs, (stressed,))


def test_a_plan_only_a_stressed_car_cannot_follow_is_committed_when_the_committed_one_runs_out(planner):
    """Closed loop: while every new plan fails its realisation on a stressed
    car only (roots at 1.6-6.4 s), the committed plan (the first, to 6.4 s)
    runs on; the cycle whose switch at 5.6 s it would not outlast by a
    cycle commits the new plan instead of letting the drive run out of
    reference (``stress_waived_plans``), and the lap finishes on the road.
    The other six cycles keep the committed plan."""
    road = planner.road
    res = drive(planner, start_state(road, 12.0), executor=_StressedCarSpins(1.0, 6.5))
    assert res.completed and res.on_road and res.failed_plans == 0
    assert res.stress_waived_plans == 1 and res.unrealised_plans == 6


class _NominalCarFaultsLate(_OffsetPrediction):
    """A closed-loop executor whose car follows the plan exactly, and whose
    realisation of every plan with its root in [``t_from``, ``t_to``] [s]
    puts the nominal car beyond the side-slip bound in the middle of the
    plan's fifth primitive (3.6 s after its root)."""

    def __init__(self, t_from, t_to):
        super().__init__(math.inf, math.inf)
        self.fault_from, self.fault_to = t_from, t_to

    def realise(self, t_s, states, inputs, nominal_ok=None, start=None):
        from planner.tracking import Realisation

        x = np.array(states, dtype=float)
        if self.fault_from <= float(t_s[0]) <= self.fault_to and len(x) > 4 * 40 + 20:
            x[4 * 40 + 20, 4] = 1.5                          # StateIndex.BETA, past closed_loop.beta_max_rad
        return Realisation(x, inputs)


@pytest.mark.parametrize("commit_prefix, extend", [(True, True), (False, True), (False, False)])
def test_the_fault_free_prefix_of_a_plan_is_committed_when_the_committed_one_runs_out(planner, commit_prefix,
                                                                                      extend):
    """Closed loop: every plan with its root at 1.0-6.5 s fails its
    realisation on the nominal car in its fifth primitive, so the first
    plan (to 6.4 s) runs on. With ``closed_loop.commit_prefix``, the cycle
    whose switch it would not outlast by a cycle commits the new plan's
    first four primitives, the fault-free part, which lasts longer
    (``prefix_plans``; the sample of the fault is never committed), and the
    lap finishes on the road. Without it, ``terminal.failsafe_extend``
    appends the recovery from the first plan's end instead (its
    realisation, from 6.4 s, is fine), the car drives into it, the cycles
    from 6.5 s on plan again and the lap finishes; without either the first
    plan runs out and the drive ends ``no_plan``."""
    road = planner.road
    cfg = planner.config.replace(closed_loop={"commit_prefix": commit_prefix}, terminal={"failsafe_extend": extend})
    p = Planner(planner.manifold, road, planner.vehicle, planner.surface, cfg)
    res = drive(p, start_state(road, 12.0), executor=_NominalCarFaultsLate(1.0, 6.5))
    assert res.failed_plans == 0 and res.stress_waived_plans == 0
    if commit_prefix:
        assert res.completed and res.on_road and res.prefix_plans >= 1 and res.extended_plans == 0
        assert np.max(np.abs(res.trajectory.beta_rad)) < 1.3
    elif extend:
        assert res.completed and res.on_road and res.prefix_plans == 0 and res.extended_plans >= 1
    else:
        assert res.status == "no_plan" and res.prefix_plans == 0 and res.extended_plans == 0
