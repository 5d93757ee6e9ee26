"""Live charts as SVG: the current run step by step, and learning curves run by run.

A chart is a column (or grid) of small panels, one per metric (as declared in
``model.metrics``), each a line over a light grid with the latest value in its title. The
server writes the SVG text, the browser draws it: no image to encode. A series is sampled at
two points per pixel column, so a run of 30,000 steps costs what a run of 300 does, and the
charts are redrawn from the model's data with every frame: they never lag the model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape

import numpy as np

from swarm_forage.model.metrics import get_metric, table_metrics

COLOURS = {
    "steps": "#7f7f7f",
    "pucks_home": "#ff7f0e",
    "collisions": "#d62728",
    "explored_states": "#17becf",
}
OTHER = "#1f77b4"
LEFT, RIGHT, TOP, BOTTOM = 46, 12, 22, 16  # a panel's margins around its plot area
#: short panel titles for the built-in metrics (others show their declared label)
TITLES = {
    "steps": "run length (steps)",
    "pucks_home": "pucks home",
    "collisions": "collisions",
    "explored_states": "states explored",
}
#: the charts' text (inline SVG's style applies to the page: scoped by the chart's class)
STYLE = (
    "<style>.forage-chart text { font-family: sans-serif; font-size: 11px; fill: #6c757d; "
    "dominant-baseline: middle }</style>"
)


def within_run() -> tuple[str, ...]:
    """The Table I metrics, step by step within the run."""
    return table_metrics()


def across_runs() -> tuple[str, ...]:
    """Run length and the Table I metrics, run by run across the set."""
    return ("steps", *table_metrics())


def top_of(values: np.ndarray, fraction: bool, integer: bool = False) -> float:
    """A round top for the y axis, above every value: the lowest of 1, 2, 4, 5, 10 or 20 times
    a power of ten at or above the highest value (for counts an even one, so that the middle
    grid line is a whole number too; 1 or 2 when nothing is above 0). For fractions: the lowest
    tenth that leaves 5% of headroom above the highest value, from 10% to 100%."""
    high = float(np.nanmax(values)) if len(values) else 0.0
    if fraction:
        return float(min(1.0, max(0.1, np.ceil(high * 10.5) / 10)))
    if high <= 0:
        return 2.0 if integer else 1.0
    step = 10 ** np.floor(np.log10(high))
    tops = (k * step for k in (1, 2, 4, 5, 10, 20))
    return float(next(t for t in tops if t >= high and (not integer or t % 2 == 0)))


def _label(value: float, fraction: bool) -> str:
    if fraction:
        return f"{value:.0%}"
    return f"{value:,.0f}" if value >= 10 or value == int(value) else f"{value:.1f}"


def title(name: str, latest: float | None) -> str:
    """A panel's title: the metric, and its latest value."""
    metric = get_metric(name)
    label = TITLES.get(name, metric.label)
    if latest is None:
        return label
    value = f"{latest:.1%}" if metric.fraction else f"{latest:,.0f}"
    return f"{label}: {value}"


def sample(x: np.ndarray, y: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``points`` of a series (one a pixel column), evenly spread, first and last kept."""
    if len(x) <= points:
        return x, y
    keep = np.unique(np.linspace(0, len(x) - 1, points).round().astype(np.int64))
    return x[keep], y[keep]


def panel(
    width: int,
    height: int,
    x: np.ndarray,
    y: np.ndarray,
    x_range: tuple[float, float],
    heading: str,
    colour: str,
    fraction: bool = False,
    markers: bool = False,
    integer: bool = False,
) -> str:
    """One metric's panel as an SVG group: ``y`` against ``x``, axes from ``x_range`` and 0."""
    x0, x1, y0, y1 = LEFT, width - RIGHT, TOP, height - BOTTOM
    top = top_of(y, fraction, integer)
    lo, hi = x_range
    span = hi - lo if hi > lo else 1.0
    out = [f'<text x="4" y="9" style="fill: #212529">{escape(heading)}</text>']
    for k in range(3):  # grid at 0, half and top
        row = y1 - (y1 - y0) * k / 2
        grey = "#adb5bd" if k == 0 else "#e9ecef"
        out.append(f'<line x1="{x0}" x2="{x1}" y1="{row:.1f}" y2="{row:.1f}" stroke="{grey}"/>')
        text = _label(top * k / 2, fraction)
        out.append(f'<text x="{x0 - 4}" y="{row:.1f}" text-anchor="end">{text}</text>')
    out.append(f'<line x1="{x0}" x2="{x0}" y1="{y0}" y2="{y1}" stroke="#adb5bd"/>')
    out.append(f'<text x="{x0}" y="{y1 + 9}">{_label(lo, False)}</text>')
    out.append(f'<text x="{x1}" y="{y1 + 9}" text-anchor="end">{_label(hi, False)}</text>')
    if len(x):
        xs, ys = sample(np.asarray(x, float), np.asarray(y, float), x1 - x0)
        px = (x0 + (xs - lo) / span * (x1 - x0)).round().astype(np.int64)
        py = np.clip(y1 - ys / top * (y1 - y0), y0, y1).round().astype(np.int64)
        level = np.ones(len(py), bool)  # keep only the ends of a level stretch
        level[1:-1] = (py[1:-1] != py[:-2]) | (py[1:-1] != py[2:])
        pairs = zip(px[level].tolist(), py[level].tolist(), strict=True)
        points = " ".join(map("%d,%d".__mod__, pairs))
        out.append(
            f'<polyline points="{points}" fill="none" stroke="{colour}" stroke-width="2" '
            'stroke-linejoin="round"/>'
        )
        dots = zip(px, py, strict=True) if markers else [(px[-1], py[-1])]
        out += [f'<circle cx="{a}" cy="{b}" r="2.5" fill="{colour}"/>' for a, b in dots]
    return "".join(out)


def _svg(width: int, height: int, heading: str, groups: list[tuple[int, int, str]]) -> str:
    body = "".join(f'<g transform="translate({gx},{gy})">{g}</g>' for gx, gy, g in groups)
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" class="forage-chart" width="{width}" '
        f'height="{height}" viewBox="0 0 {width} {height}" style="background: white">{STYLE}'
        f'<text x="4" y="10" style="font-size: 13px; fill: #212529">{escape(heading)}</text>'
        f"{body}</svg>"
    )


def run_chart(
    steps: np.ndarray,
    series: Mapping[str, np.ndarray],
    run: int,
    width: int = 420,
    height: int = 340,
) -> str:
    """The Table I metrics against the step within run ``run``, one panel each (SVG)."""
    names = within_run()
    head = 22
    each = (height - head) // len(names)
    x_max = max(10.0, float(steps[-1]) if len(steps) else 0.0)
    groups = []
    for k, name in enumerate(names):
        values = np.asarray(series[name], dtype=np.float64)
        latest = float(values[-1]) if len(values) else None
        metric = get_metric(name)
        group = panel(
            width,
            each,
            np.asarray(steps, dtype=np.float64),
            values,
            (0.0, x_max),
            title(name, latest),
            COLOURS.get(name, OTHER),
            metric.fraction,
            integer=metric.integer,
        )
        groups.append((0, head + k * each, group))
    return _svg(width, height, f"run {run}, step by step", groups)


def learning_chart(
    table: Mapping[str, Sequence[float]],
    runs: int,
    width: int = 420,
    height: int = 340,
) -> str:
    """Run length and the Table I metrics, one point per finished run of ``runs`` (SVG)."""
    names = across_runs()
    done = min(len(table.get(n, ())) for n in ("run", *names))
    head = 22
    rows = -(-len(names) // 2)
    each_w, each_h = width // 2, (height - head) // rows
    x = np.asarray(table["run"][:done], dtype=np.float64) if done else np.zeros(0)
    groups = []
    for k, name in enumerate(names):
        values = np.asarray(table[name][:done], dtype=np.float64)
        latest = float(values[-1]) if done else None
        group = panel(
            each_w,
            each_h,
            x,
            values,
            (1.0, float(max(runs, 2))),
            title(name, latest),
            COLOURS.get(name, OTHER),
            get_metric(name).fraction,
            markers=done <= 60,
            integer=get_metric(name).integer,
        )
        groups.append(((k % 2) * each_w, head + (k // 2) * each_h, group))
    return _svg(width, height, f"learning curves: {done} of {runs} runs finished", groups)
