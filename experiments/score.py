"""``forage score``: how well results reproduce a published table, world by world.

The findings to test are read off the reference table itself: for each of its columns, the
policy with the largest value and the one with the smallest ("FIFO-list collects the most
pucks", "greedy explores least"). For the paper's Table I those are its six headline findings.
For every world (one combination of the parameters that vary in the results) and every way of
measuring the reference's columns (exploration has six: ``Metric.reference``), a score holds:

- each finding, **held** or not: the leader's set means against every other policy's, a
  one-sided Welch t-test each, Holm-corrected across the finding's comparisons; held when
  every corrected p-value is below ``alpha``. A lead within noise is not held;
- Kendall's tau between our ranking of the policies and the reference's, per column;
- the median and the worst |log(ours / reference)| over all the cells;
- for policies that report a gauge (FIFO-list: its list size N_t, ``policy_gauge``), where it
  settles: its mean and 5-95% range over the last quarter of each set's runs;
- whether every learner beat random search in pucks (the paper: "All the learning policies
  performed well compared against the random search"), when the results hold random search's
  runs: how many of the scored policies collect more pucks than it, a one-sided Welch t-test
  each on the set means, Holm-corrected across the learners. A line of the score, not a metric
  (``beat_random``, ``beat_random_line``).

Worlds are ranked by findings held, then mean tau, then median |log ratio|.
"""

from __future__ import annotations

import csv
import itertools
import math
import sqlite3
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import special, stats

from swarm_forage.errors import UsageError
from swarm_forage.model.metrics import METRICS, SET_METRICS, metric_names
from swarm_forage.model.scenario import PARAMETERS
from swarm_forage.paths import data_file

ALPHA = 0.05
BASELINE = "random"  # random search: the policy every learner should beat
PUCKS = "pucks_home"  # the reference's column it should be beaten in
SETTLE = (3.0, 7.0)  # the paper: "the list size N maintains its range within 3 to 7"
TOP = 5  # the best worlds a summary prints (``forage score --top``)
NEEDED = ("policy", "set", "seed", "run")  # the identifiers every scored run has


@dataclass(frozen=True)
class Finding:
    """A claim read off the reference: ``policy`` has the ``most``/fewest ``column``."""

    column: str
    policy: str
    most: bool

    @property
    def key(self) -> str:
        return f"{self.policy}_{'most' if self.most else 'fewest'}_{self.column}"


# --- reading ---------------------------------------------------------------------------------


def load_results(path: Path | str, metrics: Sequence[str] = ()) -> pd.DataFrame:
    """Per-run rows from a ``forage reproduce`` or ``forage run`` folder, a sweep folder or a
    CSV file; ``UsageError`` naming the problem otherwise.

    The file must hold runs, every column of ``NEEDED`` and of ``metrics``, and in those that
    are numbers (``set``, ``seed``, ``run``, ``metrics``) a finite number in every cell
    (``tables.check_numbers``); the error names the file, the column and the row.
    """
    from swarm_forage.experiments.tables import NUMBER_IDS, check_numbers

    path = Path(path)
    if path.is_dir() and (path / "sweep.sqlite").is_file():
        from swarm_forage.experiments.store import Store, StoreError, stored_run

        source = path / "sweep.sqlite"
        try:
            store = Store(path)
            try:
                frame = store.runs()
            finally:
                store.close()
        except (StoreError, sqlite3.Error) as err:
            raise UsageError(f"cannot read {source}: {err}") from None
        row = stored_run(frame)
    elif path.is_dir() and (path / "runs.csv").is_file():
        source = path / "runs.csv"
        frame = _read_csv(source)
        row = csv_row(source, frame)
    elif path.is_file():
        source = path
        frame = _read_csv(source)
        row = csv_row(source, frame)
    else:
        raise UsageError(f"{path} holds no results (runs.csv or sweep.sqlite)")
    missing = [c for c in NEEDED if c not in frame]
    if missing:
        raise UsageError(f"{source}: the results have no {_columns(missing)}")
    if frame.empty:
        raise UsageError(f"{source}: the results hold no runs")
    _policy_names(frame, f"{source}: the results", row)
    missing = [c for c in metrics if c not in frame]
    if missing:
        raise UsageError(f"{source}: the results have no {_columns(missing)}")
    return check_numbers(frame, [*NUMBER_IDS, *metrics], str(source), row)


def _quoted(names: list[str]) -> str:
    """Every name a refusal is about, so that one fix mends them all: ``'a', 'b'``."""
    return ", ".join(map(repr, names))


def _columns(names: list[str]) -> str:
    return f"{_quoted(names)} column" + "s" * (len(names) > 1)


def csv_row(path: Path, frame: pd.DataFrame) -> Callable[[Any], str]:
    """Where a row of ``frame`` (read from the CSV ``path``) is in the file: ``line L (data
    row N)``, N counting the rows after the header from 1.

    The line is what an editor shows, but blank lines (skipped by ``read_csv``) and quoted
    cells over several lines make it differ from N + 1; so the file is read again with the
    ``csv`` module, once, when a row is asked for (only to report an error). If that reading
    does not agree with ``read_csv`` on the number of rows, only the data row is given.
    """
    lines: list[int] | None = None

    def describe(label: Any) -> str:
        nonlocal lines
        if lines is None:
            lines = _record_lines(path)
        position = frame.index.get_loc(label)
        data_row = f"data row {position + 1}"
        if len(lines) != len(frame):
            return data_row
        return f"line {lines[position]} ({data_row})"

    return describe


def _record_lines(path: Path) -> list[int]:
    """The line on which each data row of the CSV ``path`` starts, blank lines left out as
    ``read_csv`` leaves them; ``[]`` if the file cannot be read so."""
    starts = []
    try:
        with open(path, encoding="utf-8-sig", newline="") as handle:
            reader = csv.reader(handle)
            end = 0
            for record in reader:
                start, end = end + 1, reader.line_num
                if record and (len(record) > 1 or record[0].strip()):  # not a blank line
                    starts.append(start)
    except (OSError, UnicodeDecodeError, csv.Error):
        return []
    return starts[1:]  # the first is the header's


def _policy_names(table: pd.DataFrame, what: str, row: Callable[[Any], str]) -> None:
    """Every row names its policy; names are compared as text."""
    unnamed = table.index[table["policy"].isna()]
    if len(unnamed):
        raise UsageError(f"{what} have a row without a policy, at {row(unnamed[0])}")
    table["policy"] = table["policy"].astype(str)


def _read_csv(path: Path, what: str = "") -> pd.DataFrame:
    """The CSV ``path``, or a ``UsageError`` "cannot read ``what``" (default: PATH as CSV)."""
    what = what or f"{path} as CSV"
    # index_col=False: a first row with one cell too many must not turn the first column into
    # the index (pandas' guess), which would shift every column and make row labels text.
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)  # cells dropped silently
            return pd.read_csv(path, index_col=False)
    except pd.errors.ParserWarning:
        raise UsageError(f"cannot read {what}: a row has more cells than the header") from None
    except pd.errors.EmptyDataError:
        raise UsageError(f"cannot read {what}: the file is empty (not even a header)") from None
    except (OSError, UnicodeDecodeError, pd.errors.ParserError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise UsageError(f"cannot read {what}: {reason}") from None


def load_reference(path: Path | str | None) -> pd.DataFrame:
    """A published table: a ``policy`` column and one column per compared quantity."""
    source = data_file("paper_table1.csv") if path is None else Path(path)
    if not source.exists():
        raise UsageError(f"reference table {path} not found")
    table = _read_csv(source, f"the reference table {path}")
    if "policy" not in table:
        raise UsageError(f"the reference table {path} has no 'policy' column")
    columns = [c for c in table.columns if c != "policy"]
    if not columns:
        raise UsageError(f"the reference table {path} has no columns to compare")
    for column in columns:
        if not pd.api.types.is_numeric_dtype(table[column]):
            raise UsageError(f"the reference table's column {column!r} is not numeric")
    _policy_names(table, f"the reference table {path}", csv_row(source, table))
    twice = table["policy"][table["policy"].duplicated()]
    if len(twice):
        raise UsageError(f"the reference table {path} lists policy {twice.iloc[0]!r} twice")
    return table.set_index("policy")


def candidates(column: str) -> list[str]:
    """Our metrics (and set metrics) that measure a reference column."""
    found = [m.name for m in METRICS if m.reference == column]
    found += [m.name for m in SET_METRICS if m.reference == column]
    if not found and column in metric_names():
        found = [column]
    if not found:
        known = sorted({m.reference for m in METRICS if m.reference} | set(metric_names()))
        raise UsageError(
            f"the reference column {column!r} is not a metric (known: {', '.join(known)})"
        )
    return found


def scored_columns(reference: pd.DataFrame) -> list[str]:
    """The results' columns a score of ``reference`` reads: every candidate's source column."""
    from swarm_forage.experiments.tables import source_columns

    return source_columns(name for column in reference.columns for name in candidates(column))


def findings(reference: pd.DataFrame, policies: list[str]) -> list[Finding]:
    """The extremes of each reference column among ``policies``: the findings to test."""
    out = []
    for column in reference.columns:
        values = reference.loc[policies, column]
        out.append(Finding(column, str(values.idxmax()), True))
        out.append(Finding(column, str(values.idxmin()), False))
    return out


# --- statistics ------------------------------------------------------------------------------


def holm(p_values: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (step-down, monotone), in the input order. A NaN (no
    test could be made) counts as 1, and is ranked so: a NaN leaves the sort's order undefined."""
    p_values = [1.0 if math.isnan(p) else p for p in p_values]
    order = sorted(range(len(p_values)), key=p_values.__getitem__)
    adjusted = [1.0] * len(p_values)
    running = 0.0
    for rank, k in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[k]))
        adjusted[k] = running
    return adjusted


def one_sided_p(ours: np.ndarray, other: np.ndarray, most: bool) -> float:
    """The p-value of a one-sided Welch t-test that ``ours`` is above (``most``) or below
    ``other``; 1 with fewer than two values on a side, and without spread on either side 0 if
    strictly ahead in every set, else 1."""
    if len(ours) < 2 or len(other) < 2:
        return 1.0
    # Welch's test written out (scipy.stats.ttest_ind's formulas, equal_var=False): a score of
    # thousands of worlds makes hundreds of thousands of these, and the wrapper costs 3 ms each
    n1, n2 = len(ours), len(other)
    with np.errstate(all="ignore"):
        a, b = ours.var(ddof=1) / n1, other.var(ddof=1) / n2
        t = (ours.mean() - other.mean()) / math.sqrt(a + b) if a + b > 0 else math.nan
        df = (a + b) ** 2 / (a * a / (n1 - 1) + b * b / (n2 - 1)) if a + b > 0 else math.nan
        p = float(special.stdtr(df, -t if most else t))
    if math.isnan(p):  # no spread in either: a lead only if strictly ahead in every set
        ahead = ours.min() > other.max() if most else ours.max() < other.min()
        p = 0.0 if ahead else 1.0
    return p


def lead_holds(leader: np.ndarray, others: list[np.ndarray], most: bool, alpha: float) -> tuple:
    """Is ``leader`` above (``most``) or below every one of ``others``? Returns
    ``(held, worst adjusted p)``: one-sided Welch tests, Holm-corrected; held when the worst
    adjusted p is below ``alpha`` (a p of exactly ``alpha`` is not significant at ``alpha``)."""
    p_values = [one_sided_p(leader, other, most) for other in others]
    adjusted = holm(p_values)
    worst = max(adjusted) if adjusted else 1.0
    return worst < alpha, worst


def log_ratio(ours: float, theirs: float) -> float:
    """|log(ours / theirs)|, how far apart two positive values are; where one is not above 0
    (a reference table may hold any number), 0 if the two are equal, else infinite."""
    if ours > 0 and theirs > 0:
        return abs(math.log(ours / theirs))
    return 0.0 if ours == theirs else math.inf


# --- scoring ---------------------------------------------------------------------------------


def world_columns(runs: pd.DataFrame) -> list[str]:
    """The parameters that vary between the results' sets, other than the policy: a world is
    one combination of them. Policies' own parameters vary only with the policy, so they stay
    out unless they vary within a policy. A store's ``rulebook`` is one too: sets computed by
    other rules (kept when a sweep recomputed them) are scored apart, never mixed."""
    columns = []
    for name in [*PARAMETERS, "rulebook"]:
        if name == "policy" or name not in runs:
            continue
        per_policy = runs.groupby("policy")[name].nunique(dropna=False)
        if (per_policy > 1).any():
            columns.append(name)
    return columns


def score(
    runs: pd.DataFrame,
    reference: pd.DataFrame,
    alpha: float = ALPHA,
    settle: tuple[float, float] = SETTLE,
) -> pd.DataFrame:
    """One row per world and measurement: findings held, taus, log ratios, gauge settling."""
    if not 0 < alpha < 1:
        raise UsageError(f"--alpha {alpha} must lie in (0, 1)")
    complete = reference.dropna()
    policies = [p for p in complete.index if p in set(runs["policy"])]
    missing = [p for p in complete.index if p not in set(runs["policy"])]
    if missing:
        raise UsageError(
            f"the results have no runs of {_quoted(missing)}, which the reference lists"
        )
    if len(policies) < 2:
        raise UsageError("scoring needs at least two policies in both the results and reference")
    ways = {column: candidates(column) for column in complete.columns}
    for source in scored_columns(complete):
        if source not in runs:
            raise UsageError(f"the results have no {source!r} column")
    claims = findings(complete, policies)
    by = world_columns(runs)
    rows = []
    groups = runs.groupby(by, dropna=False, sort=True) if by else [((), runs)]
    for key, world in groups:
        key = key if isinstance(key, tuple) else (key,)
        values = dict(zip(by, key, strict=True))
        measured = sorted({n for names in ways.values() for n in names})
        baseline = world[world["policy"] == BASELINE]
        world = world[world["policy"].isin(policies)]
        per_set = _per_set(world, measured)
        baseline_sets = {**per_set, **_per_set(baseline, measured)}
        gauge = _settling(world, settle)
        for choice in itertools.product(*ways.values()):
            measure = dict(zip(ways, choice, strict=True))
            row: dict[str, Any] = {
                "world": ", ".join(f"{k}={v}" for k, v in values.items()) or "(one world)",
                **values,
                "measures": ", ".join(f"{c}={m}" for c, m in measure.items()),
                **{f"measure_{c}": m for c, m in measure.items()},
            }
            row.update(_judge(per_set, complete, policies, claims, measure, alpha))
            if BASELINE in baseline_sets and PUCKS in measure:
                row.update(beat_random(baseline_sets, policies, measure[PUCKS], alpha))
            row.update(gauge)
            rows.append(row)
    table = pd.DataFrame(rows)
    return table.sort_values(
        ["findings_held", "tau_mean", "log_ratio_median"],
        ascending=[False, False, True],
        kind="stable",
    ).reset_index(drop=True)


def _per_set(world: pd.DataFrame, metrics: list[str]) -> dict[str, pd.DataFrame]:
    from swarm_forage.experiments.tables import set_values

    return {
        policy: set_values(runs, metrics) for policy, runs in world.groupby("policy", sort=False)
    }


def _judge(
    per_set: dict[str, pd.DataFrame],
    reference: pd.DataFrame,
    policies: list[str],
    claims: list[Finding],
    measure: dict[str, str],
    alpha: float,
) -> dict[str, Any]:
    row: dict[str, Any] = {}
    held = 0
    for claim in claims:
        metric = measure[claim.column]
        leader = per_set[claim.policy][metric].to_numpy(dtype=float)
        others = [per_set[p][metric].to_numpy(dtype=float) for p in policies if p != claim.policy]
        ok, p = lead_holds(leader, others, claim.most, alpha)
        row[f"held_{claim.key}"] = ok
        row[f"p_{claim.key}"] = p
        held += ok
    row["findings_held"] = held
    row["findings"] = len(claims)
    taus, ratios = [], []
    for column, metric in measure.items():
        ours = [float(per_set[p][metric].mean()) for p in policies]
        theirs = [float(reference.loc[p, column]) for p in policies]
        tau = stats.kendalltau(ours, theirs).statistic
        row[f"tau_{column}"] = float(tau) if not math.isnan(tau) else 0.0
        taus.append(row[f"tau_{column}"])
        ratios += [log_ratio(a, b) for a, b in zip(ours, theirs, strict=True)]
        for p, value in zip(policies, ours, strict=True):
            row[f"ours_{column}_{p}"] = value
    row["tau_mean"] = float(np.mean(taus))
    row["log_ratio_median"] = float(np.median(ratios))
    row["log_ratio_worst"] = float(np.max(ratios))
    return row


def beat_random(
    per_set: dict[str, pd.DataFrame],
    learners: list[str],
    metric: str,
    alpha: float = ALPHA,
    baseline: str = BASELINE,
) -> dict[str, Any]:
    """Did every learner collect more pucks than ``baseline`` (random search)? ``per_set``:
    each policy's set values (``tables.set_values``), the baseline's among them; ``metric``:
    the pucks column's. One-sided Welch tests on the set values, Holm-corrected across the
    learners: ``beat_random_pucks``, how many are above it; ``beat_random``, whether all are;
    ``beat_random_missed``, the others."""
    learners = [p for p in learners if p != baseline]
    theirs = per_set[baseline][metric].to_numpy(dtype=float)
    p_values = [
        one_sided_p(per_set[p][metric].to_numpy(dtype=float), theirs, True) for p in learners
    ]
    beaten = [q < alpha for q in holm(p_values)]
    missed = [p for p, ok in zip(learners, beaten, strict=True) if not ok]
    return {
        "beat_random_pucks": sum(beaten),
        "beat_random_of": len(learners),
        "beat_random": not missed,
        "beat_random_missed": ", ".join(missed),
    }


def beat_random_line(row: dict[str, Any] | pd.Series) -> str:
    """The score's line on random search, for one row of ``score`` (or ``beat_random``'s)."""
    if "beat_random" not in row or pd.isna(row["beat_random"]):
        return "every learner beat random search in pucks: not scored (no random search runs)"
    of = int(row["beat_random_of"])
    above = f"{int(row['beat_random_pucks'])}/{of} above it"
    if bool(row["beat_random"]):
        return f"every learner beat random search in pucks: yes ({above})"
    missed = row["beat_random_missed"]
    return f"every learner beat random search in pucks: no ({above}; not {missed})"


def _settling(world: pd.DataFrame, settle: tuple[float, float]) -> dict[str, Any]:
    """Where each gauge-reporting policy's gauge settles: the last quarter of every set."""
    out: dict[str, Any] = {}
    if "policy_gauge" not in world:
        return out
    for policy, runs in world.groupby("policy", sort=False):
        gauge = runs["policy_gauge"].dropna()
        if gauge.empty:
            continue
        late = runs[runs["run"] > runs["run"].max() * 3 / 4]["policy_gauge"].dropna()
        low, high = np.percentile(late, [5, 95]) if len(late) else (math.nan, math.nan)
        out[f"gauge_{policy}_late_mean"] = float(late.mean())
        out[f"gauge_{policy}_late_p05"] = float(low)
        out[f"gauge_{policy}_late_p95"] = float(high)
        out[f"gauge_{policy}_settles_within"] = bool(settle[0] <= low and high <= settle[1])
    return out


def summary_lines(table: pd.DataFrame, top: int = TOP) -> list[str]:
    """The best worlds, one line each, each followed by its line on random search (indented
    by two spaces: ``beat_random_line``)."""
    lines = []
    for row in table.head(top).itertuples(index=False):
        r = row._asdict()
        taus = ", ".join(
            f"{k[4:]} {v:+.2f}" for k, v in r.items() if k.startswith("tau_") and k != "tau_mean"
        )
        lines.append(
            f"{r['findings_held']}/{r['findings']} held, tau {taus}, median |log ratio| "
            f"{r['log_ratio_median']:.2f}: {r['world']} [{r['measures']}]"
        )
        lines.append("  " + beat_random_line(r))
    return lines


def table_reading() -> dict[str, str]:
    """How Table I reads each reference column: the metric its table shows (``Metric.table``)."""
    return {m.reference: m.name for m in METRICS if m.table and m.reference}


def verdict_lines(
    runs: pd.DataFrame, reading: dict[str, str] | None = None, reference: pd.DataFrame | None = None
) -> list[str]:
    """The verdict under a reproduce's Table I: ``forage score`` of ``runs`` (one world; of
    several, the world ranked first) against the paper's table, for the table's own ``reading``
    of each column (reference column -> metric), then for the best reading where that differs,
    each with its line on random search.
    Results without every policy the paper ranks get one line saying they are not scored.
    ``reading``: Table I's own (``table_reading``) unless given; ``reference``: the paper's
    table unless given."""
    reading = table_reading() if reading is None else reading
    reference = load_reference(None) if reference is None else reference
    missing = [p for p in reference.dropna().index if p not in set(runs["policy"])]
    if missing:
        return [
            "verdict: not scored (forage score needs every policy the table ranks; "
            f"no {_quoted(missing)})"
        ]
    table = score(runs, reference)
    own = table
    for column, metric in reading.items():
        if f"measure_{column}" in own:
            own = own[own[f"measure_{column}"] == metric]
    shown = [("verdict (forage score)", own.iloc[0])] if len(own) else []
    if not shown or table.iloc[0]["measures"] != shown[0][1]["measures"]:
        shown.append(("best reading", table.iloc[0]))
    lines = []
    for label, row in shown:
        held = [c[5:] for c in row.index if c.startswith("held_") and bool(row[c])]
        taus = ", ".join(
            f"{c[4:]} {row[c]:+.2f}" for c in row.index if c.startswith("tau_") and c != "tau_mean"
        )
        lines.append(
            f"{label}, exploration read as {row.get('measure_exploration', '-')}: "
            f"{row['findings_held']}/{row['findings']} findings held; tau {taus}; "
            f"median |log(ours / paper)| {row['log_ratio_median']:.2f}"
        )
        lines.append("  held: " + (", ".join(held) or "none"))
        lines.append("  " + beat_random_line(row))
    return lines


def score_command(
    results: Path | str,
    against: Path | str | None = None,
    out: Path | None = None,
    alpha: float = ALPHA,
    settle: tuple[float, float] = SETTLE,
) -> tuple[pd.DataFrame, Path]:
    """Score ``results`` against a published table and write ``scores.csv``."""
    from swarm_forage.experiments.output import prepare_out, write_atomic

    reference = load_reference(against)  # first: it says which metric columns are read
    runs = load_results(results, scored_columns(reference))
    table = score(runs, reference, alpha=alpha, settle=settle)
    folder = prepare_out(out or (Path(results) if Path(results).is_dir() else Path.cwd()))
    write_atomic(folder / "scores.csv", lambda p: table.to_csv(p, index=False))
    return table, folder / "scores.csv"
