"""The second calibration study: the paper's unstated world crossed with readings of its text.

    python tools/readings_study.py run       # the sweeps on the calibration seed (resumable)
    python tools/readings_study.py score     # every world under every policy reading, scored
    python tools/readings_study.py confirm   # stage one's pick on the confirmation seeds
    python tools/readings_study.py stage2    # stage two: re-picked on two more seeds, confirmed
    python tools/readings_study.py report    # docs/readings-summary.json and the figure

The grid (``data/sweeps/readings-*.toml``, root seed 2013, 100 mm cells): move duration 16, 24,
32, 40, 48, 56, 64 and 96 time-steps a cell, repulsion in every mode or only while searching,
fixed or random pucks, and the three readings every policy shares (R4 reward timing, R5
repulsion learning, R6 available actions): 256 worlds. The readings of one policy only (R1
``pm_negative``: probability matching; R2 ``temperature_form`` and R3 ``temperature_clock``:
Boltzmann and simulated annealing, which share them) change no other policy's runs, so those
policies are swept under every choice of their readings, once, and a world is scored under
each of the 3 x 6 = 18 choices by taking the runs that choice would have made: 4,608 scored
worlds, each under the six readings of exploration.

The selection is fixed before any other seed is looked at: on the calibration seed, the
world ranked first by findings held, then whether every learner beat random search in pucks,
then mean tau, then median |log ratio| (``RANK``). It is then run, unchanged, on the
confirmation seeds 2016, 2017 and 2018, never used before by this project, and on 2014 and
2015, which the first study used (reported apart, as not clean).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from swarm_forage.experiments.score import load_reference, score, scored_columns
from swarm_forage.experiments.store import Store
from swarm_forage.experiments.sweeps import sweep
from swarm_forage.paths import data_file

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibration import LEARNERS, _workers, markdown, spec_text, table_beside_paper

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
DOCS = ROOT / "docs"
PARTS = ("learners", "pm", "temperature")
WORLD = (
    "move_steps",
    "repulsion_scope",
    "puck_placement",
    "reward_timing",
    "repulsion_learning",
    "available_actions",
)
POLICY_READINGS = {
    "pm_negative": (("probability-matching",), ("shift", "clip", "state-min")),
    "temperature_form": (("boltzmann", "simulated-annealing"), ("closed", "recursive")),
    "temperature_clock": (
        ("boltzmann", "simulated-annealing"),
        ("time-steps", "decisions", "runs"),
    ),
}
KNOBS = (*WORLD, *POLICY_READINGS)
RANK = (("findings_held", False), ("beat_random", False), ("tau_mean", False))
RANK += (("log_ratio_median", True),)
CALIBRATION_SEED = 2013
CONFIRMATION_SEEDS = (2016, 2017, 2018)
SEEN_SEEDS = (2014, 2015)  # used by the first study: reported, not counted as held out
EXTRA = ("collisions_robot", "collisions_wall", "policy_gauge", "steps")


def run(args: argparse.Namespace) -> None:
    for part in PARTS:
        code = sweep(
            data_file("sweeps", f"readings-{part}.toml"),
            out=RESULTS / f"readings-{part}",
            workers=_workers(),
        )
        if code:
            raise SystemExit(f"the readings-{part} sweep ended with code {code}")


def runs_of(folder: Path) -> pd.DataFrame:
    """The runs of a sweep folder: identifiers, the knobs and the metrics the study reads."""
    reference = load_reference(None)
    columns = ["policy", "set", "seed", "run", *KNOBS, *scored_columns(reference), *EXTRA]
    store = Store(folder)
    try:
        stored = {r[1] for r in store.db.execute("PRAGMA table_info(runs)")}
        columns = [c for c in dict.fromkeys(columns) if c in stored]
        runs = pd.concat(list(store.iter_runs(columns)), ignore_index=True)
    finally:
        store.close()
    for name in ("policy", *KNOBS):  # categories: a tenth of the memory, faster groups
        if name in runs and runs[name].dtype == object:
            runs[name] = runs[name].astype("category")
    return runs


def calibration_runs() -> pd.DataFrame:
    runs = pd.concat([runs_of(RESULTS / f"readings-{part}") for part in PARTS], ignore_index=True)
    for name in ("policy", *KNOBS):  # categories: a fraction of the memory, faster groups
        if pd.api.types.is_string_dtype(runs[name]):
            runs[name] = runs[name].astype("category")
    return runs


def choices() -> list[dict[str, str]]:
    names = list(POLICY_READINGS)
    grid = [()]
    for name in names:
        grid = [(*g, v) for g in grid for v in POLICY_READINGS[name][1]]
    return [dict(zip(names, g, strict=True)) for g in grid]


def as_chosen(runs: pd.DataFrame, choice: dict[str, str]) -> pd.DataFrame:
    """The runs one choice of the policy readings makes: every policy's runs under it (a
    policy the reading does not touch was swept at its default, and is taken as it is)."""
    keep = pd.Series(True, index=runs.index)
    for name, value in choice.items():
        touched = runs["policy"].isin(POLICY_READINGS[name][0])
        keep &= ~touched | (runs[name] == value)
    return runs[keep].drop(columns=list(POLICY_READINGS))


_RUNS: pd.DataFrame | None = None  # the calibration runs, shared with forked scorers


def _score_choice(choice: dict[str, str]) -> pd.DataFrame:
    assert _RUNS is not None
    return score(as_chosen(_RUNS, choice), load_reference(None)).assign(**choice)


def score_all(args: argparse.Namespace) -> None:
    import multiprocessing

    global _RUNS
    _RUNS = calibration_runs()
    tables = []
    with multiprocessing.get_context("fork").Pool(_workers()) as pool:
        for k, table in enumerate(pool.imap(_score_choice, choices()), 1):
            tables.append(table)
            print(f"scored {k}/{len(choices())} choices of the policy readings", file=sys.stderr)
    table = ranked(pd.concat(tables, ignore_index=True))
    table.to_csv(RESULTS / "readings-scores.csv", index=False)
    best = table.iloc[0]
    selection = {**{k: _plain(best[k]) for k in KNOBS}, "measure": best["measure_exploration"]}
    (RESULTS / "readings-selection.json").write_text(json.dumps(selection, indent=2))
    print(f"{len(table)} rows; selected: {selection}")


def ranked(table: pd.DataFrame) -> pd.DataFrame:
    by = [c for c, _ in RANK]
    ascending = [a for _, a in RANK]
    return table.sort_values(by, ascending=ascending, kind="stable").reset_index(drop=True)


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


def world_spec(name: str, world: dict[str, Any], seed: int) -> str:
    """One world, the paper's protocol at 100 mm cells, every policy: a sweep file's text."""
    fixed = {"world": "literal", "runs": 40, "steps_per_run": 30000, "cell_mm": 100, **world}
    return spec_text(name, fixed, {"policy": ["random", *LEARNERS]}, seed)


def _sweep_world(name: str, world: dict[str, Any], seed: int) -> Path:
    spec = RESULTS / "specs" / f"{name}.toml"
    spec.parent.mkdir(parents=True, exist_ok=True)
    spec.write_text(world_spec(name, world, seed))
    code = sweep(spec, out=RESULTS / name, workers=_workers())
    if code:
        raise SystemExit(f"sweep {name} ended with code {code}")
    return RESULTS / name


def confirm(args: argparse.Namespace) -> None:
    world = json.loads((RESULTS / "readings-selection.json").read_text())
    world.pop("measure")
    for seed in (CALIBRATION_SEED, *CONFIRMATION_SEEDS, *SEEN_SEEDS):
        _sweep_world(f"readings-confirm-{seed}", world, seed)


# --- stage two: the best of seed 2013, chosen again on two more calibration seeds -----------
#
# Declared after stage one's confirmation showed its pick (the best of 27,648 rows on one seed)
# losing findings on every fresh seed: the winner's curse. Stage two takes stage one's best
# STAGE2_CANDIDATES distinct worlds (seed 2013's ranking), runs them on two more calibration
# seeds, and picks by the fewest findings held on any of the three calibration seeds, then
# the mean, then mean tau. It never reads the confirmation seeds; its pick is confirmed on
# 2016-2018 (which saw only stage one's pick, never used to choose) and on 2021 and 2022, new.

STAGE2_CANDIDATES = 12
STAGE2_SEEDS = (2019, 2020)
STAGE2_CONFIRMATION = (2016, 2017, 2018, 2021, 2022)


def candidates() -> list[dict[str, Any]]:
    table = pd.read_csv(RESULTS / "readings-scores.csv")
    # under the recursive form T is updated once a decision whether the clock counts
    # time-steps or decisions (docs/model.md, R3): the same runs, one candidate
    same = (table["temperature_form"] == "recursive") & (table["temperature_clock"] == "decisions")
    top = table[~same].drop_duplicates(list(KNOBS)).head(STAGE2_CANDIDATES)
    return [{k: _plain(row[k]) for k in KNOBS} for _, row in top.iterrows()]


def stage2(args: argparse.Namespace) -> None:
    reference = load_reference(None)
    calibration = pd.read_csv(RESULTS / "readings-scores.csv")
    rows = []
    for k, world in enumerate(candidates(), 1):
        mine = calibration
        for name, value in world.items():
            mine = mine[mine[name] == value]
        tables = [mine.assign(seed=CALIBRATION_SEED)]
        for seed in STAGE2_SEEDS:
            folder = _sweep_world(f"readings-stage2-{k}-{seed}", world, seed)
            tables.append(score(runs_of(folder), reference).assign(seed=seed))
        for measure, part in pd.concat(tables).groupby("measure_exploration"):
            rows.append(
                {
                    "candidate": k,
                    **world,
                    "measure": measure,
                    "findings_min": int(part["findings_held"].min()),
                    "findings_mean": float(part["findings_held"].mean()),
                    "beat_random_all": bool(part["beat_random"].astype(bool).all()),
                    "tau_mean": float(part["tau_mean"].mean()),
                    "per_seed": dict(zip(part["seed"], part["findings_held"], strict=True)),
                }
            )
    table = pd.DataFrame(rows).sort_values(
        ["findings_min", "findings_mean", "beat_random_all", "tau_mean"],
        ascending=False,
        kind="stable",
    )
    table.to_csv(RESULTS / "readings-stage2.csv", index=False)
    best = table.iloc[0]
    pick = {**{k: _plain(best[k]) for k in KNOBS}, "measure": best["measure"]}
    (RESULTS / "readings-selection2.json").write_text(json.dumps(pick, indent=2))
    print(table.head(10).to_string())
    world = {k: v for k, v in pick.items() if k != "measure"}
    for seed in STAGE2_CONFIRMATION:
        _sweep_world(f"readings-confirm2-{seed}", world, seed)


# --- the report -----------------------------------------------------------------------------


def confirmation_rows(
    measure: str, prefix: str = "readings-confirm", seeds: tuple[int, ...] = ()
) -> list[dict[str, Any]]:
    reference = load_reference(None)
    rows = []
    for seed in seeds or (CALIBRATION_SEED, *CONFIRMATION_SEEDS, *SEEN_SEEDS):
        folder = RESULTS / f"{prefix}-{seed}"
        if not (folder / "sweep.sqlite").is_file():
            continue
        runs = runs_of(folder)
        table = score(runs, reference)
        row = table[table["measure_exploration"] == measure].iloc[0]
        rmax = runs[runs["policy"] == "rmax"]
        first, last = rmax[rmax["run"] <= 10], rmax[rmax["run"] > rmax["run"].max() - 10]
        held = [c[5:] for c in row.index if c.startswith("held_") and bool(row[c])]
        missed = [c[5:] for c in row.index if c.startswith("held_") and not bool(row[c])]
        rows.append(
            {
                "seed": seed,
                "role": "calibration"
                if seed == CALIBRATION_SEED
                else ("seen by study 1" if seed in SEEN_SEEDS else "confirmation"),
                "findings_held": int(row["findings_held"]),
                "beat_random": f"{int(row['beat_random_pucks'])}/{int(row['beat_random_of'])}",
                "tau_pucks": round(float(row["tau_pucks_home"]), 2),
                "tau_collisions": round(float(row["tau_collisions"]), 2),
                "tau_exploration": round(float(row["tau_exploration"]), 2),
                "log_ratio_median": round(float(row["log_ratio_median"]), 2),
                "rmax_collisions_first10_last10": (
                    f"{first['collisions'].mean():.1f} -> {last['collisions'].mean():.1f}"
                ),
                "fifo_n_late": round(float(row["gauge_fifo-list_late_mean"]), 2),
                "not_held": ", ".join(missed) or "-",
                "held": ", ".join(held),
            }
        )
    return rows


def ceiling(runs: pd.DataFrame) -> pd.DataFrame:
    """Per world and policy variant: mean collisions per run relative to random search's."""
    variant = runs["policy"].astype(str)
    for name, (policies, _) in POLICY_READINGS.items():
        touched = runs["policy"].isin(policies)
        variant[touched] = variant[touched] + f" {name}=" + runs.loc[touched, name].astype(str)
    means = (
        runs.assign(variant=variant)
        .groupby([*WORLD, "policy", "variant"], sort=False)["collisions"]
        .mean()
        .reset_index()
    )
    random = means[means["policy"] == "random"].set_index(list(WORLD))["collisions"]
    means = means.join(random.rename("random_collisions"), on=list(WORLD))
    # where random search never collides (every robot choosing only free moves, R6 ``free``)
    # no ratio is defined: those worlds are left out of the ratios, and counted
    ratio = means["collisions"] / means["random_collisions"].where(means["random_collisions"] > 0)
    return means.assign(ratio=ratio)


def ceiling_figure(ratios: pd.DataFrame, table: pd.DataFrame, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.4), layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=(1.3, 1))
    learners = list(LEARNERS)
    data = [np.log2(ratios[ratios["policy"] == p]["ratio"].dropna().to_numpy()) for p in learners]
    data = [d[np.isfinite(d)] for d in data]  # a learner that never collides: log2(0)
    left.boxplot(data, orientation="horizontal", whis=(0, 100))
    left.set_yticks(range(1, len(learners) + 1), learners)
    left.axvline(0.0, color="k", lw=0.8)
    left.set_xlabel("log2(collisions / random search's), every world and reading")
    left.set_title("right of the line: more collisions than random search", fontsize=9)
    moves = sorted(table["move_steps"].unique())
    groups = list(table.groupby(["pm_negative", "temperature_form"]))
    for k, ((pm, form), part) in enumerate(groups):
        best = part.groupby("move_steps")["findings_held"].max().reindex(moves)
        shift = 0.05 * (k - (len(groups) - 1) / 2)  # coinciding lines stay visible
        right.plot(moves, best.to_numpy() + shift, marker="o", label=f"pm {pm}, T {form}")
    right.set_xlabel("move_steps (time-steps per cell move)")
    right.set_ylabel("findings held (of 6), best world")
    right.set_ylim(0, 6.2)
    right.legend(fontsize=7)
    right.set_title("calibration seed 2013, best over the other knobs", fontsize=9)
    fig.savefig(path, dpi=110)


def together(table: pd.DataFrame) -> dict[str, Any]:
    """Do "Boltzmann fewest pucks" and "R-Max most collisions" ever hold in one row, and
    where Boltzmann is last in pucks, who out-collides R-Max?"""
    b = table["held_boltzmann_fewest_pucks_home"].astype(bool)
    r = table["held_rmax_most_collisions"].astype(bool)
    learners = [p for p in LEARNERS if p != "rmax"]
    rows = table[b]
    others = rows[[f"ours_collisions_{p}" for p in learners]]
    above = others.max(axis=1) > rows["ours_collisions_rmax"]
    silent = rows[["ours_collisions_rmax", *others.columns]].max(axis=1) == 0
    first = others[above].idxmax(axis=1).str.replace("ours_collisions_", "")
    cold = table[r]
    return {
        "rows": len(table),
        "boltzmann_fewest_pucks": int(b.sum()),
        "rmax_most_collisions": int(r.sum()),
        "both": int((b & r).sum()),
        "boltzmann_fewest_rows_a_learner_out_collides_rmax": int(above.sum()),
        "boltzmann_fewest_rows_without_any_collision": int(silent.sum()),
        "boltzmann_fewest_rows_top_collider": first.value_counts().to_dict(),
        "rmax_most_rows_temperature_form": cold["temperature_form"].value_counts().to_dict(),
        "rmax_most_rows_boltzmann_over_rmax_collisions_median": float(
            (cold["ours_collisions_boltzmann"] / cold["ours_collisions_rmax"]).median()
        ),
        "rmax_most_rows_boltzmann_pucks_rank_median": float(
            cold[[f"ours_pucks_home_{p}" for p in LEARNERS]]
            .rank(axis=1)["ours_pucks_home_boltzmann"]
            .median()
        ),
    }


def rmax_first_last(runs: pd.DataFrame) -> dict[str, Any]:
    """R-Max's collisions in each set's first ten runs against its last ten, paired by set."""
    rmax = runs[runs["policy"] == "rmax"]
    keys = [*WORLD, "set"]
    first = rmax[rmax["run"] <= 10].groupby(keys)["collisions"].mean()
    last = rmax[rmax["run"] > rmax["run"].max() - 10].groupby(keys)["collisions"].mean()
    change = (last / first).groupby(level=list(WORLD)).mean()
    test = stats.ttest_rel(last, first)
    return {
        "sets": len(first),
        "first_ten_mean": float(first.mean()),
        "last_ten_mean": float(last.mean()),
        "worlds_reduced_by_10pct": int((change < 0.9).sum()),
        "worlds": len(change),
        "paired_t_p": float(test.pvalue),
        "median_last_over_first": float(change.median()),
    }


def fifo_settling(table: pd.DataFrame) -> dict[str, Any]:
    late = table.drop_duplicates(list(WORLD))["gauge_fifo-list_late_mean"]
    within = table.drop_duplicates(list(WORLD))["gauge_fifo-list_settles_within"]
    return {
        "worlds": len(late),
        "late_mean_median": float(late.median()),
        "late_mean_range": [float(late.min()), float(late.max())],
        "settles_within_3_7": int(within.astype(bool).sum()),
    }


def report(args: argparse.Namespace) -> None:
    table = pd.read_csv(RESULTS / "readings-scores.csv")
    selection = json.loads((RESULTS / "readings-selection.json").read_text())
    runs = calibration_runs()
    ratios = ceiling(runs)
    (DOCS / "figures").mkdir(parents=True, exist_ok=True)
    figure = DOCS / "figures" / "readings-ceiling.png"
    ceiling_figure(ratios, table, figure)
    held = [c for c in table if c.startswith("held_")]
    per_world = table.drop_duplicates([*KNOBS])  # rows come ranked: each world's best reading
    by_move = {
        c[5:]: {
            int(k): round(float(v), 3) for k, v in per_world.groupby("move_steps")[c].mean().items()
        }
        for c in held
    }
    defined = ratios.dropna(subset=["ratio"])
    learner_ratio = {
        p: {
            "median": round(float(r.median()), 3),
            "max": round(float(r.max()), 3),
            "share_above_random": round(float((r > 1).mean()), 4),
            "variants_worlds": len(r),
        }
        for p, r in ((p, defined[defined["policy"] == p]["ratio"]) for p in LEARNERS)
    }
    learner_ratio["worlds_without_random_collisions"] = int(
        (ratios[ratios["policy"] == "random"]["random_collisions"] == 0).sum()
    )
    above = defined[(defined["ratio"] > 1) & (defined["policy"] != "random")]
    learner_ratio["above_random_by"] = {
        k: above[k].astype(str).value_counts().to_dict()
        for k in ("variant", "available_actions", "move_steps", "repulsion_scope")
    }
    measure = selection["measure"]
    confirm_rows = confirmation_rows(measure)
    stage2_rows, stage2_top, pick = [], [], {}
    if (RESULTS / "readings-selection2.json").is_file():
        pick = json.loads((RESULTS / "readings-selection2.json").read_text())
        stage2_rows = confirmation_rows(pick["measure"], "readings-confirm2", STAGE2_CONFIRMATION)
        stage2_top = pd.read_csv(RESULTS / "readings-stage2.csv").head(12).to_dict("records")
    top = table.head(20)[
        [
            *KNOBS,
            "measure_exploration",
            "findings_held",
            "beat_random",
            "tau_mean",
            "log_ratio_median",
        ]
    ]
    summary = {
        "rows": len(table),
        "worlds": len(per_world),
        "selection": selection,
        "best_row": {k: _plain(v) for k, v in table.iloc[0].items()},
        "findings_held_distribution": per_world["findings_held"]
        .value_counts()
        .sort_index()
        .to_dict(),
        "five_or_more_and_beat_random": int(
            ((per_world["findings_held"] >= 5) & per_world["beat_random"].astype(bool)).sum()
        ),
        "finding_share_by_move": by_move,
        "finding_share": {c[5:]: round(float(per_world[c].mean()), 3) for c in held},
        "together": together(table),
        "collisions_over_random": learner_ratio,
        "rmax_first_last": rmax_first_last(runs),
        "fifo_settling": fifo_settling(table),
        "confirmation": confirm_rows,
        "stage2_selection": pick,
        "stage2_candidates": stage2_top,
        "stage2_confirmation": stage2_rows,
        "top20": top.to_dict("records"),
    }
    out = DOCS / "readings-summary.json"
    out.write_text(json.dumps(summary, indent=2, default=_plain))
    print(f"wrote {out} and {figure}")
    print(markdown(pd.DataFrame(confirm_rows)))
    if stage2_rows:
        print("\nstage two:\n" + markdown(pd.DataFrame(stage2_rows)))
    for prefix, chosen in (("readings-confirm", selection), ("readings-confirm2", pick)):
        folder = RESULTS / f"{prefix}-{CONFIRMATION_SEEDS[0]}"
        if chosen and (folder / "sweep.sqlite").is_file():
            table_i = table_beside_paper(folder, chosen["measure"])
            print(f"\nTable I, {prefix}, seed {CONFIRMATION_SEEDS[0]}:\n{table_i}")
    print(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "together",
                    "collisions_over_random",
                    "rmax_first_last",
                    "fifo_settling",
                    "findings_held_distribution",
                    "five_or_more_and_beat_random",
                )
            },
            indent=1,
            default=_plain,
        )
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    for name, func in (
        ("run", run),
        ("score", score_all),
        ("confirm", confirm),
        ("stage2", stage2),
        ("report", report),
    ):
        sub.add_parser(name).set_defaults(func=func)
    args = parser.parse_args()
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
