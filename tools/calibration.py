"""The calibration study: which world, if any, reproduces the paper's Table I?

    python tools/calibration.py run     # the sweeps (resumable): calibration, held out, sensitivity
    python tools/calibration.py report  # docs/calibration-summary.json, the figure, the tables

1. ``forage sweep calibration`` (``data/sweeps/calibration.toml``, root seed 2013): 168 worlds
   x 8 learning policies x 10 sets of the paper's protocol, scored with ``forage score``.
2. Select honestly: the best world on the calibration seed (findings held, then mean tau, then
   median |log ratio|), and the best on pucks and collisions alone; both, and the literal
   world, are run again on a held-out root seed (2014), with random search too, and scored
   there. Exploration is out of sample for the second selection.
3. Sensitivity, at the best world (root seed 2015): alpha, gamma, FIFO-list's N0, R-Max's C.

Everything is written under ``results/`` (sweep stores, exports, scores) and the write-up into
``docs/``; the numbers in docs/calibration.md come from these files.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from swarm_forage.agents.policies import PAPER_POLICIES
from swarm_forage.experiments.score import load_reference, score
from swarm_forage.experiments.sweeps import export_frame, sweep
from swarm_forage.experiments.tables import summarise
from swarm_forage.paths import data_file

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
DOCS = ROOT / "docs"
FIGURES = DOCS / "figures"
KNOBS = ("move_steps", "cell_mm", "repulsion_scope", "puck_placement", "global_t")
LEARNERS = tuple(p for p in PAPER_POLICIES if p != "random")  # the eight Table I ranks
HELD_OUT_SEED = 2014
SENSITIVITY_SEED = 2015
SENSITIVITY = {
    "alpha": [0.05, 0.1, 0.2, 0.3, 0.5],
    "gamma": [0.8, 0.9, 0.95, 0.99],
    "n0": [3, 5, 7, 10, 15],
    "rmax_c": [1, 2, 5, 10, 20],
}
PUCKS_COLLISIONS = ("pucks_home", "collisions")


def _workers() -> int:
    from swarm_forage.experiments.protocol import default_workers

    return default_workers()


def world_of(row: pd.Series) -> dict[str, Any]:
    """The knobs of a scores row as parameters (pandas gives numpy scalars)."""
    out = {}
    for knob in KNOBS:
        value = row[knob]
        if isinstance(value, np.generic):
            value = value.item()
        if knob == "global_t":
            value = bool(value)
        if knob in ("move_steps",):
            value = int(value)
        out[knob] = value
    return out


def spec_text(name: str, fixed: dict[str, Any], vary: dict[str, list], seed: int) -> str:
    def toml(value: Any) -> str:
        if isinstance(value, bool):
            return "true" if value else "false"
        if isinstance(value, str):
            return json.dumps(value)
        if isinstance(value, list):
            return "[" + ", ".join(toml(v) for v in value) + "]"
        return repr(value)

    lines = [f'[sweep]\nname = "{name}"\nseeds = 10\nroot_seed = {seed}\n', "[fixed]"]
    lines += [f"{k} = {toml(v)}" for k, v in fixed.items()]
    lines += ["", "[vary]"] + [f"{k} = {toml(v)}" for k, v in vary.items()]
    return "\n".join(lines) + "\n"


def run_sweep(name: str, text: str) -> Path:
    folder = RESULTS / name
    spec = RESULTS / "specs" / f"{name}.toml"
    spec.parent.mkdir(parents=True, exist_ok=True)
    spec.write_text(text)
    code = sweep(spec, out=folder, workers=_workers())
    if code:
        raise SystemExit(f"sweep {name} ended with code {code}")
    return folder


def scores_of(folder: Path) -> pd.DataFrame:
    path = folder / "scores.csv"
    if not path.is_file():
        table = score(export_frame(folder), load_reference(None))
        table.to_csv(path, index=False)
    return pd.read_csv(path)


def pucks_collisions_rank(table: pd.DataFrame) -> pd.DataFrame:
    """Ranked on the pucks and collision findings and taus only (exploration held out)."""
    held = [c for c in table if c.startswith("held_") and not c.endswith("_exploration")]
    out = table.assign(
        pc_held=table[held].sum(axis=1),
        pc_tau=table[[f"tau_{c}" for c in PUCKS_COLLISIONS]].mean(axis=1),
    )
    return out.sort_values(["pc_held", "pc_tau"], ascending=False, kind="stable")


def selections(table: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """The worlds to take to the held-out seed: the best, the best on pucks and collisions."""
    best = table.iloc[0]
    pc = pucks_collisions_rank(table).iloc[0]
    return {
        "best": {**world_of(best), "measure": best["measure_exploration"]},
        "pucks-collisions": {**world_of(pc), "measure": pc["measure_exploration"]},
        "literal": {
            "move_steps": 1,
            "cell_mm": 100.0,
            "repulsion_scope": "all",
            "puck_placement": "fixed",
            "global_t": False,
            "measure": "explored_states",
        },
    }


def run(args: argparse.Namespace) -> None:
    calibration = RESULTS / "calibration"
    code = sweep(data_file("sweeps", "calibration.toml"), out=calibration, workers=_workers())
    if code:
        raise SystemExit(f"the calibration sweep ended with code {code}")
    table = scores_of(calibration)
    chosen = selections(table)
    (RESULTS / "calibration-selection.json").write_text(json.dumps(chosen, indent=2))
    for label, world in chosen.items():
        knobs = {k: v for k, v in world.items() if k != "measure"}
        run_sweep(
            f"held-out-{label}",
            spec_text(
                f"held-out-{label}",
                {"runs": 40, "steps_per_run": 30000, **knobs},
                {"policy": ["random", *LEARNERS]},
                HELD_OUT_SEED,
            ),
        )
    best = {k: v for k, v in chosen["best"].items() if k != "measure"}
    for param, values in SENSITIVITY.items():
        run_sweep(
            f"sensitivity-{param}",
            spec_text(
                f"sensitivity-{param}",
                {"runs": 40, "steps_per_run": 30000, **best},
                {"policy": list(LEARNERS), param: values},
                SENSITIVITY_SEED,
            ),
        )


# --- the report ----------------------------------------------------------------------------------


def heatmaps(table: pd.DataFrame, path: Path) -> None:
    """Per exploration measure: findings held (best over the other knobs) by move and cell."""
    from matplotlib.figure import Figure

    measures = list(dict.fromkeys(table["measure_exploration"]))
    fig = Figure(figsize=(4.2 * len(measures) / 2, 4.6), layout="constrained")
    axes = fig.subplots(2, math.ceil(len(measures) / 2), squeeze=False).ravel()
    moves = sorted(table["move_steps"].unique())
    cells = sorted(table["cell_mm"].unique(), reverse=True)
    for ax, measure in zip(axes, measures, strict=False):
        part = table[table["measure_exploration"] == measure]
        grid = part.pivot_table(
            index="cell_mm", columns="move_steps", values="findings_held", aggfunc="max"
        ).reindex(index=cells, columns=moves)
        tau = part.pivot_table(
            index="cell_mm", columns="move_steps", values="tau_mean", aggfunc="max"
        ).reindex(index=cells, columns=moves)
        image = ax.imshow(grid.to_numpy(dtype=float), vmin=0, vmax=6, cmap="viridis")
        for (r, c), held in np.ndenumerate(grid.to_numpy(dtype=float)):
            ax.text(
                c,
                r,
                f"{held:.0f}\n{tau.iat[r, c]:+.2f}",
                ha="center",
                va="center",
                fontsize=7,
                color="white" if held < 4 else "black",
            )
        ax.set_xticks(range(len(moves)), [str(m) for m in moves])
        ax.set_yticks(range(len(cells)), [f"{c:g}" for c in cells])
        ax.set_xlabel("move_steps (time-steps per cell move)")
        ax.set_ylabel("cell_mm")
        ax.set_title(f"exploration = {measure}", fontsize=9)
    for ax in axes[len(measures) :]:
        ax.set_visible(False)
    fig.colorbar(image, ax=axes.tolist(), shrink=0.6, label="findings held (of 6), best world")
    fig.suptitle("Findings held (number) and best mean Kendall tau, calibration seed 2013")
    fig.savefig(path, dpi=110)


def robustness(table: pd.DataFrame) -> pd.DataFrame:
    """For each finding: in how many worlds it holds, overall and by move duration."""
    held = [c for c in table if c.startswith("held_")]
    per_world = table.sort_values("findings_held", ascending=False).drop_duplicates("world")
    rows = []
    for column in held:
        share = per_world[column].mean()
        by_move = per_world.groupby("move_steps")[column].mean()
        rows.append(
            {
                "finding": column[5:],
                "worlds_held": f"{share:.0%}",
                **{f"k={k}": f"{v:.0%}" for k, v in by_move.items()},
            }
        )
    return pd.DataFrame(rows)


def table_beside_paper(folder: Path, measure: str) -> str:
    runs = export_frame(folder)
    metrics = ["pucks_home", "collisions", measure]
    ours = summarise(runs, metrics=metrics).set_index("policy")
    paper = pd.read_csv(data_file("paper_table1.csv")).set_index("policy")
    lines = [
        "| policy | pucks (ours) | pucks (paper) | collisions (ours) | collisions (paper) "
        f"| exploration: {measure} (ours) | exploration (paper) |",
        "|---|---|---|---|---|---|---|",
    ]
    for policy in ours.index:
        r = ours.loc[policy]
        p = paper.loc[policy] if policy in paper.index else None
        lines.append(
            f"| {policy} | {_cell(r, 'pucks_home')} | {_ref(p, 'pucks_home')} "
            f"| {_cell(r, 'collisions')} | {_ref(p, 'collisions')} "
            f"| {_cell(r, measure, 100, 1)}% | {_ref(p, 'exploration', 100, 1, '%')} |"
        )
    return "\n".join(lines)


def _cell(row: pd.Series, name: str, scale: float = 1.0, digits: int = 2) -> str:
    mean, half = row[f"{name}_mean"] * scale, row[f"{name}_ci95"] * scale
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def _ref(
    row: pd.Series | None, name: str, scale: float = 1.0, digits: int = 2, unit: str = ""
) -> str:
    if row is None or pd.isna(row[name]):
        return "-"
    return f"{row[name] * scale:.{digits}f}{unit}"


def sensitivity_table() -> pd.DataFrame:
    rows = []
    for param in SENSITIVITY:
        folder = RESULTS / f"sensitivity-{param}"
        if not (folder / "sweep.sqlite").is_file():
            continue
        table = scores_of(folder)
        best_measure = json.loads((RESULTS / "calibration-selection.json").read_text())["best"][
            "measure"
        ]
        part = table[table["measure_exploration"] == best_measure]
        for _, row in part.sort_values(param).iterrows():
            held = [c[5:] for c in part if c.startswith("held_") and row[c]]
            rows.append(
                {
                    "parameter": param,
                    "value": row[param],
                    "findings_held": int(row["findings_held"]),
                    "tau_pucks": round(row["tau_pucks_home"], 2),
                    "tau_collisions": round(row["tau_collisions"], 2),
                    "tau_exploration": round(row["tau_exploration"], 2),
                    "held": ", ".join(held) or "-",
                }
            )
    return pd.DataFrame(rows)


def markdown(frame: pd.DataFrame) -> str:
    head = "| " + " | ".join(frame.columns) + " |"
    rule = "|" + "---|" * len(frame.columns)
    body = ["| " + " | ".join(str(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *body])


def report(args: argparse.Namespace) -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    table = scores_of(RESULTS / "calibration")
    heatmaps(table, FIGURES / "calibration-heatmaps.png")
    chosen = json.loads((RESULTS / "calibration-selection.json").read_text())
    held_out = {}
    for label in chosen:
        folder = RESULTS / f"held-out-{label}"
        if (folder / "sweep.sqlite").is_file():
            held_out[label] = scores_of(folder)
    summary = {
        "calibration_rows": len(table),
        "worlds": int(table["world"].nunique()),
        "best": table.iloc[0].to_dict(),
        "selection": chosen,
        "held_out": {k: v.to_dict("records") for k, v in held_out.items()},
        "robustness": robustness(table).to_dict("records"),
        "sensitivity": sensitivity_table().to_dict("records"),
    }
    out = DOCS / "calibration-summary.json"
    out.write_text(json.dumps(summary, indent=2, default=str))
    print(f"wrote {out} and {FIGURES / 'calibration-heatmaps.png'}")
    for label in held_out:
        measure = chosen[label]["measure"]
        print(f"\n{label}:\n" + table_beside_paper(RESULTS / f"held-out-{label}", measure))
    print("\nrobustness:\n" + markdown(robustness(table)))
    print("\nsensitivity:\n" + markdown(sensitivity_table()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    sub.add_parser("run").set_defaults(func=run)
    sub.add_parser("report").set_defaults(func=report)
    args = parser.parse_args()
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
