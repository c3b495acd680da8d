"""The receding-horizon loop, the config loader and the CLI's error path."""
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from esm.common.errors import ConfigError
from esm.manifold import load_or_build
from esm.params import load_surface, load_vehicle
from planner.config import DEFAULT_CONFIG_PATH, load_planner_config
from planner.drive import drive, start_state
from planner.road import load_road
from planner.search import PlanStats, Planner


@pytest.fixture(scope="module")
def planner():
    veh, sur = load_vehicle(), load_surface()
    return Planner(load_or_build(veh, sur), load_road("uturn"), veh, sur, load_planner_config())


class FlakyPlanner:
    """Wraps a planner; returns no plan on the given cycles (0-based)."""

    def __init__(self, inner, fail_cycles):
        self.inner, self.fail, self.calls = inner, set(fail_cycles), 0
        self.road, self.config, self.vehicle = inner.road, inner.config, inner.vehicle

    def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False):
        k, self.calls = self.calls, self.calls + 1
        p = self.inner.plan(state, t0_s, s_ref_m, keep_tree)
        if k in self.fail or (self.fail and min(self.fail) < 0 and k >= -min(self.fail)):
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
    t = res.trajectory.t_s
    assert np.allclose(np.diff(t), planner.config.integration_step_s)


def test_drive_stops_cleanly_when_nothing_is_left(planner):
    flaky = FlakyPlanner(planner, {-1})      # every cycle from cycle 1 on fails
    res = drive(flaky, start_state(planner.road, 12.0))
    assert res.status == "no_plan"
    assert not res.completed and res.finish_time_s is None
    # The car drove the whole first plan, then stopped.
    first = planner.plan(start_state(planner.road, 12.0))
    assert res.trajectory.t_s[-1] == pytest.approx(first.t_s[-1])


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
    with pytest.raises(ConfigError, match="horizon_primitivs"):
        load_planner_config(_write(tmp_path, text + "\nhorizon_primitivs: 3\n"))
    missing = "\n".join(line for line in text.splitlines() if not line.startswith("max_expansions"))
    with pytest.raises(ConfigError, match="max_expansions"):
        load_planner_config(_write(tmp_path, missing))
    with pytest.raises(ConfigError, match="esm_r_offsets_radps"):
        load_planner_config(_write(tmp_path, text.replace("esm_r_offsets_radps: [0.0,", "esm_r_offsets_radps: [x,")))


def test_default_config_loads():
    cfg = load_planner_config()
    assert cfg.horizon_primitives == 8 and cfg.primitive_duration_s == pytest.approx(0.8)
    assert cfg.steps_per_primitive == 40


def test_cli_bad_input_exits_2_without_files(tmp_path):
    out = tmp_path / "out"
    bad_cfg = _write(tmp_path, DEFAULT_CONFIG_PATH.read_text().replace("horizon_primitives: 8", "horizon_primitives: -1"))
    for args in (["--track", "no_such_track"], ["--track", "uturn", "--config", str(bad_cfg)]):
        r = subprocess.run([sys.executable, "-m", "planner", "drive", *args, "--out", str(out)],
                           capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
        assert r.returncode == 2
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert not out.exists()
