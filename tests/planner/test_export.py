"""planner.export: TUM race trajectory, its side-car and ForzaETH waypoints,
checked against known answers (circles, straights), and ``planner drive
--export`` end to end on a short track."""
from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from planner.export import (EXPORT_FORMATS, STATES_COLUMNS, TUM_HEADER, WAYPOINT_KEYS, add_export_arguments,
                            export_formats, forzaeth_document, forzaeth_waypoints, tum_raceline, wrap_angle,
                            write_exports, write_states_sidecar, write_tum_raceline)
from planner.road import straight_road
from planner.trajectory import Trajectory


def _traj(t, x, y, chi, v, beta, r, d=None, s=None) -> Trajectory:
    """A trajectory whose course (yaw + side slip) is ``chi``."""
    n = len(t)
    full = lambda a: np.broadcast_to(np.asarray(a, dtype=float), (n,)).copy()
    return Trajectory(t_s=t, x_m=x, y_m=y, psi_rad=full(chi) - full(beta), v_mps=full(v), beta_rad=full(beta),
                      yaw_rate_radps=full(r), delta_rad=full(0.05), lam=full(0.02),
                      s_m=full(x if s is None else s), d_m=full(0.0 if d is None else d))


def _circle(radius_m=20.0, v_mps=10.0, beta_rad=0.3, turn=1, chi0=0.0, dt=0.02, angle_rad=4.5):
    """A circle driven at constant speed and side slip, counter-clockwise
    (``turn`` = 1) or clockwise (-1), starting at the origin with course chi0."""
    t = np.arange(0.0, angle_rad * radius_m / v_mps, dt)
    chi = chi0 + turn * v_mps * t / radius_m
    # centre to the left (turn 1) or right (-1) of the start
    cx, cy = -turn * radius_m * math.sin(chi0), turn * radius_m * math.cos(chi0)
    x = cx + turn * radius_m * np.sin(chi)
    y = cy - turn * radius_m * np.cos(chi)
    return _traj(t, x, y, chi, v_mps, beta_rad, turn * v_mps / radius_m), chi


@pytest.mark.parametrize("turn", [1, -1])
def test_circle_at_constant_speed_has_curvature_one_over_r_and_no_acceleration(turn):
    R = 20.0
    traj, chi = _circle(radius_m=R, turn=turn)
    line = tum_raceline(traj)
    assert line.kappa_radpm == pytest.approx(np.full(len(line), turn / R), abs=1e-9)
    assert line.ax_mps2 == pytest.approx(np.zeros(len(line)), abs=1e-9)
    assert line.vx_mps == pytest.approx(np.full(len(line), 10.0))
    # s is R times the angle turned (chords of 0.2 m on R = 20 m: well below 1 mm)
    assert line.s_m == pytest.approx(R * np.abs(chi - chi[0]), abs=1e-3)
    # psi is the course (not the yaw, which lags it by beta = 0.3) and advances as s / R
    assert np.unwrap(line.psi_rad) - line.psi_rad[0] == pytest.approx(turn * line.s_m / R, abs=1e-4)
    assert line.psi_rad == pytest.approx(wrap_angle(chi - math.pi / 2), abs=1e-12)
    assert np.all(np.diff(line.s_m) > 0)


def test_circle_in_both_heading_conventions():
    traj, chi = _circle()
    north, east = tum_raceline(traj, "north"), tum_raceline(traj, heading="east")
    assert east.psi_rad == pytest.approx(wrap_angle(chi), abs=1e-12)
    assert wrap_angle(east.psi_rad - north.psi_rad) == pytest.approx(np.full(len(chi), math.pi / 2), abs=1e-12)
    assert np.unwrap(east.psi_rad) - east.psi_rad[0] == pytest.approx(east.s_m / 20.0, abs=1e-4)
    for line in (north, east):
        assert np.all((line.psi_rad >= -math.pi) & (line.psi_rad < math.pi))
    assert north.kappa_radpm == pytest.approx(east.kappa_radpm)


@pytest.mark.parametrize("chi, north", [(0.0, -math.pi / 2), (math.pi / 2, 0.0), (math.pi, math.pi / 2),
                                        (-math.pi / 2, -math.pi)])
def test_straight_heading_pinned_to_tums_north_convention(chi, north):
    """TUM: psi = atan2(dy, dx) - pi/2 wrapped into [-pi, pi): east is -pi/2,
    north 0, west pi/2, south -pi."""
    t = np.linspace(0.0, 2.0, 101)
    a, v0 = 1.5, 8.0
    dist = v0 * t + 0.5 * a * t ** 2
    traj = _traj(t, dist * math.cos(chi), dist * math.sin(chi), chi, v0 + a * t, 0.0, 0.0)
    line = tum_raceline(traj)
    assert line.psi_rad == pytest.approx(np.full(len(t), north), abs=1e-12)
    assert tum_raceline(traj, "east").psi_rad == pytest.approx(np.full(len(t), wrap_angle(chi)), abs=1e-12)
    assert line.kappa_radpm == pytest.approx(np.zeros(len(t)), abs=1e-12)
    assert line.ax_mps2 == pytest.approx(np.full(len(t), a), abs=1e-9)
    assert line.s_m == pytest.approx(dist, abs=1e-9)


def test_repeated_samples_are_dropped_and_bad_input_raises():
    t = np.array([0.0, 0.1, 0.1, 0.2, 0.3])
    x = np.array([0.0, 1.0, 1.0, 2.0, 3.0])
    line = tum_raceline(_traj(t, x, 0 * x, 0.0, 10.0, 0.0, 0.0))
    assert list(line.s_m) == [0.0, 1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match="heading"):
        tum_raceline(_traj(t, x, 0 * x, 0.0, 10.0, 0.0, 0.0), heading="south")
    with pytest.raises(ValueError, match="speed"):
        tum_raceline(_traj(t, x, 0 * x, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="two"):
        tum_raceline(_traj(t[:1], x[:1], 0 * x[:1], 0.0, 10.0, 0.0, 0.0))


def test_tum_file_has_tums_layout_and_reads_back_with_loadtxt(tmp_path):
    traj, _ = _circle(turn=-1)
    line = tum_raceline(traj)
    path = write_tum_raceline(tmp_path / "raceline_tum.csv", line, "a test circle")
    lines = path.read_text().splitlines()
    assert TUM_HEADER == "s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2"
    # as TUM's export_traj_race: two '# ' comments, then numpy's header line (with '# ')
    assert lines[0].startswith("# a test circle") and lines[1].startswith("# ") and "north" in lines[1]
    assert lines[2] == "# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2"
    assert not lines[3].startswith("#") and len(lines[3].split("; ")) == 7
    assert len(lines) == 3 + len(line)
    back = np.loadtxt(path, delimiter=";")
    assert back.shape == (len(line), 7)
    assert back == pytest.approx(line.tum_array(), abs=5.1e-8)          # '%.7f'
    assert np.loadtxt(path, delimiter=";", skiprows=3) == pytest.approx(back)
    east = write_tum_raceline(tmp_path / "east.csv", tum_raceline(traj, "east"))
    assert "east" in east.read_text().splitlines()[1]


def test_states_sidecar_is_on_the_same_s(tmp_path):
    traj, _ = _circle()
    line = tum_raceline(traj)
    path = write_states_sidecar(tmp_path / "raceline_states.csv", line)
    head = path.read_text().splitlines()[0]
    assert head == ",".join(STATES_COLUMNS) == "s_m,t_s,beta_rad,yaw_rate_radps,delta_rad,lambda"
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data[:, 0] == pytest.approx(line.s_m, abs=1e-6)
    assert data[:, 1] == pytest.approx(traj.t_s)
    assert data[:, 2] == pytest.approx(np.full(len(line), 0.3))
    assert data[:, 3] == pytest.approx(traj.yaw_rate_radps)
    assert data[:, 4] == pytest.approx(traj.delta_rad) and data[:, 5] == pytest.approx(traj.lam)


@pytest.mark.parametrize("d, left, right", [(0.0, 3.0, 3.0), (1.0, 2.0, 4.0), (-0.5, 3.5, 2.5)])
def test_forzaeth_waypoints_on_a_straight(d, left, right):
    road = straight_road(100.0, 6.0)
    t = np.linspace(0.0, 5.0, 51)
    x = 10.0 * t + 5.0
    wp = forzaeth_waypoints(_traj(t, x, np.full_like(t, d), 0.0, 10.0, 0.0, 0.0, d=d, s=x), road)
    assert len(wp) == len(t)
    assert all(tuple(w) == WAYPOINT_KEYS for w in wp)
    assert [w["id"] for w in wp] == list(range(len(t)))
    assert all(w["d_left"] == pytest.approx(left) and w["d_right"] == pytest.approx(right) for w in wp)
    assert all(w["d_left"] + w["d_right"] == pytest.approx(6.0) for w in wp)
    assert all(w["d_m"] == 0.0 and w["psi_rad"] == pytest.approx(0.0) and w["kappa_radpm"] == 0.0 for w in wp)
    assert [w["s_m"] for w in wp] == pytest.approx(x - 5.0)
    assert wp[3]["x_m"] == pytest.approx(x[3]) and wp[3]["vx_mps"] == pytest.approx(10.0)


def test_forzaeth_document_has_the_global_waypoints_layout(tmp_path):
    road = straight_road(50.0, 4.0)
    t = np.linspace(0.0, 4.0, 41)
    traj = _traj(t, 10.0 * t, 0 * t, 0.0, 10.0, 0.0, 0.0)
    paths = write_exports(tmp_path, traj, road, ["forzaeth"])
    assert [p.name for p in paths] == ["raceline_forzaeth.json"]
    doc = json.loads(paths[0].read_text())
    assert doc == json.loads(json.dumps(forzaeth_document(traj, road)))
    assert list(doc) == ["map_info_str", "est_lap_time", "centerline_markers", "centerline_waypoints",
                         "global_traj_markers_iqp", "global_traj_wpnts_iqp", "global_traj_markers_sp",
                         "global_traj_wpnts_sp", "trackbounds_markers"]
    assert doc["est_lap_time"] == {"data": pytest.approx(4.0)}
    for key in ("global_traj_wpnts_iqp", "global_traj_wpnts_sp", "centerline_waypoints"):
        assert doc[key]["header"] == {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": ""}
        assert all(tuple(w) == WAYPOINT_KEYS for w in doc[key]["wpnts"])
    assert len(doc["global_traj_wpnts_iqp"]["wpnts"]) == len(t)
    centre = doc["centerline_waypoints"]["wpnts"]
    assert centre[-1]["s_m"] == pytest.approx(50.0) and centre[0]["d_left"] + centre[0]["d_right"] == 4.0


def test_write_exports_tum_writes_the_raceline_and_the_sidecar(tmp_path):
    traj, _ = _circle()
    paths = write_exports(tmp_path, traj, None, ("tum",), heading="east", description="circle", suffix="_x")
    assert [p.name for p in paths] == ["raceline_tum_x.csv", "raceline_states_x.csv"]
    with pytest.raises(ValueError, match="unknown export format 'gpx'"):
        write_exports(tmp_path, traj, None, ["gpx"])


def test_export_options_parse_lists_and_reject_unknown_values(capsys):
    ap = argparse.ArgumentParser(prog="x")
    add_export_arguments(ap)
    assert export_formats(ap.parse_args([]).export) == ()
    args = ap.parse_args(["--export", "forzaeth", "--export", "tum,forzaeth"])
    assert export_formats(args.export) == ("forzaeth", "tum") and args.tum_heading == "north"
    assert ap.parse_args(["--tum-heading", "east"]).tum_heading == "east"
    for bad in (["--export", "bogus"], ["--export", "tum,bogus"], ["--tum-heading", "up"]):
        with pytest.raises(SystemExit) as exc:
            ap.parse_args(bad)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "invalid choice" in err and ("'tum', 'forzaeth'" in err or "'north', 'east'" in err)
    assert EXPORT_FORMATS == ("tum", "forzaeth")


_SHORT_TRACK = """name: short_bend
description: straight 10 m, left arc R = 20 m over 45 deg, straight 10 m
width_m: 10.0
closed: false
segments:
  - straight: {length_m: 10.0}
  - arc: {radius_m: 20.0, angle_deg: 45.0, direction: left}
  - straight: {length_m: 10.0}
"""


def test_drive_cli_exports_tum_and_forzaeth(tmp_path, monkeypatch):
    """``planner drive --export tum,forzaeth`` on a short bend (a few
    seconds; the pictures are skipped, they do not change the files)."""
    import planner.plots
    from planner.__main__ import main
    from planner.road import load_road

    monkeypatch.setattr(planner.plots, "save_all", lambda *a, **k: [])
    track = tmp_path / "short_bend.yaml"
    track.write_text(_SHORT_TRACK)
    out = tmp_path / "drive"
    assert main(["drive", "--track", str(track), "--out", str(out), "--export", "tum,forzaeth"]) == 0
    traj = Trajectory.from_csv(out / "trajectory.csv")
    text = (out / "raceline_tum.csv").read_text().splitlines()
    assert text[0].startswith("# sbmp planner drive: short_bend") and "north" in text[1]
    assert text[2] == "# " + TUM_HEADER
    data = np.loadtxt(out / "raceline_tum.csv", delimiter=";")
    expected = tum_raceline(traj).tum_array()
    # from the CSV's 9 digits: the values to the file's 7 decimals, the differenced kappa and ax nearly
    assert data[:, [0, 1, 2, 3, 5]] == pytest.approx(expected[:, [0, 1, 2, 3, 5]], abs=2e-7)
    assert data[:, [4, 6]] == pytest.approx(expected[:, [4, 6]], abs=1e-4)
    assert np.all(np.diff(data[:, 0]) > 0) and 30.0 < data[-1, 0] < 40.0
    # kappa is the rate of psi along s: its integral follows the heading column (within 3 mrad)
    s, psi, kappa = data[:, 0], np.unwrap(data[:, 3]), data[:, 4]
    turned = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))])
    assert turned == pytest.approx(psi - psi[0], abs=3e-3)
    assert 0.4 < psi[-1] - psi[0] < 1.0                 # a left bend of 45 deg (0.785 rad) on the road
    states = np.loadtxt(out / "raceline_states.csv", delimiter=",", skiprows=1)
    assert states[:, 0] == pytest.approx(data[:, 0], abs=1e-6)
    doc = json.loads((out / "raceline_forzaeth.json").read_text())
    wp = doc["global_traj_wpnts_iqp"]["wpnts"]
    assert len(wp) == len(data) and all(tuple(w) == WAYPOINT_KEYS for w in wp)
    road = load_road(str(track))
    assert all(w["d_left"] + w["d_right"] == pytest.approx(10.0) for w in wp)
    assert all(0.0 < w["d_left"] < 10.0 for w in wp) and road.length_m == pytest.approx(20 + 5 * math.pi)


def test_drive_cli_bad_export_exits_2_without_files(tmp_path):
    from planner.__main__ import main

    out = tmp_path / "out"
    for bad in (["--export", "bogus"], ["--export", "tum,gpx"], ["--tum-heading", "west"]):
        with pytest.raises(SystemExit) as exc:
            main(["drive", "--track", "uturn", "--out", str(out), *bad])
        assert exc.value.code == 2
    assert not out.exists()
