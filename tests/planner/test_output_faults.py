"""A drive whose output folder cannot be written: exit 2 with one
``error:`` line naming the folder, and the results already there intact;
and a ``no_plan`` drive says why."""
from __future__ import annotations

import dataclasses

import pytest

from planner.__main__ import main
from planner.drive import drive, start_state
from planner.road import straight_road
from planner.search import Planner
from readonly import full_disk, read_only
from machine_free import machine_free

TRACK = "name: short\nwidth_m: 10.0\nclosed: false\nsegments:\n  - straight: {length_m: 25.0}\n"


@pytest.mark.parametrize("fault, cause", [(read_only, "Permission denied"), (full_disk, "No space left on device")],
                         ids=["read_only", "full_disk"])
def test_unwritable_output_folder(tmp_path, monkeypatch, capsys, manifold, fault, cause):
    """A read-only folder, or one on a full disk: exit 2 with one error line
    naming the folder and the cause, no temporary file left, the earlier
    summary intact."""
    track = tmp_path / "short.yaml"
    track.write_text(TRACK)
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"status": "finished", "earlier": true}\n')
    with fault(out, monkeypatch):
        code = main(["drive", "--track", str(track), "--out", str(out)])
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert code == 2 and len(err) == 1 and err[0].startswith("planner: error: ")
    assert str(out) in err[0] and cause in err[0]
    assert (out / "summary.json").read_text() == '{"status": "finished", "earlier": true}\n'
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]


class FailsAfterFirst:
    """A planner that finds no plan after its first one."""

    def __init__(self, inner):
        self.inner, self.calls = inner, 0
        self.road, self.config, self.vehicle = inner.road, inner.config, inner.vehicle

    def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False, realtime=True):
        self.calls += 1
        p = self.inner.plan(state, t0_s, s_ref_m, keep_tree, realtime)
        return p if self.calls == 1 else dataclasses.replace(p, t_s=p.t_s[:1], states=p.states[:1],
                                                              inputs=p.inputs[:1], s_m=p.s_m[:1], d_m=p.d_m[:1],
                                                              node_states=p.node_states[:1], families=p.families[:0])


def test_blocked_drive_says_where(manifold, vehicle, gravel):
    """Every cycle after the first finds no plan: the car drives the first
    plan to its end and the drive stops there, saying where."""
    road = straight_road(150.0, 10.0)
    inner = Planner(manifold, road, vehicle, gravel, machine_free())
    first = inner.plan(start_state(road, 12.0))
    res = drive(FailsAfterFirst(inner), start_state(road, 12.0))
    assert res.status == "no_plan" and res.failed_plans >= 1
    assert res.reason == f"blocked at s = {first.s_m[-1]:.1f} m"
    assert res.trajectory.t_s[-1] == first.t_s[-1]


def test_esm_build_into_a_read_only_folder(tmp_path, monkeypatch, capsys):
    """The error frame of every command line: an OSError naming a file is
    exit 2 and one error line (esm.build has no handler of its own)."""
    from esm.build.__main__ import main as build_main

    out = tmp_path / "esm"
    out.mkdir()
    (out / "old.npz").write_bytes(b"earlier")
    with read_only(out, monkeypatch):
        code = build_main(["--out", str(out / "m.npz"), "--no-plots", "--quiet"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert code == 2 and len(err) == 1 and err[0].startswith("esm.build: error: ")
    assert str(out / "m.npz") in err[0] and "Permission denied" in err[0]
    assert sorted(p.name for p in out.iterdir()) == ["old.npz"] and (out / "old.npz").read_bytes() == b"earlier"
