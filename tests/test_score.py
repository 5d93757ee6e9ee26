"""forage score: known verdicts, taus and errors on a tiny hand-made results folder."""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from scipy import stats

from swarm_forage.cli import main
from swarm_forage.errors import UsageError
from swarm_forage.experiments.score import (
    beat_random,
    beat_random_line,
    candidates,
    holm,
    lead_holds,
    load_reference,
    log_ratio,
    one_sided_p,
    score,
    world_columns,
)
from swarm_forage.model.metrics import METRICS, SET_METRICS, metric_names
from tests.conftest import budget, read_at_run_time
from tests.test_sweeps import one_line_error

# Reference: A collects most pucks, C fewest; A collides most, C least.
REFERENCE = "policy,pucks_home,collisions\nA,10,8\nB,5,4\nC,2.5,2\nR,,\n"

# Five sets of one run each per policy: a set's mean is its one value.
OURS = {
    "A": {"pucks_home": [10.0, 10.2, 9.8, 10.1, 9.9], "collisions": [8.0, 8.2, 7.8, 8.1, 7.9]},
    # ours rank pucks A > C > B (the reference: A > B > C), so C is not fewest: tau 1/3
    "B": {"pucks_home": [2.5, 2.6, 2.4, 2.5, 2.5], "collisions": [2.4, 2.9, 1.7, 2.6, 1.9]},
    # C collides least on average (2.0 against B's 2.3), but within noise: not held
    "C": {"pucks_home": [5.0, 5.1, 4.9, 5.2, 4.8], "collisions": [2.0, 2.5, 1.5, 2.2, 1.8]},
}


def runs_frame(**params) -> pd.DataFrame:
    rows = []
    for policy, metrics in OURS.items():
        for k in range(5):
            rows.append(
                {
                    "policy": policy,
                    "set": k + 1,
                    "seed": 100 + k,
                    "run": 1,
                    **params,
                    **{m: v[k] for m, v in metrics.items()},
                }
            )
    return pd.DataFrame(rows)


@pytest.fixture
def reference(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text(REFERENCE)
    return load_reference(path)


def test_known_verdicts_taus_and_log_ratios(reference):
    table = score(runs_frame(), reference)
    assert len(table) == 1
    row = table.iloc[0]
    assert row["held_A_most_pucks_home"] and row["held_A_most_collisions"]
    assert not row["held_C_fewest_pucks_home"]  # B has fewer
    assert not row["held_C_fewest_collisions"]  # the lowest mean, but a lead within noise
    assert 0.05 < row["p_C_fewest_collisions"] < 1
    assert row["findings_held"] == 2 and row["findings"] == 4
    assert row["tau_pucks_home"] == pytest.approx(1 / 3)  # pairs AB, AC agree; BC does not
    assert row["tau_collisions"] == pytest.approx(1.0)
    means = {p: np.mean(OURS[p]["collisions"]) for p in OURS}
    expected = [abs(math.log(means[p] / r)) for p, r in zip("ABC", (8, 4, 2), strict=True)]
    expected += [
        abs(math.log(np.mean(OURS[p]["pucks_home"]) / r))
        for p, r in zip("ABC", (10, 5, 2.5), strict=True)
    ]
    assert row["log_ratio_median"] == pytest.approx(np.median(expected))
    assert row["log_ratio_worst"] == pytest.approx(max(expected))


@pytest.mark.parametrize(
    ("ours", "theirs", "expected"),
    [
        (4.0, 2.0, math.log(2)),
        (2.0, 4.0, math.log(2)),
        (0.5, 0.25, math.log(2)),  # below 1 too
        (0.25, 0.5, math.log(2)),
        (0.0, 0.0, 0.0),  # both none: no distance
        (-1.0, -1.0, 0.0),
        (3.0, 0.0, math.inf),  # no ratio to a value not above 0, unless the two are equal
        (0.0, 3.0, math.inf),
        (3.0, -3.0, math.inf),  # a reference table may hold a negative number
        (-3.0, 3.0, math.inf),
        (-2.0, -4.0, math.inf),
    ],
)
def test_the_log_ratio_is_the_distance_of_two_positive_values_else_0_or_infinite(
    ours, theirs, expected
):
    assert log_ratio(ours, theirs) == pytest.approx(expected)


def test_worlds_are_the_combinations_of_varied_parameters(reference):
    one = runs_frame(move_steps=1)
    two = runs_frame(move_steps=8)
    two.loc[two["policy"] == "B", "pucks_home"] += 10  # in this world B leads on pucks
    table = score(pd.concat([one, two]), reference)
    assert sorted(table["world"]) == ["move_steps=1", "move_steps=8"]
    by_world = table.set_index("world")
    assert by_world.loc["move_steps=1", "held_A_most_pucks_home"]
    assert not by_world.loc["move_steps=8", "held_A_most_pucks_home"]
    assert table["world"].iloc[0] == "move_steps=1"  # ranked first: more findings held


def test_worlds_that_hold_the_same_findings_as_well_rank_the_nearer_to_the_paper_first(reference):
    """Ties on findings held and mean tau go to the smaller median |log(ours / paper)|."""
    near = runs_frame(move_steps=8)
    far = runs_frame(move_steps=1)  # twice ours everywhere: the same ranks, the same t values
    far[["pucks_home", "collisions"]] *= 2
    table = score(pd.concat([far, near]), reference)
    assert table["findings_held"].nunique() == 1 and table["tau_mean"].nunique() == 1
    assert table["world"].tolist() == ["move_steps=8", "move_steps=1"]
    assert table["log_ratio_median"].is_monotonic_increasing


@pytest.mark.parametrize(
    ("name", "low", "high"),
    [("alpha", 0.1, 0.5), ("robots", 3, 5), ("steps_per_run", 100, 300), ("rulebook", "a", "b")],
)
def test_any_parameter_varied_between_sets_makes_worlds_whatever_its_name(
    reference, name, low, high
):
    """world_columns: every parameter (and the rulebook) that varies within a policy, those
    whose names sort after ``policy`` too; the policy itself is never one."""
    runs = pd.concat([runs_frame(**{name: low}), runs_frame(**{name: high})])
    assert world_columns(runs) == [name]
    assert sorted(score(runs, reference)["world"]) == [f"{name}={low}", f"{name}={high}"]


def test_holm_adjusts_step_down():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.6, 0.2, 0.7]) == pytest.approx([1.0, 0.6, 1.0])  # 2 x 0.6 is capped at 1


@given(st.lists(st.floats(0.0, 1.0) | st.just(math.nan), min_size=1, max_size=12))
@example([0.25, math.nan, 0.0])  # found by it: a NaN left the sort's order undefined
def test_holm_keeps_each_p_value_between_itself_and_1_and_the_order(p_values):
    adjusted = holm(p_values)
    raw = [1.0 if math.isnan(p) else p for p in p_values]  # no test: no evidence
    assert all(p <= a <= 1.0 for p, a in zip(raw, adjusted, strict=True))
    for i, j in itertools.permutations(range(len(raw)), 2):
        if raw[i] < raw[j]:
            assert adjusted[i] <= adjusted[j]


def test_a_lead_holds_when_its_worst_adjusted_p_is_below_alpha_not_at_it(monkeypatch):
    from swarm_forage.experiments import score as scoring

    many = np.arange(5.0)
    for p, held in ((0.025, True), (0.05, False)):  # Holm over one comparison: p itself
        monkeypatch.setattr(scoring, "one_sided_p", lambda leader, other, most, p=p: p)
        assert lead_holds(many, [many], most=True, alpha=0.05) == (held, p)
    monkeypatch.setattr(scoring, "one_sided_p", lambda leader, other, most: 0.02)
    assert lead_holds(many, [many, many], most=True, alpha=0.05) == (True, 0.04)  # 2 x 0.02
    assert lead_holds(many, [many, many], most=True, alpha=0.04) == (False, 0.04)


def test_a_lead_needs_two_runs_on_each_side():
    """One run is no evidence: however far ahead it is, it holds no lead, and a rival with a
    single run cannot be beaten either."""
    many, one = np.array([10.0, 11.0, 12.0]), np.array([99.0])
    assert lead_holds(one, [many], most=True, alpha=0.05) == (False, 1.0)
    assert lead_holds(many, [np.array([0.0])], most=True, alpha=0.05) == (False, 1.0)
    assert lead_holds(many, [many - 5], most=True, alpha=0.05)[0]  # two real samples: a lead


def test_a_folder_without_results_says_so(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["score", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds no results (runs.csv or sweep.sqlite)" in err[0], err


@pytest.mark.parametrize(
    ("reference_text", "message"),
    [
        ("policy,pucks_home,wibble\nA,1,2\nB,2,1\nC,3,3\n", "'wibble' is not a metric"),
        ("policy,pucks_home\nA,1\nB,2\nD,3\n", "no runs of 'D'"),
        # every policy the results lack, in one line: one fix for them all
        ("policy,pucks_home\nA,1\nB,2\nD,3\nE,4\n", "no runs of 'D', 'E', which"),
        ("pucks_home\n1\n2\n", "has no 'policy' column"),
        ("policy\nA\nB\n", "has no columns to compare"),
        ("policy,pucks_home\nA,many\nB,2\n", "is not numeric"),
        # found by the fuzzer: a duplicated row made every lookup a Series (a traceback)
        ("policy,pucks_home,collisions\nA,1,8\nA,4,5\n", "lists policy 'A' twice"),
        (
            "policy,pucks_home,collisions\nA,1,8\n,4,5\n",
            "have a row without a policy, at line 3 (data row 2)",
        ),
    ],
)
def test_bad_reference_tables_get_one_line_and_exit_code_2(
    tmp_path, capsys, reference_text, message
):
    runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    (tmp_path / "ref.csv").write_text(reference_text)
    assert main(["score", str(tmp_path), "--against", str(tmp_path / "ref.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_reference_table_that_is_not_there_is_one_line_naming_it(tmp_path, capsys):
    runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    missing = tmp_path / "nowhere.csv"
    args = ["score", str(tmp_path), "--against", str(missing)]
    one_line_error(capsys, args, f"reference table {missing} not found")


@pytest.mark.parametrize("alpha", ["0", "1", "-0.5", "1.5"])
def test_a_significance_level_outside_0_to_1_is_one_line(tmp_path, capsys, alpha):
    runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    (tmp_path / "ref.csv").write_text(REFERENCE)
    args = ["score", str(tmp_path), "--against", str(tmp_path / "ref.csv"), "--alpha", alpha]
    one_line_error(capsys, args, f"--alpha {float(alpha)} must lie in (0, 1)")


def test_score_refuses_runs_without_a_column_the_reference_is_read_through(reference):
    """The library's own check (the CLI's reading of runs.csv refuses such a file earlier)."""
    with pytest.raises(UsageError, match="the results have no 'collisions' column"):
        score(runs_frame().drop(columns="collisions"), reference)


def test_results_without_several_columns_are_refused_naming_each(tmp_path):
    """One line names every column the results lack, ids and metrics alike: one fix for all."""
    from swarm_forage.experiments.score import load_results

    path = tmp_path / "runs.csv"
    runs_frame().drop(columns=["seed", "policy"]).to_csv(path, index=False)
    with pytest.raises(UsageError, match=r"the results have no 'policy', 'seed' columns$"):
        load_results(path)
    runs_frame().drop(columns=["collisions", "pucks_home"]).to_csv(path, index=False)
    with pytest.raises(UsageError, match=r"no 'pucks_home', 'collisions' columns$"):
        load_results(path, ["pucks_home", "collisions"])
    runs_frame().drop(columns=["collisions"]).to_csv(path, index=False)
    with pytest.raises(UsageError, match=r"no 'collisions' column$"):
        load_results(path, ["pucks_home", "collisions"])


def test_a_reference_column_named_as_a_metric_of_no_declared_reference_reads_that_metric():
    references = {m.reference for m in (*METRICS, *SET_METRICS) if m.reference}
    plain = [name for name in metric_names() if name not in references]
    assert plain  # e.g. steps, reward: no reference column of the paper's measures them
    for name in plain:
        assert candidates(name) == [name]
    assert candidates("pucks_home") == [m.name for m in METRICS if m.reference == "pucks_home"]


def test_malformed_results_get_one_line_and_exit_code_2(tmp_path, capsys):
    bad = tmp_path / "runs.csv"
    bad.write_bytes(b"\x00\xff\xfe garbage\n\x00,,\n")
    assert main(["score", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    bad.write_text("policy,set\nA,1\n")
    assert main(["score", str(bad)]) == 2
    assert "no 'seed', 'run' columns" in capsys.readouterr().err
    runs = runs_frame()
    runs.loc[3, "policy"] = None  # found by the fuzzer: a traceback (KeyError 'nan')
    runs.to_csv(bad, index=False)
    assert main(["score", str(bad)]) == 2
    assert "have a row without a policy, at line 5 (data row 4)" in capsys.readouterr().err


@pytest.mark.parametrize("settle", ["x", "1", "1,2,3", "1,two"])
def test_a_settle_that_is_not_two_numbers_is_refused_in_one_line(tmp_path, capsys, settle):
    runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    args = ["score", str(tmp_path), "--settle", settle]
    one_line_error(capsys, args, f"--settle {settle!r} must be two numbers LOW,HIGH")
    assert not (tmp_path / "scores.csv").exists()


def test_two_policies_are_enough_to_score_and_one_is_refused(tmp_path):
    two = tmp_path / "two.csv"
    two.write_text("policy,pucks_home,collisions\nA,10,8\nC,2.5,2\n")
    runs = runs_frame()
    table = score(runs[runs["policy"] != "B"], load_reference(two))
    assert table["held_A_most_pucks_home"].iloc[0]  # A leads C, as the reference says
    one = tmp_path / "one.csv"
    one.write_text("policy,pucks_home,collisions\nA,10,8\n")
    with pytest.raises(UsageError, match=r"^scoring needs at least two policies in both"):
        score(runs, load_reference(one))


def test_score_writes_scores_csv_and_prints_the_best(tmp_path, capsys):
    runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    (tmp_path / "ref.csv").write_text(REFERENCE)
    assert main(["score", str(tmp_path), "--against", str(tmp_path / "ref.csv")]) == 0
    table = pd.read_csv(tmp_path / "scores.csv")
    assert table["findings_held"].iloc[0] == 2
    assert "2/4 held" in capsys.readouterr().out


def with_random_search(pucks: list[float]) -> pd.DataFrame:
    """``runs_frame`` with random search's five sets beside the learners (not in the reference)."""
    frame = runs_frame()
    rows = [
        {
            "policy": "random",
            "set": k + 1,
            "seed": 200 + k,
            "run": 1,
            "pucks_home": v,
            "collisions": 9.0,
        }
        for k, v in enumerate(pucks)
    ]
    return pd.concat([frame, pd.DataFrame(rows)], ignore_index=True)


def test_the_score_says_whether_every_learner_beat_random_search_in_pucks(reference):
    # random's 3.0 +- 0.2: A (10) and C (5) are above it, B (2.5) below it
    row = score(with_random_search([3.0, 3.2, 2.8, 3.1, 2.9]), reference).iloc[0]
    assert (row["beat_random_pucks"], row["beat_random_of"]) == (2, 3)
    assert not row["beat_random"] and row["beat_random_missed"] == "B"
    assert beat_random_line(row) == (
        "every learner beat random search in pucks: no (2/3 above it; not B)"
    )
    # random's 1.0: all three above it; random search is never one of the learners
    row = score(with_random_search([1.0, 1.1, 0.9, 1.0, 1.0]), reference).iloc[0]
    assert row["beat_random"] and row["beat_random_pucks"] == 3 == row["beat_random_of"]
    assert beat_random_line(row) == "every learner beat random search in pucks: yes (3/3 above it)"
    # within noise of random (B's 2.5 against 2.4 +- 0.6): not beaten
    row = score(with_random_search([2.4, 3.0, 1.8, 2.9, 1.9]), reference).iloc[0]
    assert row["beat_random_missed"] == "B"
    # no random search in the results: the line says so, the table has no verdict
    table = score(runs_frame(), reference)
    assert "beat_random" not in table
    assert beat_random_line(table.iloc[0]).endswith("not scored (no random search runs)")


def test_beating_random_search_is_holm_corrected_across_the_learners(tmp_path):
    base = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    sets = {
        "random": pd.DataFrame({"pucks_home": base}),
        "X": pd.DataFrame({"pucks_home": (base + 2.0)[[1, 0, 2, 4, 3]]}),  # p = 0.040 alone
        "Y": pd.DataFrame({"pucks_home": (base + 2.2)[[1, 0, 2, 4, 3]]}),  # p = 0.029 alone
    }
    alone = beat_random(sets, ["X"], "pucks_home")
    assert alone["beat_random"] and alone["beat_random_pucks"] == 1
    both = beat_random(sets, ["X", "Y", "random"], "pucks_home")  # random is no learner
    assert (both["beat_random_pucks"], both["beat_random_of"]) == (0, 2)
    assert both["beat_random_missed"] == "X, Y"
    # random search in the reference too: scored for the findings, never its own rival
    path = tmp_path / "ref.csv"
    path.write_text(REFERENCE.replace("R,,", "random,1,9"))
    row = score(with_random_search([1.0, 1.1, 0.9, 1.0, 1.0]), load_reference(path)).iloc[0]
    assert row["beat_random"] and row["beat_random_of"] == 3


def test_forage_score_prints_the_line_on_random_search(tmp_path, capsys):
    with_random_search([1.0, 1.1, 0.9, 1.0, 1.0]).to_csv(tmp_path / "runs.csv", index=False)
    (tmp_path / "ref.csv").write_text(REFERENCE)
    assert main(["score", str(tmp_path), "--against", str(tmp_path / "ref.csv")]) == 0
    out = capsys.readouterr().out.splitlines()
    at = next(k for k, line in enumerate(out) if "2/4 held" in line)
    assert out[at + 1] == "    every learner beat random search in pucks: yes (3/3 above it)"


# --- damaged results files (issue 20): one line naming the file, column and row; exit code 2 ---


def score_lines(capsys, folder) -> tuple[int, list[str]]:
    code = main(["score", str(folder), "--against", str(folder / "ref.csv")])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.err.strip().splitlines()


def damaged(tmp_path: Path, edit) -> Path:
    """A results folder whose runs.csv is the sound one with ``edit`` applied to its lines
    (no lines: an empty file, 0 bytes)."""
    lines = edit(runs_frame().to_csv(index=False).splitlines())
    (tmp_path / "runs.csv").write_text("".join(line + "\n" for line in lines))
    (tmp_path / "ref.csv").write_text(REFERENCE)
    return tmp_path


def set_cell(lines: list[str], line: int, column: str, value: str) -> list[str]:
    """``lines`` with the cell of ``column`` on (1-based) ``line`` replaced by ``value``."""
    at = lines[0].split(",").index(column)
    cells = lines[line - 1].split(",")
    cells[at] = value
    return [*lines[: line - 1], ",".join(cells), *lines[line:]]


@pytest.mark.parametrize(
    ("column", "value", "says"),
    [
        ("collisions", "x", ": 'x' is not a number"),  # the hand-edited file
        ("collisions", "", " is empty"),  # a cell lost
        ("pucks_home", "inf", " is infinite (inf)"),
        ("pucks_home", "1e309", " is infinite (inf)"),  # too large for a float
        ("collisions", "-inf", " is infinite (-inf)"),
        ("run", "two", ": 'two' is not a number"),  # the identifiers a set is grouped by
        ("seed", "", " is empty"),
    ],
)
def test_a_damaged_metric_cell_is_one_line_naming_file_column_and_row(
    tmp_path, capsys, column, value, says
):
    folder = damaged(tmp_path, lambda lines: set_cell(lines, 8, column, value))
    code, err = score_lines(capsys, folder)
    assert code == 2
    assert err == [
        f"forage score: error: {folder / 'runs.csv'}: line 8 (data row 7), column {column!r}{says}"
    ]


def test_the_line_of_a_damaged_cell_is_named_in_a_long_file_too(tmp_path, capsys):
    """A results file of 300 rows, more than CPython keeps one int object for (256): the
    damaged cell's line is named as in a short one."""

    def edit(lines):
        body = lines[1:] * 20  # 15 rows, 20 times
        return set_cell([lines[0], *body], 290, "collisions", "x")

    code, err = score_lines(capsys, damaged(tmp_path, edit))
    assert code == 2 and len(err) == 1
    assert err[0].endswith("line 290 (data row 289), column 'collisions': 'x' is not a number")


@pytest.mark.parametrize("blank", ["", "   ", "\t "], ids=["empty", "spaces", "tab"])
def test_the_line_of_a_damaged_cell_counts_blank_lines_and_the_first_bad_row_is_named(
    tmp_path, capsys, blank
):
    """Blank lines (empty, or only spaces and tabs, which read_csv skips too) count."""

    def edit(lines):
        lines = set_cell(set_cell(lines, 12, "collisions", "x"), 9, "pucks_home", "")
        return [lines[0], blank, *lines[1:5], blank, *lines[5:]]  # +2 lines before line 9

    code, err = score_lines(capsys, damaged(tmp_path, edit))
    assert code == 2 and len(err) == 1
    assert err[0].endswith("line 11 (data row 8), column 'pucks_home' is empty"), err


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        (lambda lines: [line.rsplit(",", 1)[0] for line in lines], "have no 'collisions' column"),
        (lambda lines: [line.split(",", 1)[1] for line in lines], "have no 'policy' column"),
        (lambda lines: [], "the file is empty (not even a header)"),
        (lambda lines: lines[:1], "the results hold no runs"),
        (lambda lines: [lines[0], lines[1] + ",7", *lines[2:]], "more cells than the header"),
    ],
    ids=["missing metric column", "missing id column", "empty", "header only", "extra cell"],
)
def test_a_file_without_a_column_or_runs_is_one_line(tmp_path, capsys, edit, says):
    folder = damaged(tmp_path, edit)
    code, err = score_lines(capsys, folder)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("forage score: error: ") and says in err[0], err
    assert str(folder / "runs.csv") in err[0]
    assert not (folder / "scores.csv").exists()


def test_a_csv_reader_error_is_refused_by_its_summary_line(tmp_path, capsys, monkeypatch):
    """A reader's error whose message runs over several lines (the summary first, then
    detail) is refused in one line: the file and the summary."""
    import swarm_forage.experiments.score as scoring

    folder = damaged(tmp_path, lambda lines: lines)

    def fails(*args, **kwargs):
        raise pd.errors.ParserError("Error tokenizing data.\nC error: EOF inside string")

    monkeypatch.setattr(scoring.pd, "read_csv", fails)
    code, err = score_lines(capsys, folder)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("forage score: error: cannot read "), err
    assert err[0].endswith(".csv: Error tokenizing data."), err  # the first file it reads


def test_an_empty_policy_gauge_is_no_damage(tmp_path, capsys):
    # policy_gauge is empty for every policy that reports no gauge (forage run writes it so)
    runs = runs_frame().assign(policy_gauge=float("nan"))
    runs.to_csv(tmp_path / "runs.csv", index=False)
    (tmp_path / "ref.csv").write_text(REFERENCE)
    code, err = score_lines(capsys, tmp_path)
    assert code == 0, err


# --- each reference column is read through its declared mapping (Metric.reference) -----------

#: metrics a drawn mapping may give a reference column: per-run ones and a set metric (the
#: value of its source at a set's last run)
MAPPABLE = ("pucks_home", "collisions", "explored_states", "reward", "explored_area_set")
POLICIES = ("A", "B", "C")


@contextlib.contextmanager
def declared(mapping: dict[str, str]) -> Iterator[None]:
    """The metrics' declared reference columns as ``mapping`` (metric -> column) says, for
    the time of the block; every other metric compares with no column."""
    saved = list(METRICS), list(SET_METRICS)
    for table in (METRICS, SET_METRICS):
        table[:] = [dataclasses.replace(m, reference=mapping.get(m.name, "")) for m in table]
    try:
        yield
    finally:
        METRICS[:], SET_METRICS[:] = saved


#: reference column names: none of them a metric's, nor a column a metric declares today
names = st.from_regex(r"\A[A-Za-z][A-Za-z0-9 _%()-]{0,14}\Z").filter(
    lambda n: (
        n.strip() == n
        and n.lower() not in {"policy", *metric_names(), *(m.reference for m in METRICS)}
    )
)


@st.composite
def mappings(draw) -> dict[str, str]:
    """Which reference column each mapped metric measures: one to three columns, each
    measured by one metric or more (as ``exploration`` is by six)."""
    columns = draw(st.lists(names, min_size=1, max_size=3, unique_by=str.lower))
    metrics = draw(st.permutations(MAPPABLE))[: draw(st.integers(len(columns), len(MAPPABLE)))]
    mapping = dict(zip(metrics, columns, strict=False))  # every column gets one metric
    for metric in metrics[len(columns) :]:
        mapping[metric] = draw(st.sampled_from(columns))
    return mapping


@budget(30)
@given(mapping=mappings(), data=st.data())
def test_score_reads_each_reference_column_through_its_declared_metrics(
    tmp_path_factory, mapping, data
):
    """``forage score`` on a reference table whose column names are no metric's: each column
    is measured by each metric declared for it (one scored row per way of measuring), and
    our value for it is that metric's, never another's."""
    columns = list(dict.fromkeys(mapping.values()))
    sources = {m.name: m.source for m in SET_METRICS}
    numbers = st.floats(0, 100, allow_subnormal=False)
    rows = []
    for policy in POLICIES:
        for k in range(3):  # three sets of two runs
            for run in (1, 2):
                row = {"policy": policy, "set": k + 1, "seed": 100 + k, "run": run}
                for metric in mapping:
                    row[sources.get(metric, metric)] = data.draw(numbers)
                rows.append(row)
    runs = pd.DataFrame(rows)
    reference = pd.DataFrame(
        {
            "policy": POLICIES,
            **{c: data.draw(st.lists(numbers, min_size=3, max_size=3)) for c in columns},
        }
    )
    folder = tmp_path_factory.mktemp("score")
    runs.to_csv(folder / "runs.csv", index=False)
    reference.to_csv(folder / "ref.csv", index=False)
    with declared(mapping):
        assert main(["score", str(folder), "--against", str(folder / "ref.csv")]) == 0
    table = pd.read_csv(folder / "scores.csv")

    ways = [[m for m in mapping if mapping[m] == c] for c in columns]
    measured = {tuple(row[f"measure_{c}"] for c in columns) for _, row in table.iterrows()}
    assert len(table) == len(measured) == math.prod(len(w) for w in ways)
    assert measured == set(itertools.product(*ways))
    for _, row in table.iterrows():
        for column in columns:
            metric = row[f"measure_{column}"]
            ours = [of(runs[runs["policy"] == p], metric) for p in POLICIES]
            got = [row[f"ours_{column}_{p}"] for p in POLICIES]
            assert got == pytest.approx(ours, rel=1e-12, abs=1e-12), (column, metric)
            tau = stats.kendalltau(ours, reference[column]).statistic
            assert row[f"tau_{column}"] == pytest.approx(0.0 if math.isnan(tau) else tau)


def of(runs: pd.DataFrame, metric: str) -> float:
    """A policy's value of ``metric``: the mean over its sets of each set's value."""
    source = {m.name: m.source for m in SET_METRICS}.get(metric)
    if source is None:
        return float(runs.groupby("set")[metric].mean().mean())
    return float(runs.sort_values("run").groupby("set")[source].last().mean())


def test_the_verdict_shows_the_best_reading_only_where_it_is_not_the_tables_own(tmp_path):
    """Of several readings of a column (exploration: six metrics), the verdict shows the
    table's own, then the best one only if that is another."""
    from swarm_forage.experiments.score import verdict_lines

    path = tmp_path / "ref.csv"
    path.write_text(
        REFERENCE.replace(",collisions\n", ",collisions,exploration\n")
        .replace("A,10,8\n", "A,10,8,30\n")
        .replace("B,5,4\n", "B,5,4,20\n")
        .replace("C,2.5,2\n", "C,2.5,2,10\n")
        .replace("R,,\n", "R,,,\n")
    )
    reference = load_reference(path)
    runs = runs_frame()
    rank = {"A": 3.0, "B": 2.0, "C": 1.0}  # explored area ranks the policies as the paper
    runs["explored_area"] = runs["policy"].map(rank) + 0.01 * runs["set"]
    for name in ("explored_states", "explored_states_cumulative", "explored_area_cumulative"):
        runs[name] = 4.0 - runs["explored_area"]  # these the other way round
    best = score(runs, reference).iloc[0]
    assert best["measure_exploration"] == "explored_area"
    own = {"pucks_home": "pucks_home", "collisions": "collisions"}
    lines = verdict_lines(runs, {**own, "exploration": "explored_area"}, reference)
    assert lines[0].startswith("verdict (forage score)")
    assert not [line for line in lines if line.startswith("best reading")]
    lines = verdict_lines(runs, {**own, "exploration": "explored_states"}, reference)
    assert lines[0].startswith("verdict (forage score)")
    assert [line for line in lines if line.startswith("best reading")] != []


def test_the_verdict_of_results_of_several_worlds_is_the_best_ranked_worlds(reference):
    """verdict_lines over runs of two worlds (here alpha 0.1 and 0.5, the second's findings
    reversed): the verdict is that of the world ranked first under the table's own reading."""
    from swarm_forage.experiments.score import verdict_lines

    good = runs_frame(alpha=0.1)
    bad = runs_frame(alpha=0.5)
    bad["pucks_home"] = -bad["pucks_home"]
    runs = pd.concat([bad, good], ignore_index=True)
    own = {"pucks_home": "pucks_home", "collisions": "collisions"}
    table = score(runs, reference)
    assert table.iloc[0]["findings_held"] > table.iloc[1]["findings_held"]
    best = table.iloc[0]
    (line, *_) = verdict_lines(runs, own, reference)
    assert line.startswith(
        f"verdict (forage score), exploration read as -: {best['findings_held']}/"
    )
    assert f"median |log(ours / paper)| {best['log_ratio_median']:.2f}" in line


def test_the_verdict_is_the_score_of_the_tables_own_reading_then_the_best(reference):
    from swarm_forage.experiments.score import verdict_lines

    runs = runs_frame()
    row = score(runs, reference).iloc[0]
    lines = verdict_lines(runs, {"pucks_home": "pucks_home", "collisions": "collisions"}, reference)
    # the score above: A most pucks and A most collisions held; the table's reading is the
    # only one here, so it is also the best and said once
    assert lines == [
        "verdict (forage score), exploration read as -: 2/4 findings held; tau pucks_home "
        f"+0.33, collisions +1.00; median |log(ours / paper)| {row['log_ratio_median']:.2f}",
        "  held: A_most_pucks_home, A_most_collisions",
        "  " + beat_random_line(row),
    ]
    # a reading the results do not measure: only the best is shown
    other = verdict_lines(runs, {"pucks_home": "explored_area"}, reference)
    assert other[0].startswith("best reading, exploration read as -: 2/4 findings held")
    # results without a policy the table ranks are not scored, in one line
    assert verdict_lines(runs[runs["policy"] != "B"], {}, reference) == [
        "verdict: not scored (forage score needs every policy the table ranks; no 'B')"
    ]
    assert verdict_lines(runs[runs["policy"] == "A"], {}, reference)[0].endswith("no 'B', 'C')")


samples = st.lists(
    st.floats(-1e3, 1e3, allow_nan=False).map(lambda x: round(x, 2)), min_size=2, max_size=12
)


@given(ours=samples, other=samples, most=st.booleans())
def test_the_one_sided_welch_p_value_is_scipys(ours, other, most):
    ours, other = np.array(ours), np.array(other)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # near-identical samples
        expected = stats.ttest_ind(
            ours, other, equal_var=False, alternative="greater" if most else "less"
        ).pvalue
    p = one_sided_p(ours, other, most)
    if math.isnan(expected):  # no spread on either side: a lead only if ahead in every set
        ahead = ours.min() > other.max() if most else ours.max() < other.min()
        assert p == (0.0 if ahead else 1.0)
    else:
        assert p == pytest.approx(expected, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("nan_test", [False, True])
@pytest.mark.parametrize("most", [True, False])
def test_without_spread_a_lead_is_being_strictly_ahead_in_every_set(most, nan_test, monkeypatch):
    """one_sided_p: with no spread on either side, p is 0 when ours is strictly ahead of every
    set of the other (above for most-is-better, below for least), else 1: from scipy's t-test,
    and from the fallback where the t-test gives no p-value (NaN: this scipy does so only for
    equal samples, a t-test without spread may do so for any)."""
    from types import SimpleNamespace

    from swarm_forage.experiments import score as scoring

    if nan_test:
        monkeypatch.setattr(
            scoring.stats, "ttest_ind", lambda *a, **k: SimpleNamespace(pvalue=math.nan)
        )
    low, high, tied = np.array([3.0, 3.0]), np.array([5.0, 5.0]), np.array([3.0, 3.0])
    better, worse = (high, low) if most else (low, high)
    assert one_sided_p(better, worse, most) == 0.0
    assert one_sided_p(worse, better, most) == 1.0
    assert one_sided_p(low, tied, most) == 1.0  # level is not ahead


def test_a_gauge_settles_where_the_last_quarter_of_each_set_puts_it():
    """score's gauge columns: a gauge-reporting policy's mean and 5th-95th percentiles over the
    runs in the last quarter of the set (run > 3/4 of the last), and whether that band lies in
    the band asked; a policy without a gauge has no columns."""
    from swarm_forage.experiments.score import _settling

    gauge = [9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 2.5, 2.7]  # runs 1..8: the last quarter is 7 and 8
    world = pd.DataFrame(
        {
            "policy": ["fifo-list"] * 8 + ["greedy"] * 8,
            "run": list(range(1, 9)) * 2,
            "policy_gauge": gauge + [np.nan] * 8,
        }
    )
    out = _settling(world, (2.0, 3.0))
    assert out["gauge_fifo-list_late_mean"] == pytest.approx(2.6)
    low, high = np.percentile([2.5, 2.7], [5, 95])
    assert out["gauge_fifo-list_late_p05"] == pytest.approx(low)
    assert out["gauge_fifo-list_late_p95"] == pytest.approx(high)
    assert out["gauge_fifo-list_settles_within"] is True
    assert _settling(world, (2.6, 3.0))["gauge_fifo-list_settles_within"] is False
    assert not any(k.startswith("gauge_greedy") for k in out)


def test_the_summary_gives_each_worlds_taus_but_their_mean_and_its_random_search_line():
    """score.summary_lines: for each of the ``top`` best worlds, its findings held, the tau of
    every reference column in the table's order (their mean is not one), the median log
    ratio, the world and its measures; then, indented, its line on random search."""
    from swarm_forage.experiments.score import beat_random_line, summary_lines

    row = {
        "world": "calibrated",
        "measures": "area",
        "findings_held": 5,
        "findings": 6,
        "tau_pucks_home": 1 / 3,
        "tau_collisions": 1.0,
        "tau_mean": 0.5,
        "tau_exploration": -0.2,
        "log_ratio_median": 0.456,
        "beat_random": True,
        "beat_random_of": 8,
        "beat_random_pucks": 8,
        "beat_random_missed": "",
    }
    table = pd.DataFrame([row, {**row, "world": "literal", "findings_held": 2}])
    lines = summary_lines(table)
    assert lines[0] == (
        "5/6 held, tau pucks_home +0.33, collisions +1.00, exploration -0.20, median |log ratio|"
        " 0.46: calibrated [area]"
    )
    assert lines[1] == "  " + beat_random_line(row)
    assert len(lines) == 4 and lines[2].startswith("2/6 held") and "literal" in lines[2]
    assert summary_lines(table, top=1) == lines[:2]


def test_a_claims_leader_is_judged_against_the_other_policies_not_itself():
    """score._judge: a finding "P has the most X" compares P's sets with every other policy's,
    never with its own, whichever string object names P (names are read from files)."""
    from swarm_forage.experiments.score import Finding, _judge

    per_set = {
        "greedy": pd.DataFrame({"pucks_home": [9.0, 9.5, 9.2, 9.8]}),
        "random": pd.DataFrame({"pucks_home": [3.0, 3.5, 2.5, 3.2]}),
    }
    reference = pd.DataFrame({"pucks_home": [2.8, 1.0]}, index=["greedy", "random"])
    named = read_at_run_time("greedy")
    assert named is not next(iter(per_set))
    claim = Finding("pucks_home", named, True)
    row = _judge(per_set, reference, list(per_set), [claim], {"pucks_home": "pucks_home"}, 0.05)
    assert row[f"held_{claim.key}"] and row["findings_held"] == 1


def test_a_sweep_folder_is_read_from_its_store_and_named_by_it_when_it_cannot_be(tmp_path):
    """load_results of a sweep folder: the runs its sweep.sqlite holds, and a store that is
    not a database is one line naming that file."""
    from swarm_forage.errors import UsageError
    from swarm_forage.experiments.score import load_results
    from tests.test_sweeps import TINY, write

    out = tmp_path / "sweep"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]) == 0
    runs = load_results(out)
    assert len(runs) > 0 and {"policy", "set", "seed", "run"} <= set(runs.columns)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "sweep.sqlite").write_text("not a database")
    with pytest.raises(UsageError, match=f"^cannot read {broken / 'sweep.sqlite'}: "):
        load_results(broken)


def test_forage_scores_defaults_are_the_scorings_own():
    """``forage score`` without --alpha, --settle or --top scores and prints as ``score()``
    and ``summary_lines`` do by default (the CLI does not import the scoring to parse)."""
    import argparse

    from swarm_forage.cli import build_parser
    from swarm_forage.experiments.score import ALPHA, SETTLE, TOP

    (command,) = (
        a.choices["score"]
        for a in build_parser()._actions
        if isinstance(a, argparse._SubParsersAction)
    )
    assert command.get_default("alpha") == ALPHA
    assert tuple(float(v) for v in command.get_default("settle").split(",")) == SETTLE
    assert command.get_default("top") == TOP


def test_a_row_is_only_its_data_row_when_the_file_no_longer_reads_as_the_table_did(tmp_path):
    """``csv_row`` gives the editor's line only while a second reading of the file agrees with
    the table on its rows; otherwise (the file changed or went away since) the data row alone,
    never a line that would point at the wrong row."""
    from swarm_forage.experiments.score import csv_row

    path = tmp_path / "runs.csv"
    path.write_text('policy,note\ngreedy,"two\nlines"\n\nrandom,x\n')
    frame = pd.read_csv(path, index_col=False)
    assert csv_row(path, frame)(1) == "line 5 (data row 2)"  # after a cell of two lines, a blank
    path.write_text("policy,note\ngreedy,x\n")  # a row fewer than the table read
    assert csv_row(path, frame)(1) == "data row 2"
    path.unlink()
    assert csv_row(path, frame)(0) == "data row 1"
