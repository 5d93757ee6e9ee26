"""``forage record``: chosen runs of one set as a video, MP4 (imageio-ffmpeg) or GIF (Pillow).

The runs before a chosen one are computed without frames (on the kernel by default, which can
stop at any round and go on), so run 40 shows what the robots learned in runs 1-39. A frame is
the arena under the chosen overlay, its colour bar and the run card, drawn by the one renderer
(``scene.Scene``). Layouts: the chosen runs one after another; side by side (run 1 beside
run 40: two copies of the set, each stopped at its run); or ``versus`` another policy (the
same seed and parameters), each run of both sets side by side. Same seed, same frames.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm_forage.agents.policies import get_policy
from swarm_forage.errors import UsageError
from swarm_forage.model.drivers import ENGINES, MesaDriver, open_set
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.visualization import picture
from swarm_forage.visualization.overlays import ROBOT_OVERLAYS, check_overlay
from swarm_forage.visualization.scene import Scene, View, card_lines, read

#: file extension -> what is written
VIDEO_FORMATS = {".mp4": "MP4 (H.264, imageio-ffmpeg)", ".gif": "GIF (Pillow)"}
LAYOUTS = ("sequence", "side-by-side")
GIF_BYTES = 1 << 30  # Pillow writes a GIF's frames at the end: refuse to hold more than this


@dataclass(frozen=True)
class Plan:
    """What to record: runs of the set of ``params`` with ``seed`` (and of ``versus``)."""

    params: dict[str, Any]
    seed: int
    runs: tuple[int, ...]
    layout: str = "sequence"
    versus: str | None = None
    every: int = 5  # time-steps between frames
    view: View = field(default_factory=View)
    engine: str = "kernel"
    cell: int = 16

    def scenarios(self) -> list[ForagingScenario]:
        first = ForagingScenario(**self.params)
        if self.versus is None:
            return [first]
        return [first, ForagingScenario(**{**self.params, "policy": self.versus})]


def parse_runs(text: str) -> tuple[int, ...]:
    """``"1,40"`` to (1, 40): run numbers, 1-based, in the order given."""
    try:
        runs = tuple(int(part) for part in str(text).split(",") if part.strip())
    except ValueError:
        raise UsageError(f"--runs {text!r} is not a list of run numbers like 1,40") from None
    if not runs:
        raise UsageError("--runs needs at least one run number, e.g. --runs 1,40")
    return runs


def check_plan(plan: Plan) -> list[ForagingScenario]:
    """The plan's scenarios, or ``UsageError`` with one sentence for the first thing wrong."""
    if plan.layout not in LAYOUTS:
        raise UsageError(f"unknown layout {plan.layout!r} (known: {', '.join(LAYOUTS)})")
    if plan.engine not in ENGINES:
        raise UsageError(f"unknown engine {plan.engine!r} (known: {', '.join(ENGINES)})")
    if plan.every < 1:
        raise UsageError(f"--every {plan.every} must be at least 1 time-step")
    scenarios = plan.scenarios()
    total = scenarios[0].runs
    for run in plan.runs:
        if not 1 <= run <= total:
            raise UsageError(
                f"run {run} is out of range: the set has runs 1 to {total} "
                "(--param runs=N makes it longer)"
            )
    if len(set(plan.runs)) != len(plan.runs):
        raise UsageError(f"--runs {','.join(map(str, plan.runs))} names a run twice")
    if plan.layout == "side-by-side":
        if plan.versus is not None:
            raise UsageError("--side-by-side and --versus both put panels side by side: choose one")
        if not 2 <= len(plan.runs) <= 4:
            raise UsageError("--side-by-side shows 2 to 4 runs beside each other, e.g. --runs 1,40")
    elif list(plan.runs) != sorted(plan.runs):  # one set per panel, played forward
        raise UsageError("--runs must go forward in the set, e.g. 1,40 (or use --side-by-side)")
    for scenario in scenarios:
        try:
            check_overlay(plan.view.overlay, get_policy(scenario.policy))
        except ValueError as err:
            raise UsageError(f"--overlay: {err}") from None
        if plan.view.overlay in ROBOT_OVERLAYS and not 0 <= plan.view.robot < scenario.robots:
            raise UsageError(
                f"--robot {plan.view.robot} is out of range: the swarm has robots 0 to "
                f"{scenario.robots - 1}"
            )
    return scenarios


def check_output(path: Path) -> str:
    """The video format of ``path`` (its extension), after checking it can be written."""
    path = Path(path)
    fmt = path.suffix.lower()
    if fmt not in VIDEO_FORMATS:
        known = ", ".join(VIDEO_FORMATS)
        raise UsageError(f"cannot tell the video format of {path} (known endings: {known})")
    if path.is_dir():
        raise UsageError(f"-o {path} is a folder, not a file")
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, probe = tempfile.mkstemp(prefix=".forage-record-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise UsageError(f"cannot write -o {path}: {err.strerror or err}") from None
    return fmt


class Panel:
    """One set seen through the renderer: its driver, scene and run card."""

    def __init__(self, scenario: ForagingScenario, seed: int, plan: Plan) -> None:
        self.driver = open_set(scenario, seed, plan.engine)
        self.driver.at_end = self._at_end
        self._drawing = True  # draw a run's end (not while skipping runs)
        self._last: np.ndarray | None = None
        self.scene = Scene(self.driver.sim, self.driver.engine, plan.cell)
        self.view = plan.view
        self.title = f"{scenario.policy} · seed {seed}"
        self.rounds = max(1, round(plan.every / scenario.move_steps))
        self.done = False
        self._final: np.ndarray | None = None

    def picture(self) -> np.ndarray:
        sim = self.driver.sim
        lines = card_lines(self.title, read(sim, self.scene.engine))
        return self.scene.picture(sim, self.view, lines)

    def _at_end(self) -> None:
        if self._drawing:
            self._last = self.picture()

    def skip_to(self, run: int, progress: Callable[[int], None]) -> None:
        """Compute runs until ``run`` is next, without frames."""
        self._drawing = False  # no frame for the end of a skipped run
        while self.driver.runs_done < run - 1:
            self.driver.finish_run()
            progress(1)
        self._drawing = True
        self.driver.begin()
        self.done = False

    def next_frame(self) -> np.ndarray:
        """The frame after the next ``every`` steps; the run's last frame once it has ended
        (while a panel beside it goes on)."""
        if self.done:
            return self._final
        self.done = self.driver.play(self.rounds)
        if not self.done:
            return self.picture()
        # the kernel stops at the run's end; Mesa drew it just before resetting the arena
        final = self._last if isinstance(self.driver, MesaDriver) else None
        self._final = final if final is not None else self.picture()
        return self._final


def segments(plan: Plan) -> list[list[tuple[int, int]]]:
    """The video's parts in order: each a list of (panel, run) shown side by side."""
    if plan.layout == "side-by-side":
        return [[(k, run) for k, run in enumerate(plan.runs)]]
    panels = 1 if plan.versus is None else 2
    return [[(k, run) for k in range(panels)] for run in plan.runs]


def frames(plan: Plan, progress: Callable[[int], None] | None = None) -> Iterator[np.ndarray]:
    """Every frame of the video of ``plan``, in order (same plan, same frames)."""
    scenarios = check_plan(plan)
    progress = progress or (lambda n: None)
    count = len(plan.runs) if plan.layout == "side-by-side" else len(scenarios)
    panels = [Panel(scenarios[min(k, len(scenarios) - 1)], plan.seed, plan) for k in range(count)]
    for part in segments(plan):
        shown = [panels[k] for k, _ in part]
        for k, run in part:
            panels[k].skip_to(run, progress)
        current = [p.picture() for p in shown]
        yield picture.pad(picture.beside(current) if len(current) > 1 else current[0])
        while not all(p.done for p in shown):
            current = [p.next_frame() for p in shown]
            yield picture.pad(picture.beside(current) if len(current) > 1 else current[0])
        progress(len(shown))


@dataclass(frozen=True)
class Written:
    """What ``record`` wrote."""

    path: Path
    frames: int
    shape: tuple[int, int, int]
    fps: float
    seconds: float  # wall time, computing and encoding
    encode_seconds: float  # encoding alone

    @property
    def encode_rate(self) -> float:
        """Frames encoded a second (encoding alone)."""
        return self.frames / self.encode_seconds if self.encode_seconds > 0 else float("inf")


class _Writer:
    """Frames to an MP4 (streamed to ffmpeg) or a GIF (Pillow, written at the end)."""

    def __init__(self, path: Path, fmt: str, fps: float) -> None:
        self.path, self.fmt, self.fps = path, fmt, fps
        self._gif: list = []
        self._gif_bytes = 0
        self._mp4 = None
        if fmt == ".mp4":
            import imageio.v2 as imageio

            self._mp4 = imageio.get_writer(
                str(path),
                format="FFMPEG",
                fps=fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=2,
                quality=8,
                ffmpeg_log_level="error",
            )

    def add(self, frame: np.ndarray) -> None:
        if self._mp4 is not None:
            self._mp4.append_data(frame)
            return
        from PIL import Image

        self._gif_bytes += frame.shape[0] * frame.shape[1]
        if self._gif_bytes > GIF_BYTES:
            raise UsageError(
                f"a GIF of more than {len(self._gif)} frames this size would not fit in "
                "memory (Pillow writes GIFs at the end): use .mp4, or a larger --every"
            )
        self._gif.append(Image.fromarray(frame).quantize(256, dither=Image.Dither.NONE))

    def close(self) -> None:
        if self._mp4 is not None:
            self._mp4.close()
        elif self._gif:
            first, *rest = self._gif
            duration = round(1000 / self.fps)
            first.save(
                self.path,
                format="GIF",
                save_all=True,
                append_images=rest,
                duration=duration,
                loop=0,
                optimize=False,
            )

    def abort(self) -> None:
        if self._mp4 is not None:
            with contextlib.suppress(Exception):  # the file is discarded anyway
                self._mp4.close()


def record(
    plan: Plan,
    path: Path,
    fps: float = 30.0,
    show_progress: bool = True,
) -> Written:
    """Write the video of ``plan`` to ``path`` (``.mp4`` or ``.gif``).

    The video is written to a temporary file beside ``path`` and renamed at the end, so an
    interrupted recording leaves no half-written video behind.
    """
    path = Path(path)
    if fps <= 0:
        raise UsageError(f"--fps {fps} must be more than 0")
    fmt = check_output(path)
    scenarios = check_plan(plan)
    start = time.perf_counter()
    total = sum(plan.runs) if plan.layout == "side-by-side" else max(plan.runs) * len(scenarios)
    from tqdm.auto import tqdm

    bar = tqdm(total=total, desc="recording", unit="run", disable=not show_progress, leave=False)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=fmt, dir=path.parent or ".")
    os.close(fd)
    writer = _Writer(Path(tmp), fmt, fps)
    count, shape, encoding = 0, (0, 0, 3), 0.0
    try:
        for frame in frames(plan, bar.update):
            if count and frame.shape != shape:  # pragma: no cover - panels keep their size
                raise AssertionError(f"frame size changed from {shape} to {frame.shape}")
            shape = frame.shape
            tick = time.perf_counter()
            writer.add(frame)
            encoding += time.perf_counter() - tick
            count += 1
            bar.set_postfix(frames=count, refresh=False)
        tick = time.perf_counter()
        writer.close()
        encoding += time.perf_counter() - tick
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # a video like any other file, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        writer.abort()
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        bar.close()
    return Written(path, count, shape, fps, time.perf_counter() - start, encoding)
