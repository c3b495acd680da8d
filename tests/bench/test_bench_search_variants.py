"""The lever study of bench/bench_search_variants.py is a set of valid
configs: every variant passes PlannerConfig.overridden (the rules of a
variant file), and the levers change what they say they change. No drive is
run."""
import importlib.util
from pathlib import Path

import pytest

from esm.common.errors import ConfigError
from planner.config import load_planner_config

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_search_variants.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_search_variants", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def base():
    return load_planner_config()


def test_every_lever_is_a_valid_config_that_differs_from_the_default(bench, base):
    levers = bench.STUDIES["levers"]
    assert len(set(levers)) == len(levers)
    for spec in levers:
        cfg = bench.variant(base, spec)
        assert cfg != base, spec


def test_primitive_length_levers_keep_the_horizon_and_the_loop(bench, base):
    for spec in bench.STUDIES["levers"]:
        if "primitive_duration_s" in spec:
            t = bench.variant(base, spec).timing
            assert t.primitive_duration_s != base.timing.primitive_duration_s
            assert t.horizon_s == pytest.approx(base.timing.horizon_s)
            assert (t.replan_period_s, t.planning_time_s) == (base.timing.replan_period_s,
                                                              base.timing.planning_time_s)


def test_study_selection(bench):
    assert bench.variant_specs(None, None) == list(bench.DEFAULT_VARIANTS)
    assert bench.variant_specs("levers", None) == list(bench.STUDIES["levers"])
    assert bench.variant_specs("levers", ["grid.cell_s_m=2.0"])[-1] == "grid.cell_s_m=2.0"
    with pytest.raises(ConfigError, match="unknown --study"):
        bench.variant_specs("nonsense", None)
