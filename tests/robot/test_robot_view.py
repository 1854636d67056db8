"""The robot seen from above (cosim/robot/view.py): the outline geometry is the gait's own arc, the
trajectory figure and the GIF are written as documented, and files that are not a robot's results
are refused with one message.

The robot: a stroke prescribed in closed form (tests/gait_models.py, with a constant bending so the
body turns) driving a switched-friction planar gait, among lamps, a heat source and a water region
switching on and off, run through ``cosim run`` (so the trajectory figure of the run is tested too).
The bundled ``crawler`` scene is run for 0.2 s as well, for the connections of a real robot
(actuator.length, body.bending) and the kirigami body's width. (At the time of writing its crawl
stops at t = 0.33 s, the friction being reworked, so the long tests use the prescribed stroke.)
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr
from PIL import Image

import cosim
from cosim import cli
from cosim.core import registry
from cosim.core.errors import CosimError
from cosim.io.results import read_dataset
from cosim.robot.view import (GIF_DPI, GIF_SIZE, MAX_FRAMES, OUTLINE_POINTS, ViewError, _view, animate,
                              centreline, frame_times, outline, outline_indices, robot_track, trajectory_figure)
from cosim.io.scene import bundled, load
from gait_models import PrescribedStroke

# all but two of these tests read the results of two `cosim run` calls, a module fixture of 5-15 s
pytestmark = pytest.mark.slow

BENDING = 0.3            # rad, constant over the stroke: the arc turns
LAMP_ON, LAMP_OFF = (1.0, 0.0), (3.0, 2.0)
SCENE = f'''
[meta]
name = "turning"
[solver]
rtol = 1e-8
[experiment]
duration = "4 s"
output_interval = "20 ms"
[components.stroke]
type = "prescribed_stroke"
params = {{ min_bending = {BENDING}, max_bending = {BENDING} }}
[components.gait]
type = "planar_gait"
params = {{ friction = "switched", forward_friction = 0.1 }}
[components.world]
type = "stimuli"
[components.world.params]
lamp_power = [600, 600]
lamp_x = [0.3, -0.1]
lamp_y = [0.2, 0.3]
lamp_on = {list(LAMP_ON)}
lamp_off = {list(LAMP_OFF)}
heat_temperature = [330]
heat_x = [0.1]
heat_y = [0.25]
heat_radius = [0.03]
water_x = [0.3]
water_y = [0.0]
water_radius = [0.05]
water_on = [2.5]
''' + "".join(f'''
[[connections]]
from = "{a}"
to = "{b}"
''' for a, b in [*((f"stroke.{n}", f"gait.{n}") for n in ("length", "length_rate", "bending", "bending_rate")),
                 *((f"gait.{n}", f"world.{n}") for n in ("x", "y", "heading"))])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The turning robot and the oscillator scene (no gait), both through ``cosim run``."""
    d = tmp_path_factory.mktemp("robot_view")
    (d / "turning.toml").write_text(SCENE)
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(registry.COMPONENTS, "prescribed_stroke", PrescribedStroke)
        assert cli.main(["run", str(d / "turning.toml"), "-o", str(d / "turning.nc")]) == 0
    assert cli.main(["run", "oscillator", "--set", 'experiment.duration="0.2 s"', "-o", str(d / "valve.nc")]) == 0
    return d


@pytest.fixture(scope="module")
def ds(runs):
    return read_dataset(runs / "turning.nc")


@pytest.fixture(scope="module")
def track(ds):
    return robot_track(ds)


# -- geometry ---------------------------------------------------------------------------------------

def test_outline_centreline_ends_are_the_recorded_rear_and_front(track):
    assert track.gait == "gait" and track.length_from == "stroke.length" and track.bending_from == "stroke.bending"
    assert np.allclose(track.bending, BENDING, rtol=0, atol=1e-15)
    assert np.ptp(track.x) > 0.02 and np.ptp(track.heading) > 0.05     # it crawled and turned
    for i in range(0, len(track.time), 7):
        line = centreline(track.x[i], track.y[i], track.heading[i], track.length[i], track.bending[i])
        assert np.allclose(line[0, :2], (track.x[i], track.y[i]), rtol=0, atol=1e-15)
        assert np.allclose(line[-1, :2], (track.front_x[i], track.front_y[i]), rtol=0, atol=1e-12)
        assert np.allclose(line[OUTLINE_POINTS // 2, :2], (track.centre_x[i], track.centre_y[i]), rtol=0, atol=1e-12)
        assert line[OUTLINE_POINTS // 2, 2] == pytest.approx(track.mean_heading[i], abs=1e-12)


def test_outline_is_the_arc_offset_by_half_the_width():
    """Closed form, independent of arc_point: a body of length L turned by alpha is an arc of radius
    R = L / alpha around c = rear + R (-sin psi, cos psi); its edges are the circles R -+ w/2."""
    x, y, psi, L, alpha, w = 0.03, -0.02, 0.7, 0.15, 0.4, 0.04
    R = L / alpha
    c = np.array([x - R * math.sin(psi), y + R * math.cos(psi)])
    line = centreline(x, y, psi, L, alpha)
    assert np.allclose(np.hypot(*(line[:, :2] - c).T), R, rtol=1e-13)
    shape = outline(x, y, psi, L, alpha, w)
    left, right = shape[:OUTLINE_POINTS], shape[OUTLINE_POINTS:][::-1]
    assert np.allclose(np.hypot(*(left - c).T), R - w / 2, rtol=1e-13)     # the left (inner) edge
    assert np.allclose(np.hypot(*(right - c).T), R + w / 2, rtol=1e-13)
    assert np.allclose(np.hypot(*(left - right).T), w, rtol=1e-13)
    # the arc length of the centre line is L (the tangent turns by alpha along it)
    seg = np.hypot(*np.diff(line[:, :2], axis=0).T).sum()
    assert seg == pytest.approx(L, rel=1e-3) and line[-1, 2] - line[0, 2] == pytest.approx(alpha)


# -- what is drawn ----------------------------------------------------------------------------------

def test_scene_connections_and_stimuli_are_read_from_the_file(track):
    assert track.width == pytest.approx(0.04) and "no kirigami_body" in track.width_from
    lamps = [s for s in track.stimuli if s.family == "lamp"]
    assert [(s.x, s.y) for s in lamps] == [(0.3, 0.2), (-0.1, 0.3)]
    assert lamps[0].direction == pytest.approx(math.atan2(-0.2, -0.3))      # aimed at the origin (default)
    assert lamps[0].half_angle == pytest.approx(math.radians(30.0))
    t = track.time
    for s, on, off in zip(lamps, LAMP_ON, LAMP_OFF):
        window = (t >= on) & (t < off)
        away = np.abs(t - on) > 1e-9
        away &= np.abs(t - off) > 1e-9
        assert np.array_equal(s.active[away], window[away])       # the recorded modes switch on schedule
    water = next(s for s in track.stimuli if s.family == "water")
    assert water.radius == 0.05 and not water.active[t < 2.4].any() and water.active[t > 2.6].all()
    heat = next(s for s in track.stimuli if s.family == "heat")
    assert heat.radius == pytest.approx(0.03) and heat.active.all()


def test_outlines_at_the_contracted_pose_of_each_stroke(track):
    idx, caption = outline_indices(track)
    # period 1 s over 4 s: strokes start (length rising through mid-stroke) at 0.25, 1.25, 2.25, 3.25 s;
    # between them the body is shortest at t = 1, 2, 3 s
    assert np.allclose(track.time[idx], [1.0, 2.0, 3.0], atol=1e-9), caption
    assert np.allclose(track.length[idx], track.length.min(), rtol=1e-12)


def test_run_writes_the_trajectory_figure_beside_its_plot(runs, ds, tmp_path):
    png = runs / "turning.trajectory.png"
    assert png.is_file() and (runs / "turning.png").is_file()
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] > 600
    assert not (runs / "valve.trajectory.png").exists()        # no gait: no trajectory figure
    again = trajectory_figure(ds, tmp_path / "sub" / "t.png")
    assert again.is_file() and not list((tmp_path / "sub").glob(".*cosim-tmp"))


def test_gif_has_the_expected_frames_and_size(ds, tmp_path):
    info = animate(ds, tmp_path / "robot.gif", fps=10, speed=2.0)
    assert info.frames == 21                                    # 4 s at 2 s/s, 10 frames/s, both ends
    with Image.open(info.path) as im:
        assert im.format == "GIF" and im.n_frames == 21
        assert im.size == (int(GIF_SIZE[0] * GIF_DPI), int(GIF_SIZE[1] * GIF_DPI)) == info.size
        assert im.info["duration"] == 100
        frames = []
        for k in (5, 15):                                        # t = 1 s: lamps 0 and 1 on; t = 3 s: both off
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=int))
    assert np.abs(frames[0] - frames[1]).sum(axis=2).astype(bool).mean() > 0.005   # the scene changed


def test_animate_command(runs, tmp_path, capsys):
    assert cli.main(["animate", str(runs / "turning.nc"), "-o", str(tmp_path / "c.gif"), "--fps", "5",
                     "--speed", "4"]) == 0
    assert "6 frames of 640 x 480 at 5 fps, 4 simulated s per s" in capsys.readouterr().out   # 1 s of GIF
    with Image.open(tmp_path / "c.gif") as im:
        assert im.n_frames == 6 and im.info["duration"] == 200


def test_far_stimuli_are_left_out_of_the_view_and_named(ds, tmp_path):
    far = ds.assign_attrs(parameters=ds.attrs["parameters"].replace('"lamp_x": [0.3, -0.1]', '"lamp_x": [30.0, -0.1]'))
    track = robot_track(far)
    xlim, ylim, near, out, _ = _view(track, [0, len(track.time) - 1])
    assert [s.label for s in out] == ["lamp 0"] and "lamp 1" in [s.label for s in near]
    assert xlim[1] < 1.0 and xlim[0] < -0.1 < xlim[1]         # the near lamp in view, the far one not
    assert trajectory_figure(far, tmp_path / "far.png").is_file()


def test_long_runs_are_subsampled_to_the_maximum(ds, tmp_path):
    times = frame_times(0.0, 4.0, 50.0, 0.1)
    assert len(times) == MAX_FRAMES and times[0] == 0.0 and times[-1] == 4.0
    assert np.allclose(np.diff(times), 4.0 / (MAX_FRAMES - 1))
    info = animate(ds, tmp_path / "short.gif", fps=5, speed=0.1, max_frames=8)
    with Image.open(info.path) as im:
        assert im.n_frames == 8
    assert info.speed == pytest.approx(4.0 / (7 / 5))          # plays faster than asked, and says so


def test_crawler_connections_and_body_width(tmp_path):
    sc = load(bundled("crawler"), {"experiment": {"duration": "0.2 s", "output_interval": "20 ms"}})
    cosim.run(sc, output=tmp_path / "crawler.nc")
    track = robot_track(read_dataset(tmp_path / "crawler.nc"))
    assert (track.length_from, track.bending_from) == ("actuator.length", "body.bending")
    assert track.width == pytest.approx(4 * 10e-3) and track.width_from.startswith("body:")
    line = centreline(track.x[-1], track.y[-1], track.heading[-1], track.length[-1], track.bending[-1])
    assert np.allclose(line[-1, :2], (track.front_x[-1], track.front_y[-1]), rtol=0, atol=1e-12)


# -- hostile inputs ---------------------------------------------------------------------------------

def _fails(capsys, *argv, says):
    assert cli.main([*map(str, argv)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and says in err, err
    return err


def test_not_a_results_file(runs, tmp_path, capsys):
    (tmp_path / "junk.nc").write_text("not netCDF\n")
    proc = subprocess.run([sys.executable, "-m", "cosim", "animate", str(tmp_path / "junk.nc")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("error: cannot read") and "Traceback" not in proc.stderr
    xr.Dataset({"a": ("time", np.arange(3.0))}, coords={"time": np.arange(3.0)}).to_netcdf(tmp_path / "plain.nc")
    _fails(capsys, "animate", tmp_path / "plain.nc", "-o", tmp_path / "p.gif", says="no scene recorded")
    _fails(capsys, "animate", tmp_path / "missing.nc", says="no such file")
    assert not list(tmp_path.glob("*.gif"))


def test_results_without_a_gait(runs, tmp_path, capsys):
    _fails(capsys, "animate", runs / "valve.nc", "-o", tmp_path / "v.gif", says="has no planar_gait component")
    with pytest.raises(ViewError, match="no planar_gait"):
        trajectory_figure(read_dataset(runs / "valve.nc"), tmp_path / "v.png")
    assert not list(tmp_path.iterdir())


def test_output_onto_the_input_or_a_folder_is_refused(runs, tmp_path, capsys):
    nc = runs / "turning.nc"
    before = nc.read_bytes()
    _fails(capsys, "animate", nc, "-o", nc, says="onto itself")
    assert nc.read_bytes() == before
    (tmp_path / "dir.gif").mkdir()
    _fails(capsys, "animate", nc, "-o", tmp_path / "dir.gif", says="not a regular file")
    _fails(capsys, "animate", nc, "-o", tmp_path / "x.gif", "--fps", "0", says="fps 0")
    _fails(capsys, "animate", nc, "-o", tmp_path / "x.gif", "--speed", "nan", says="speed nan")
    assert not (tmp_path / "x.gif").exists()


def test_unrecorded_shape_and_corrupt_attributes(ds, tmp_path):
    with pytest.raises(ViewError, match="'stroke.length' .*connected to gait.length"):
        robot_track(ds.drop_vars("stroke.length"))
    with pytest.raises(ViewError, match="'gait.front_x'"):
        robot_track(ds.drop_vars("gait.front_x"))
    with pytest.raises(ViewError, match="'scene_merged' attribute is not valid JSON"):
        robot_track(ds.assign_attrs(scene_merged="{not json"))
    with pytest.raises(ViewError, match="no time samples"):
        robot_track(ds.isel(time=slice(0, 0)))
    bad = ds.assign_attrs(parameters=ds.attrs["parameters"].replace('"lamp_x": [0.3, -0.1]', '"lamp_x": [0.3, "far"]'))
    with pytest.raises(ViewError, match=r"world.lamp_x\[1\] = 'far' is not a number"):
        robot_track(bad)
    one = robot_track(ds.isel(time=slice(0, 1)))                # one sample: still a figure
    assert trajectory_figure(ds.isel(time=slice(0, 1)), tmp_path / "one.png").is_file() and len(one.time) == 1


def test_figures_follow_their_suffix_or_are_refused(runs, ds, tmp_path, capsys):
    assert trajectory_figure(ds, tmp_path / "t.svg").read_bytes().startswith(b"<?xml")
    assert trajectory_figure(ds, tmp_path / "t.pdf").read_bytes().startswith(b"%PDF")
    with pytest.raises(CosimError, match=r"'\.jpg'.*\.png, \.svg, \.pdf"):
        trajectory_figure(ds, tmp_path / "t.jpg")
    with pytest.raises(CosimError, match=r"'\.png'.*\.gif"):
        animate(ds, tmp_path / "a.png")
    _fails(capsys, "animate", runs / "turning.nc", "-o", tmp_path / "a.mp4", says="'.mp4' is not a format")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.pdf", "t.svg"]


def test_plot_redraws_the_trajectory_figure(runs, tmp_path, capsys):
    assert cli.main(["plot", str(runs / "turning.nc"), "-o", str(tmp_path / "p.svg"), "--window", "1", "3"]) == 0
    assert (tmp_path / "p.svg").read_bytes().startswith(b"<?xml")
    assert (tmp_path / "p.trajectory.svg").read_bytes().startswith(b"<?xml")
    assert cli.main(["plot", str(runs / "turning.nc"), "-o", str(tmp_path / "q.png"), "--vars", "gait.*"]) == 0
    assert not (tmp_path / "q.trajectory.png").exists()        # variables asked for: only them
    assert cli.main(["plot", str(runs / "valve.nc"), "-o", str(tmp_path / "v.png")]) == 0
    assert not (tmp_path / "v.trajectory.png").exists()        # no gait: no trajectory figure
