"""``forage export`` round-trips what the store holds: every column of every stored run, per run
and per set, whatever the sweep, the order its tasks were stored in, or how many are stored.

Properties (Hypothesis): a sweep file is drawn (a grid over parameters of every kind, seeds,
the metrics it shows), any part of its tasks is stored in any order with drawn metric values,
and the export is compared with those rows, column by column and cell by cell. The expected
per-set summary is computed here from the rows, not by the code that exports it.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
import pandas as pd
from hypothesis import assume, given, note
from hypothesis import strategies as st
from scipy import stats

from swarm_forage.agents.policies import PAPER_POLICIES
from swarm_forage.experiments.store import now
from swarm_forage.experiments.sweeps import export_frame, open_store, task_info
from swarm_forage.experiments.sweepspec import SpecError, SweepSpec, parse_spec
from swarm_forage.experiments.tables import metric_columns, param_columns, run_columns, tidy_runs
from swarm_forage.model.jit import SOURCE_DIGEST, digest_label
from swarm_forage.model.metrics import METRICS, SET_METRICS
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from tests.conftest import budget
from tests.test_properties import values

#: parameters a drawn sweep varies: of every kind a column holds (text, bool, int, float, and
#: optional ones that may be empty)
VARIED = ("policy", "global_t", "move_steps", "alpha", "gamma", "beta", "epsilon", "penalty_home")


@st.composite
def sweeps(draw) -> SweepSpec:
    names = draw(st.lists(st.sampled_from(VARIED), max_size=2, unique=True))
    vary = {}
    for name in names:
        if name == "policy":
            strategy = st.sampled_from(PAPER_POLICIES)
        else:  # a sweep file has no None: an optional one is varied over numbers (else empty)
            strategy = values(PARAMETERS[name]).filter(lambda v: v is not None)
        vary[name] = draw(st.lists(strategy, min_size=1, max_size=2, unique=True))
    known = [*(m.name for m in METRICS), *(m.name for m in SET_METRICS)]
    metrics = draw(st.none() | st.lists(st.sampled_from(known), min_size=1, unique=True))
    seeds = draw(st.lists(st.integers(0, 2**63 - 1), min_size=1, max_size=3, unique=True))
    sweep: dict[str, Any] = {"name": "export-property", "seeds": seeds}
    if metrics is not None:
        sweep["metrics"] = metrics
    runs = draw(st.integers(1, 3))
    try:
        spec = parse_spec({"sweep": sweep, "fixed": {"runs": runs}, "vary": vary})
        spec.plan()
    except SpecError:  # a combination the scenario rejects: not a sweep
        assume(False)
    note(spec.to_toml())
    return spec


def metric_values(draw, n: int, gauge: bool) -> pd.DataFrame:
    """A set's per-run metrics, as the drivers give them: counts, shares, sums, and the gauge
    if its policy reports one (``gauge``), else none."""
    frame = {"run": np.arange(1, n + 1)}
    for metric in METRICS:
        if metric.integer:
            cells = st.integers(0, 10**6)
        elif metric.fraction:
            cells = st.floats(0, 1)
        elif metric.name == "policy_gauge":
            cells = st.floats(-1e6, 1e6) if gauge else st.none()
        else:
            cells = st.floats(-1e9, 1e9)
        column = draw(st.lists(cells, min_size=n, max_size=n))
        frame[metric.name] = np.array(
            [math.nan if v is None else v for v in column],
            dtype=np.int64 if metric.integer else float,
        )
    return pd.DataFrame(frame)


def cell(value: Any) -> tuple[str, Any]:
    """A cell as the CSV writes it: its kind and value (empty for None and NaN)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ("empty", None)
    if isinstance(value, bool | np.bool_):
        return ("bool", bool(value))
    if isinstance(value, int | np.integer):
        return ("int", int(value))
    if isinstance(value, float | np.floating):
        return ("float", float(value))
    return ("text", value)


def same_cells(got: pd.DataFrame, want: pd.DataFrame) -> None:
    assert list(got.columns) == list(want.columns)
    assert len(got) == len(want)
    for column in want.columns:
        mine = [cell(v) for v in got[column].tolist()]
        theirs = [cell(v) for v in want[column].tolist()]
        assert mine == theirs, column


@budget(40)
@given(spec=sweeps(), data=st.data())
def test_export_round_trips_every_stored_column_per_run_and_per_set(tmp_path_factory, spec, data):
    planned = spec.plan()
    # any part of the sweep stored, in any order (a sweep stopped anywhere, Dask's order)
    stored = data.draw(st.lists(st.sampled_from(planned), min_size=1, unique_by=lambda p: p.key))
    out = tmp_path_factory.mktemp("export")
    store = open_store(out, spec, "kernel", spec.to_toml(), force=False)
    rows, gauges = {}, {}
    try:
        for p in stored:
            task = p.task
            policy = task.params["policy"]  # whether a policy reports a gauge: drawn once
            gauge = gauges.setdefault(policy, data.draw(st.booleans(), label=f"{policy} gauge"))
            frame = metric_values(data.draw, task.params["runs"], gauge)
            scenario = ForagingScenario(**task.params)
            table = tidy_runs(scenario, frame, task.set_index, task.seed, "kernel", task.labels)
            result = {"rows": table, "host": "a-host", "started": now(), "finished": now()}
            result["rulebook"] = SOURCE_DIGEST
            assert store.add(task_info(p, result, spec.digest), table)
            rows[p.key] = (p, table)
    finally:
        store.close()

    # per run: every run column (less the metrics the sweep file leaves out), then the labels,
    # in the sweep's grid order: combination, seed, run
    order = sorted(
        rows.values(), key=lambda pt: (pt[0].combination, pt[0].task.set_index, pt[0].key)
    )
    want = pd.concat([t for _, t in order], ignore_index=True).assign(rulebook=SOURCE_DIGEST)
    # a set metric (explored_states_set) has no per-run value: per run, its source is shown
    sources = {m.name: m.source for m in SET_METRICS}
    wanted = {sources.get(m, m) for m in spec.metrics}
    shown = [m for m in metric_columns() if m in wanted]
    columns = [c for c in run_columns() if c not in metric_columns() or c in shown]
    want = want[[*columns, "sweep", "task", "rulebook"]]
    same_cells(export_frame(out), want)

    # per set: one row per combination, its parameters, and each metric's mean and 95% CI
    got = export_frame(out, per="set")
    expected = []
    for combination in sorted({p.combination for p, _ in rows.values()}):
        sets = [t for p, t in order if p.combination == combination]
        runs = pd.concat(sets, ignore_index=True)
        first = runs.iloc[0]
        row = {"sweep": spec.name, "policy": first["policy"], "engine": "kernel"}
        row["rulebook"] = SOURCE_DIGEST
        row |= {name: first[name] for name in param_columns()}
        row |= {"sets": len(sets), "n_runs": len(runs)}
        for metric in spec.metrics:
            set_metric = next((m for m in SET_METRICS if m.name == metric), None)
            if set_metric is None:
                per_set = [t[metric].mean() for t in sets]
                mean = runs[metric].mean()
            else:  # a set's value is its source's at the set's last run
                per_set = [t.sort_values("run")[set_metric.source].iloc[-1] for t in sets]
                mean = float(np.mean(per_set))
            row[f"{metric}_mean"] = mean
            row[f"{metric}_ci95"] = ci95(per_set)
        expected.append(row)
    want = pd.DataFrame(expected)
    assert list(got.columns) == list(want.columns)
    summary = [c for c in want.columns if c.endswith(("_mean", "_ci95"))]
    same_cells(got.drop(columns=summary), want.drop(columns=summary))
    for column in summary:  # the same numbers, up to the order of a sum's terms
        mine, theirs = got[column].to_numpy(float), want[column].to_numpy(float)
        np.testing.assert_allclose(mine, theirs, rtol=1e-9, err_msg=column)


def ci95(values: list[float]) -> float:
    """Half-width of the Student-t 95% interval of the mean of ``values``; NaN below two."""
    values = [v for v in values if not math.isnan(v)]
    if len(values) < 2:
        return math.nan
    sd = float(np.std(values, ddof=1))
    return float(stats.t.ppf(0.975, len(values) - 1) * sd / math.sqrt(len(values)))


@given(st.sampled_from("0123456789e"), st.text("0123456789", min_size=11, max_size=39))
def test_a_rulebook_digest_is_text_to_a_csv_reader_even_when_its_hex_looks_like_a_number(
    first: str, rest: str
) -> None:
    """The rulebook column of an export holds the digest of the compiled rules. A bare hex
    digest of digits and an "e" (``52547266e349``) is a number to pandas (inf here) and to R or
    a spreadsheet; the label keeps it the text it is, whatever the hash."""
    hexdigest = (first + rest).ljust(40, "0")
    label = digest_label(hexdigest)
    read = pd.read_csv(io.StringIO(f"rulebook,n\n{label},1\n{label},2\n"))
    assert read["rulebook"].tolist() == [label, label]
    assert label[1:] == hexdigest[:11]  # the digest's own digits, a letter ahead
    assert digest_label(SOURCE_DIGEST[1:]) == SOURCE_DIGEST  # this code's digest is one
