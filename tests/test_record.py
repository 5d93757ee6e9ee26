"""What sets leave behind: ``forage record``'s videos, ``forage run``'s trajectory and events."""

from __future__ import annotations

import hashlib
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import imageio.v2 as imageio
import imageio.v3 as iio
import numpy as np
import pandas as pd
import pytest

from swarm_forage.cli import main
from swarm_forage.experiments.observe import observe_set
from swarm_forage.model import rules
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.model import ForagingModel
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.state import EVENT_COLUMNS
from swarm_forage.visualization.record import Panel, Plan, Written, frames, record
from swarm_forage.visualization.scene import Scene, View
from tests.conftest import own_clock

FORAGE = [sys.executable, "-m", "swarm_forage.cli"]
TINY = {"policy": "fifo-list", "runs": 3, "steps_per_run": 150}


def digest(plan: Plan) -> tuple[str, int, tuple]:
    """The hash of every frame of ``plan``'s video, their number and their shape."""
    h, count, shape = hashlib.sha256(), 0, None
    for frame in frames(plan):
        h.update(frame.tobytes())
        count, shape = count + 1, frame.shape
    return h.hexdigest(), count, shape


def test_same_seed_same_frames_on_either_engine() -> None:
    plan = Plan(TINY, seed=4, runs=(1, 3), every=7, view=View("max-q-1", 1))
    first = digest(plan)
    assert digest(plan) == first  # a rerun
    assert digest(replace(plan, engine="mesa")) == first  # the Mesa model draws the same
    assert digest(replace(plan, seed=5))[0] != first[0]
    # frames at the start, every 7 steps, and at each run's end (runs of up to 150 steps)
    assert 2 * (1 + 150 // 7) <= first[1] <= 2 * (2 + 150 // 7)


def test_record_writes_an_mp4_that_reads_back(tmp_path: Path) -> None:
    plan = Plan(TINY, seed=1, runs=(1, 3), every=10, view=View("max-q-0"))
    done = record(plan, tmp_path / "fifo.mp4", fps=24, show_progress=False)
    reader = imageio.get_reader(tmp_path / "fifo.mp4")
    assert reader.count_frames() == done.frames == digest(plan)[1]
    assert reader.get_meta_data()["fps"] == 24
    assert reader.get_data(0).shape == done.shape  # height and width, even for H.264
    assert done.shape[0] % 2 == 0 and done.shape[1] % 2 == 0
    reader.close()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    (tmp_path / "other").touch()  # a video's permissions are any new file's (the umask's)
    mode = (tmp_path / "other").stat().st_mode & 0o777
    assert (tmp_path / "fifo.mp4").stat().st_mode & 0o777 == mode


@pytest.mark.parametrize("move_steps", [1, 2, 5])
def test_a_video_shows_a_frame_every_so_many_time_steps_whatever_a_move_takes(move_steps):
    """``every`` counts time-steps, not rounds of moves: a run of 200 time-steps drawn every 20
    is its first picture and then 10 frames, however many time-steps a move takes."""
    scenario = {"policy": "greedy", "runs": 1, "steps_per_run": 200, "move_steps": move_steps}
    plan = Plan(scenario, seed=1, runs=(1,), every=20, view=View())
    assert digest(plan)[1] == 1 + 200 // 20


def test_a_gif_too_large_to_hold_in_memory_is_refused_before_it_is(tmp_path, monkeypatch):
    """Pillow writes a GIF's frames only at the end, a byte a pixel: once they would pass
    ``GIF_BYTES`` the recording stops with one line naming the frames that fit, and leaves
    no file."""
    from swarm_forage.errors import UsageError
    from swarm_forage.visualization import record as recording

    plan = Plan(TINY, seed=1, runs=(1,), every=15, cell=8)
    _, count, (height, width, _) = digest(plan)
    assert count > 4
    monkeypatch.setattr(recording, "GIF_BYTES", int(3.5 * height * width))  # 3 frames fit
    with pytest.raises(UsageError, match="a GIF of more than 3 frames this size would not fit"):
        record(plan, tmp_path / "big.gif", show_progress=False)
    assert list(tmp_path.iterdir()) == []


def test_record_writes_a_gif_side_by_side(tmp_path: Path) -> None:
    plan = Plan(TINY, seed=1, runs=(1, 3), layout="side-by-side", every=15, cell=8)
    done = record(plan, tmp_path / "runs.gif", show_progress=False)
    video = iio.imread(tmp_path / "runs.gif", index=None)
    assert video.shape[0] == done.frames and video.shape[1:3] == done.shape[:2]
    single = digest(replace(plan, layout="sequence", runs=(1,)))[2]
    assert done.shape[1] >= 2 * single[1]  # two panels beside each other
    # no fps given: the command's default frame rate, each frame shown that long
    from swarm_forage.cli import build_parser

    default = build_parser().parse_args(["record", "--runs", "1", "-o", "runs.gif"]).fps
    assert done.fps == default
    shown = iio.immeta(tmp_path / "runs.gif", index=0)["duration"]  # GIF keeps 10 ms steps
    assert abs(shown - 1000 / default) <= 5
    from PIL import Image

    with Image.open(tmp_path / "runs.gif") as gif:
        assert gif.info["loop"] == 0  # 0: it plays over and over


@pytest.mark.parametrize(
    "plan",
    [
        Plan(TINY, seed=1, runs=(1, 3), every=50, cell=4),
        Plan(TINY, seed=1, runs=(2, 3), layout="side-by-side", every=50, cell=4),
        Plan(TINY, seed=1, runs=(2,), versus="greedy", every=50, cell=4),
    ],
    ids=["sequence", "side-by-side", "versus"],
)
def test_the_recording_bar_counts_every_run_it_computes_and_ends_full(
    tmp_path: Path, progress_bars: list, plan: Plan
) -> None:
    """record's progress bar, in runs: its total is every run it computes (those skipped to
    reach a run shown, and those shown, in each panel), so it ends at its total."""
    record(plan, tmp_path / "runs.gif", show_progress=True)
    panels = 2 if plan.layout == "side-by-side" or plan.versus else 1
    computed = sum(plan.runs) if plan.layout == "side-by-side" else panels * max(plan.runs)
    assert [(b.total, b.n) for b in progress_bars] == [(computed, computed)]


def test_versus_puts_two_policies_side_by_side() -> None:
    plan = Plan(TINY, seed=2, runs=(2,), versus="greedy", every=30, cell=8)
    both = list(frames(plan))
    alone = list(frames(replace(plan, versus=None)))
    width = alone[0].shape[1]
    assert both[0].shape[1] > 2 * width - 4
    # the left panel is the fifo-list set's own video (held at its last frame if it ends first)
    for k, frame in enumerate(both):
        np.testing.assert_array_equal(frame[:, :width], alone[min(k, len(alone) - 1)])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--runs", "1,41", "-o", "v.mp4"], "run 41 is out of range: the set has runs 1 to 40"),
        (["--runs", "0", "-o", "v.mp4"], "run 0 is out of range"),
        (["--runs", "3,1", "-o", "v.mp4"], "--runs must go forward in the set"),
        # two sets beside each other, each played forward (backward, it hung at the set's end)
        (["--runs", "3,1", "-o", "v.mp4", "--versus", "greedy"], "--runs must go forward"),
        (["--runs", "2,2", "-o", "v.mp4"], "--runs 2,2 names a run twice"),
        (["--runs", "1", "-o", "v.mp4", "--overlay", "heat"], "unknown overlay 'heat'"),
        (["--runs", "1", "-o", "v.mp4", "--policy", "greedy", "--overlay", "tabu"], "capability"),
        (["--runs", "1", "-o", "no/such/folder/v.mp4"], "cannot write -o no/such/folder/v.mp4"),
        (["--runs", "1", "-o", "v.avi"], "cannot tell the video format"),
        (["--runs", "1,2", "-o", "v.mp4", "--side-by-side", "--versus", "greedy"], "choose one"),
        (["--runs", "1", "-o", "v.mp4", "--side-by-side"], "2 to 4 runs"),
        (["--runs", "1,2,3,4,5", "-o", "v.mp4", "--side-by-side"], "2 to 4 runs"),
        (["--runs", "one", "-o", "v.mp4"], "is not a list of run numbers"),
        (["--runs", "1", "-o", "v.mp4", "--every", "0"], "--every 0 must be at least 1"),
        (["--runs", "1", "-o", "v.mp4", "--robot", "3", "--overlay", "max-q-0"], "robots 0 to 2"),
        (["--runs", ",", "-o", "v.mp4"], "--runs needs at least one run number, e.g. --runs 1,40"),
        (["--runs", "1", "-o", "v.mp4", "--fps", "0"], "--fps 0.0 must be more than 0"),
        (["--runs", "1", "-o", "v.mp4", "--fps", "-5"], "--fps -5.0 must be more than 0"),
    ],
)
def test_bad_record_arguments_get_one_line_and_exit_2(
    args, message, tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["record", "--steps", "100", *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("forage record: error:"), lines
    assert message in lines[0]
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_two_to_four_runs_may_be_recorded_side_by_side() -> None:
    from swarm_forage.visualization.record import check_plan

    for runs in ((1, 2), (1, 2, 3, 4)):
        plan = Plan({**TINY, "runs": 4}, seed=1, runs=runs, layout="side-by-side")
        assert len(check_plan(plan)) == 1


def test_a_video_named_by_a_folder_is_refused_and_the_folder_kept(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "v.mp4"
    folder.mkdir()
    assert main(["record", "--steps", "100", "--runs", "1", "-o", str(folder)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.endswith(f"-o {folder} is a folder, not a file") and folder.is_dir()
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize(
    ("change", "says"),
    [
        ({"layout": "mosaic"}, "unknown layout 'mosaic' (known: sequence, side-by-side"),
        ({"engine": "gpu"}, "unknown engine 'gpu' (known: kernel, mesa)"),
    ],
)
def test_a_plan_of_an_unknown_layout_or_engine_is_refused_before_any_work(
    tmp_path: Path, change, says
) -> None:
    from swarm_forage.errors import UsageError

    plan = replace(Plan(TINY, seed=1, runs=(1,)), **change)
    with pytest.raises(UsageError, match=re.escape(says)):
        record(plan, tmp_path / "v.gif")
    assert list(tmp_path.iterdir()) == []


def test_a_bad_record_option_exits_2_from_the_shell(tmp_path: Path) -> None:
    done = subprocess.run(
        [*FORAGE, "record", "--runs", "1", "-o", "v.mp4", "--fps", "fast"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 2 and "invalid float value: 'fast'" in done.stderr


def test_record_from_the_command_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "clip.mp4"
    code = main(
        [
            "record",
            "--policy",
            "fifo-list",
            "--seed",
            "1",
            "--runs",
            "1,2",
            "--param",
            "runs=2",
            "--steps",
            "120",
            "--every",
            "20",
            "--overlay",
            "visited",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    said = capsys.readouterr().out
    assert f"wrote {out}" in said and "frames/s" in said
    frames = imageio.get_reader(out).count_frames()
    assert frames > 2
    fps = 30  # --fps's default
    assert f"{frames} frames of " in said and f"at {fps} frames/s ({frames / fps:.1f} s)" in said


def test_records_default_is_a_frame_every_5_time_steps_as_its_usage_line_says(
    tmp_path: Path, capsys
) -> None:
    """The README's usage line: `forage record ... [--every 5]`."""

    def frames_said(*every: str) -> int:
        args = ["record", "--policy", "greedy", "--seed", "3", "--runs", "1", "--steps", "40"]
        assert main([*args, *every, "-o", str(tmp_path / "clip.gif")]) == 0
        return int(re.search(r"(\d+) frames of ", capsys.readouterr().out).group(1))

    assert frames_said() == frames_said("--every", "5") != frames_said("--every", "4")


def test_the_encoding_rate_said_is_frames_over_the_seconds_encoding_took() -> None:
    """Written.encode_rate, the "encoding N frames/s" of forage record's line: frames encoded
    a second of encoding alone (infinite for a video encoded in no measurable time)."""
    done = Written(Path("v.mp4"), 90, (64, 64, 3), 30.0, seconds=5.0, encode_seconds=1.5)
    assert done.encode_rate == pytest.approx(60.0)
    assert replace(done, encode_seconds=0.0).encode_rate == float("inf")


# --- forage run: the trajectory figure and the event log ---------------------------------------


def on_each_frame(monkeypatch, act) -> None:
    """``act(k)`` as ``record`` has computed its k-th frame, before it encodes it."""
    from swarm_forage.visualization import record as recording

    computed = recording.frames

    def computing(plan, update):
        for k, frame in enumerate(computed(plan, update)):
            act(k)
            yield frame

    monkeypatch.setattr(recording, "frames", computing)


def test_the_encoding_time_is_the_writers_alone_and_the_wall_time_all_of_it(
    tmp_path: Path, monkeypatch
) -> None:
    """On a clock of our own: a frame costs 0.25 s to compute and 0.5 s to encode, closing the
    video 2 s; encode_seconds counts only the writer's time, seconds everything."""
    from swarm_forage.visualization import record as recording

    clock = own_clock(monkeypatch, recording)

    def costs(method, seconds):
        def timed(self, *args):
            clock.now += seconds
            return method(self, *args)

        return timed

    monkeypatch.setattr(recording._Writer, "add", costs(recording._Writer.add, 0.5))
    monkeypatch.setattr(recording._Writer, "close", costs(recording._Writer.close, 2.0))

    def compute(k: int) -> None:
        clock.now += 0.25

    on_each_frame(monkeypatch, compute)
    plan = Plan(TINY, seed=1, runs=(1,), every=50, view=View("max-q-0"))
    done = record(plan, tmp_path / "clip.gif", show_progress=False)
    assert done.frames > 2
    assert done.encode_seconds == pytest.approx(0.5 * done.frames + 2.0)
    assert done.seconds == pytest.approx(0.75 * done.frames + 2.0)


def test_an_interrupted_mp4_recording_closes_its_encoder_and_leaves_no_file(
    tmp_path: Path, monkeypatch
) -> None:
    """Ctrl-C part-way: the video's encoder (an ffmpeg process) is closed, not left running,
    and neither the video nor its temporary file is left behind."""
    import imageio.v2 as imageio_v2

    opened = []
    open_writer = imageio_v2.get_writer

    def get_writer(*args, **kwargs):
        opened.append(open_writer(*args, **kwargs))
        return opened[-1]

    monkeypatch.setattr(imageio_v2, "get_writer", get_writer)

    def interrupt(k: int) -> None:
        if k == 3:
            raise KeyboardInterrupt

    on_each_frame(monkeypatch, interrupt)
    plan = Plan(TINY, seed=1, runs=(1,), every=10, view=View())
    with pytest.raises(KeyboardInterrupt):
        record(plan, tmp_path / "clip.mp4", show_progress=False)
    assert len(opened) == 1 and opened[0].closed
    assert not list(tmp_path.iterdir())


def test_run_writes_the_trajectory_and_the_event_log(tmp_path: Path) -> None:
    out = tmp_path / "set"
    args = ["run", "--policy", "greedy", "--runs", "3", "--steps", "500", "--seed", "3"]
    assert main([*args, "--events", "--out", str(out)]) == 0
    runs = pd.read_csv(out / "runs.csv")
    events = pd.read_csv(out / "events.csv")
    assert tuple(events.columns) == EVENT_COLUMNS
    counted = events.groupby(["run", "kind"]).size().unstack(fill_value=0)
    counted = counted.reindex(runs["run"], fill_value=0)
    assert counted["collision"].tolist() == runs["collisions"].tolist()
    assert counted["deposit"].tolist() == runs["pucks_home"].tolist()
    model = ForagingModel(policy="greedy", runs=3, steps_per_run=500, rng=3, events=True)
    model.run_set()  # the Mesa driver logs the same events
    expected = model.events_frame().astype({"kind": str})
    pd.testing.assert_frame_equal(events, expected, check_dtype=False)
    picture = iio.imread(out / "trajectory.png")
    assert picture.ndim == 3 and picture.shape[1] > picture.shape[0] > 400
    assert main([*args, "--out", str(tmp_path / "quiet")]) == 0
    assert not (tmp_path / "quiet" / "events.csv").exists()
    assert (tmp_path / "quiet" / "trajectory.png").exists()


def test_a_set_where_nothing_happens_still_writes_its_event_log_beside_the_trajectory(
    tmp_path: Path,
) -> None:
    """``--events``: a set without a single event (one robot, one step) still writes
    events.csv, its header and no rows, so that reading it never needs a special case."""
    out = tmp_path / "quiet"
    args = ["run", "--policy", "greedy", "--runs", "1", "--steps", "1", "--param", "robots=1"]
    assert main([*args, "--events", "--out", str(out)]) == 0
    events = pd.read_csv(out / "events.csv")
    assert tuple(events.columns) == EVENT_COLUMNS and len(events) == 0
    assert (out / "trajectory.png").exists()


@pytest.mark.parametrize("engine", ["kernel", "mesa"])
def test_a_watched_sets_events_are_handed_on_as_runs_end_and_an_empty_table_only_for_none(engine):
    """observe_set's ``events``: each run's events with its end, never an empty frame for a
    run without any; one empty table in all for a set where nothing happened."""
    quiet = ForagingScenario(policy="greedy", runs=3, steps_per_run=1, robots=1)
    handed: list[pd.DataFrame] = []
    observe_set(quiet, 1, handed.append, engine)
    assert [len(f) for f in handed] == [0] and tuple(handed[0].columns) == EVENT_COLUMNS
    handed.clear()
    busy = ForagingScenario(policy="greedy", runs=3, steps_per_run=400)
    observe_set(busy, 1, handed.append, engine)
    assert handed and all(len(f) for f in handed)


@pytest.mark.parametrize("engine", ["kernel", "mesa"])
def test_a_watched_sets_chunks_number_its_runs_from_1_in_order(engine):
    """Watch.chunks: the runs come a few at a time as they end; together, numbered 1 to N."""
    from swarm_forage.experiments.observe import Watch

    scenario = ForagingScenario(policy="greedy", runs=5, steps_per_run=3000)
    chunks = list(Watch(scenario, 1, engine, None).chunks())
    assert len(chunks) > 2  # several chunks, so that some start after an odd number of runs
    assert pd.concat(chunks)["run"].tolist() == list(range(1, 6))


@pytest.fixture
def saved_figures(monkeypatch) -> list:
    """The figures ``experiments.figures`` saves, with their dpi, kept for a test to inspect."""
    from swarm_forage.experiments import figures

    saved = []

    class Kept(figures.Figure):
        def savefig(self, fname, *, dpi, **kwargs):
            saved.append((self, dpi))
            return super().savefig(fname, dpi=dpi, **kwargs)

    monkeypatch.setattr(figures, "Figure", Kept)
    return saved


def test_every_line_of_the_trajectory_figure_is_at_least_a_pixel_wide(tmp_path, saved_figures):
    """figures' rule: a line thinner than a pixel at the saved resolution fades out (the home's
    outline, the rings of the puck cells, the panels' frames)."""
    from swarm_forage.experiments import figures

    seen = observe_set(ForagingScenario(policy="greedy", runs=2, steps_per_run=400), 5)
    figures.trajectory_figure(seen, "greedy", tmp_path / "trajectory.png")
    [(fig, dpi)] = saved_figures
    widths = drawn_lines(fig)
    kinds = {type(a).__name__ for a, _ in widths}
    assert {"QuadContourSet", "PathCollection", "Spine"} <= kinds  # home, puck rings, frames
    thin = [(type(a).__name__, w) for a, w in widths if w * dpi / 72 < 1]
    assert not thin, f"lines under a pixel wide at {dpi} dpi: {thin}"


def drawn_lines(fig) -> list:
    """(artist, width in points) of every line ``fig`` draws."""
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    widths = []
    for artist in fig.findobj(lambda a: a.get_visible()):
        if isinstance(artist, Line2D) and artist.get_linestyle() not in ("None", " ", ""):
            widths.append((artist, artist.get_linewidth()))
        elif isinstance(artist, Collection) and len(artist.get_edgecolor()) and artist.get_paths():
            widths += [(artist, w) for w in artist.get_linewidths() if w > 0]
        elif isinstance(artist, Patch) and artist.get_edgecolor()[3] > 0:
            widths += [(artist, artist.get_linewidth())] if artist.get_linewidth() > 0 else []
    return widths


@pytest.mark.parametrize("arena", [None, "second"])  # the world's square grid; 14 x 12 cells
def test_the_trajectory_figure_draws_each_cell_centred_on_its_coordinates(
    tmp_path, saved_figures, arena
) -> None:
    """figures.trajectory_figure: every panel spans the arena cell for cell, cell (x, z) over
    x - 0.5 to x + 0.5 and z - 0.5 to z + 0.5, so that the puck rings, drawn at the puck cells'
    coordinates, sit in the middle of their cells; on an arena wider than tall too."""
    from matplotlib.collections import PathCollection
    from matplotlib.contour import ContourSet

    from swarm_forage.experiments import figures

    scenario = ForagingScenario(policy="greedy", map=arena, runs=1, steps_per_run=200)
    seen = observe_set(scenario, 5)
    figures.trajectory_figure(seen, "greedy", tmp_path / "trajectory.png")
    [(fig, _)] = saved_figures
    width, height = seen.obstacle.shape
    assert (width == height) == (arena is None)
    panels = [ax for ax in fig.axes if ax.images]
    assert len(panels) == 6  # four modes, two max-Q maps
    for ax in panels:
        for image in ax.images:
            assert tuple(image.get_extent()) == (-0.5, width - 0.5, -0.5, height - 0.5)
            assert image.get_array().shape == (height, width)  # one pixel a cell
    rings = [c for ax in panels for c in ax.collections if isinstance(c, PathCollection)]
    assert rings and all(np.array_equal(r.get_offsets(), seen.puck_cells) for r in rings)
    # home outlined in every panel: a line around its cells, half a cell out from their centres
    xs, zs = np.nonzero(seen.home)
    for ax in panels:
        [outline] = [c for c in ax.collections if isinstance(c, ContourSet)]
        points = np.concatenate([p.vertices for p in outline.get_paths() if len(p.vertices)])
        assert len(points) > 4
        assert points[:, 0].min() >= xs.min() - 0.5 and points[:, 0].max() <= xs.max() + 0.5
        assert points[:, 1].min() >= zs.min() - 0.5 and points[:, 1].max() <= zs.max() + 0.5


def test_the_trajectory_figures_mode_panels_give_each_modes_share_of_robot_rounds(
    tmp_path, saved_figures
) -> None:
    """figures.trajectory_figure: each mode's panel is titled with the share of all
    robot-rounds spent in that mode, so that the four shares add up to the whole."""
    from swarm_forage.experiments import figures

    seen = observe_set(ForagingScenario(policy="greedy", runs=2, steps_per_run=300), 3)
    figures.trajectory_figure(seen, "greedy", tmp_path / "trajectory.png")
    [(fig, _)] = saved_figures
    titles = {ax.get_title().split("\n")[0]: ax.get_title() for ax in fig.axes}
    total = seen.visits.sum()
    shares = []
    for k, mode in enumerate(rules.MODES):
        title = titles[mode.lower()]
        share = float(title.split("\n")[1].split("%")[0])
        assert share == pytest.approx(100 * seen.visits[k].sum() / total, abs=0.05), title
        shares.append(share)
    assert sum(shares) == pytest.approx(100, abs=0.2)


def test_the_learning_curves_figure_draws_each_policys_mean_in_a_panel_per_metric(
    tmp_path, saved_figures
) -> None:
    """figures.learning_curves_figure: a panel for each Table I metric and the run length, side
    by side, each at least about as wide as tall; in each, a line per policy through its mean
    over the sets at each run number."""
    from swarm_forage.experiments import figures
    from swarm_forage.model.metrics import get_metric, table_metrics

    names = [*table_metrics(), "steps"]
    rng = np.random.default_rng(5)
    runs = pd.DataFrame(
        [
            {"policy": policy, "set": k, "run": run, **{n: rng.random() for n in names}}
            for policy in ("greedy", "fifo-list")
            for k in range(3)
            for run in range(1, 6)
        ]
    )
    figures.learning_curves_figure(runs, tmp_path / "curves.png")
    [(fig, dpi)] = saved_figures
    thin = [(type(a).__name__, w) for a, w in drawn_lines(fig) if w * dpi / 72 < 1]
    assert not thin, f"lines under a pixel wide at {dpi} dpi: {thin}"  # the trajectory's rule
    assert (tmp_path / "curves.png").stat().st_size > 0
    assert [ax.get_ylabel() for ax in fig.axes] == [get_metric(n).label for n in names]
    width, height = fig.get_size_inches()
    for ax, name in zip(fig.axes, names, strict=True):
        box = ax.get_position()
        assert box.width * width >= 0.8 * box.height * height, name
        means = runs.groupby(["policy", "run"], sort=False)[name].mean()
        lines = {line.get_label(): line for line in ax.get_lines()}
        assert set(lines) == {"greedy", "fifo-list"}
        for policy, line in lines.items():
            np.testing.assert_array_equal(line.get_xdata(), np.arange(1, 6))
            np.testing.assert_allclose(line.get_ydata(), means[policy].to_numpy())
    assert "mean over 3 sets" in fig.get_suptitle()


def test_observed_visits_add_up_to_the_runs() -> None:
    scenario = ForagingScenario(policy="epsilon-greedy", runs=4, steps_per_run=800, robots=4)
    chunks: list[pd.DataFrame] = []
    seen = observe_set(scenario, 11, events=chunks.append)
    assert seen.runs == 4 and seen.steps == int(simulate_set(scenario, 11).runs["steps"].sum())
    assert seen.visits.sum() == seen.steps * scenario.robots  # every robot, every round
    assert not seen.visits[:, seen.obstacle].any()  # nobody stands on a box
    kinds = pd.concat(chunks, ignore_index=True)["kind"].astype(str)
    # a pickup puts a robot in Grabbing for one round, a delivery in Deposit
    assert seen.visits[rules.GRABBING].sum() == (kinds == "pickup").sum()
    assert seen.visits[rules.DEPOSIT_MODE].sum() == (kinds == "deposit").sum()
    # and where: each cell's Grabbing rounds are the pickups made on it
    log = pd.concat(chunks, ignore_index=True)
    pickups = log[kinds == "pickup"]
    where = np.zeros(seen.obstacle.shape, dtype=np.int64)
    np.add.at(where, (pickups["x"].to_numpy(), pickups["z"].to_numpy()), 1)
    assert where.sum() > 0 and (seen.visits[rules.GRABBING] == where).all()
    assert seen.q.shape == (4, *seen.obstacle.shape, 2, 4)


@pytest.mark.parametrize("trace_rounds", [None, 97])
def test_one_watched_pass_sees_the_same_set_on_either_engine(monkeypatch, trace_rounds) -> None:
    """Also when the kernel's set takes many calls, each sampling up to ``TRACE_ROUNDS``
    rounds (97: calls that end mid-run): every round is counted once."""
    from swarm_forage.experiments import observe
    from swarm_forage.experiments.observe import Watch

    if trace_rounds:
        monkeypatch.setattr(observe, "TRACE_ROUNDS", trace_rounds)
    scenario = ForagingScenario(policy="boltzmann", runs=3, steps_per_run=600)
    seen, tables, logs = {}, {}, {}
    for engine in ("kernel", "mesa"):
        chunks: list[pd.DataFrame] = []
        watch = Watch(scenario, 4, engine, events=chunks.append)
        tables[engine] = pd.concat(list(watch.chunks()), ignore_index=True)
        seen[engine] = watch.observed()
        logs[engine] = pd.concat(chunks, ignore_index=True).astype({"kind": str})
    pd.testing.assert_frame_equal(tables["kernel"], tables["mesa"])
    assert tables["kernel"]["run"].tolist() == [1, 2, 3]
    kernel, mesa = seen["kernel"], seen["mesa"]
    assert np.array_equal(kernel.visits, mesa.visits) and np.array_equal(kernel.q, mesa.q)
    assert kernel.visits.sum() == kernel.steps * scenario.robots > 0
    pd.testing.assert_frame_equal(logs["kernel"], logs["mesa"], check_dtype=False)


def test_a_run_far_into_the_set_is_reached_by_computing_the_runs_before_it() -> None:
    """Plan(runs=(n,)): the runs before n are computed without frames, then run n is drawn,
    however far into the set (past run 256 too): its frames are those of a set played to it."""
    many = {**TINY, "runs": 300, "steps_per_run": 4}
    far = digest(Plan(many, seed=2, runs=(299,), every=1, cell=4))
    assert far[1] > 0
    again = digest(Plan(many, seed=2, runs=(299,), every=1, cell=4))
    assert far == again
    assert far != digest(Plan(many, seed=2, runs=(298,), every=1, cell=4))


@pytest.mark.parametrize("engine", ["kernel", "mesa"])
def test_the_runs_computed_to_reach_the_recorded_one_are_not_drawn(engine, monkeypatch):
    """Panel.skip_to: no picture for the runs before the one recorded, not even of their ends
    (the Mesa model's driver draws a run's end as the run ends, for the run recorded)."""
    drawn = []
    picture = Scene.picture
    monkeypatch.setattr(Scene, "picture", lambda *a: drawn.append(1) or picture(*a))
    plan = Plan(TINY, seed=1, runs=(3,), engine=engine, cell=4)
    panel = Panel(plan.scenarios()[0], plan.seed, plan)
    panel.skip_to(3, lambda n: None)
    assert panel.driver.runs_done == 2 and drawn == []


@pytest.mark.parametrize("engine", ["kernel", "mesa"])
def test_a_panel_whose_run_has_ended_shows_its_last_frame_while_others_go_on(engine) -> None:
    plan = Plan(TINY, seed=1, runs=(1,), every=50, engine=engine, cell=4)
    panel = Panel(plan.scenarios()[0], plan.seed, plan)
    panel.skip_to(1, lambda n: None)
    shown = [panel.next_frame()]
    while not panel.done:
        shown.append(panel.next_frame())
    for _ in range(2):  # the longer run beside it goes on: this one holds its end
        assert np.array_equal(panel.next_frame(), shown[-1])
    assert panel.driver.runs_done == 1


def test_the_table_figure_draws_a_policy_of_one_set_and_keeps_every_panel_on_the_page(
    tmp_path, saved_figures
) -> None:
    """figures.table1_figure: a policy measured on one set has no confidence interval (NaN):
    its mean is drawn without an error bar. Every panel, and the legend under them, lies on
    the page, the legend below the panels."""
    from swarm_forage.experiments import figures
    from swarm_forage.model.metrics import get_metric, table_metrics

    table = pd.DataFrame({"policy": ["random", "greedy", "fifo-list"]})
    for k, name in enumerate(table_metrics()):
        table[f"{name}_mean"] = [2.0 + k, 3.0 + k, 4.0 + k]
        table[f"{name}_ci95"] = [0.5, np.nan, 0.25]  # greedy: one set
        table[f"paper_{get_metric(name).reference}"] = [2.5, 3.5, 4.5]
    figures.table1_figure(table, tmp_path / "table1.png")
    assert (tmp_path / "table1.png").stat().st_size > 0
    [(fig, _)] = saved_figures
    fig.canvas.draw()
    page = fig.bbox
    panels = [ax for ax in fig.axes if ax.get_xlabel()]
    assert len(panels) == len(fig.axes) == len(table_metrics())  # one a metric, none empty
    for ax in panels:
        box = ax.get_tightbbox()
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0, ax.get_xlabel()
        bars = [c for c in ax.collections if type(c).__name__ == "LineCollection"]
        widths = [abs(seg[1][0] - seg[0][0]) for seg in bars[0].get_segments()]
        assert widths == pytest.approx([1.0, 0.0, 0.5]), ax.get_xlabel()  # 2 x the CI
    [legend] = fig.legends
    key = legend.get_window_extent()
    assert page.y0 <= key.y0 and key.y1 <= min(ax.get_tightbbox().y0 for ax in panels)
