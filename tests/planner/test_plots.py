"""Pictures of a drive (planner.plots): the animation."""
import numpy as np
import pytest
from PIL import Image, ImageSequence

from machine_free import machine_free
from planner.drive import drive, start_state
from planner.plots import animate
from planner.road import load_road
from planner.search import Planner


@pytest.fixture(scope="module")
def straight_drive(tmp_path_factory, manifold, vehicle, gravel):
    path = tmp_path_factory.mktemp("plots") / "straight.yaml"
    path.write_text("name: straight\nwidth_m: 10.0\nclosed: false\nsegments:\n  - straight: {length_m: 40.0}\n")
    road = load_road(path)
    planner = Planner(manifold, road, vehicle, gravel, machine_free())
    return road, drive(planner, start_state(road, 12.0), keep_plans=True)


def test_the_animation_has_a_frame_per_sample_up_to_its_cap_and_only_the_car_moves(straight_drive, tmp_path):
    road, res = straight_drive
    n = len(res.trajectory)
    out = tmp_path / "drive.gif"
    animate(res, road, out, max_frames=40)
    gif = Image.open(out)
    frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
    assert len(frames) == min(40, n) and frames[0].shape == (300, 360, 3)      # 6 x 5 in at 60 dpi
    assert gif.info["duration"] == 100 and gif.info.get("loop") == 0            # 10 frames a second, looping
    first, last = frames[0].astype(int), frames[-1].astype(int)
    # the car and its driven path move: the frames differ ...
    assert np.mean(np.any(first != last, axis=-1)) > 1e-3
    # ... but the road, the axes and their ticks are the same in every frame:
    # the lowest dark pixels of the figure are the x tick labels, below the axes
    dark_rows = np.flatnonzero(np.any(frames[0] < 100, axis=(1, 2)))
    labels = slice(dark_rows[-1] - 6, dark_rows[-1] + 1)
    # (each GIF frame has its own palette, so compare where the pixels are dark)
    glyphs = [np.any(f[labels] < 100, axis=-1) for f in frames]
    assert np.any(glyphs[0]) and all(np.array_equal(g, glyphs[0]) for g in glyphs)
