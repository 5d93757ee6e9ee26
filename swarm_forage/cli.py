"""The ``forage`` command: run a set, reproduce the paper, sweep, export, serve the app.

This module only parses the command line and dispatches to ``swarm_forage.experiments`` and
``swarm_forage.visualization``. Bad input never ends in a traceback: one line naming the
problem, exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from swarm_forage.model.drivers import ENGINES
from swarm_forage.visualization import DEFAULT_HOST, DEFAULT_PORT

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def parse_params(pairs: Sequence[str], plugins: Sequence[str] = ()) -> dict[str, Any]:
    """``key=value`` strings to typed scenario parameters (plugins first: they add some)."""
    from swarm_forage.errors import UsageError
    from swarm_forage.experiments.plugins import load_plugins
    from swarm_forage.model.scenario import coerce

    load_plugins(plugins)
    params: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--param {pair!r} is not of the form key=value")
        params[key.strip()] = coerce(key.strip(), value.strip())
    return params


# --- the commands ---------------------------------------------------------------------------


def cmd_run(args: argparse.Namespace) -> int:
    from swarm_forage.experiments.runner import run_set, shown

    params = scenario_params(args)
    rows, out = run_set(params, args.seed, args.engine, args.out, tuple(args.plugin), args.events)
    print(rows[shown()].to_string(index=False))
    if len(rows) < rows.attrs.get("runs", len(rows)):
        print(f"(the first and last runs of {rows.attrs['runs']}; runs.csv has every one)")
    written = ["runs.csv", "trajectory.png", *(["events.csv"] if args.events else [])]
    print(f"wrote {', '.join(str(out / name) for name in written)}")
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    from swarm_forage.visualization.record import Plan, parse_runs, record
    from swarm_forage.visualization.scene import View

    params = scenario_params(args)
    plan = Plan(
        params,
        args.seed,
        parse_runs(args.runs),
        layout="side-by-side" if args.side_by_side else "sequence",
        versus=args.versus,
        every=args.every,
        view=View(args.overlay, args.robot),
        engine=args.engine,
        cell=args.cell,
    )
    done = record(plan, args.output, fps=args.fps)
    h, w, _ = done.shape
    print(
        f"wrote {done.path}: {done.frames} frames of {w} x {h} at {done.fps:g} frames/s "
        f"({done.frames / done.fps:.1f} s) in {done.seconds:.1f} s; encoding "
        f"{done.encode_rate:.0f} frames/s"
    )
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from swarm_forage.experiments.reproduce import reproduce

    policies = [p for chunk in (args.policies or []) for p in chunk.split(",") if p]
    # --runs and --steps override reproduce's preset (None: the preset's, full or --quick), so
    # they go apart from the parameters, which only --world joins
    params = scenario_params(args, apart=("runs", "steps_per_run"))
    result = reproduce(
        sets=args.sets,
        runs=args.runs,
        steps_per_run=args.steps_per_run,
        policies=policies or None,
        seed=args.seed,
        workers=args.workers,
        quick=args.quick,
        engine=args.engine,
        params=params,
        out=args.out,
        plugins=tuple(args.plugin),
    )
    print(result.markdown)
    print(f"wrote {result.out}/runs.csv, table1.csv, table1.md, table1.png, learning_curves.png")
    if result.code:
        print(
            f"{'interrupted' if result.code == 130 else 'incomplete'}: {result.sets_done} of "
            f"{result.sets_planned} sets written",
            file=sys.stderr,
        )
    return result.code


def cmd_sweep(args: argparse.Namespace) -> int:
    from swarm_forage.experiments.sweeps import sweep

    return sweep(args.spec, args.out, args.workers, args.engine, args.scheduler, args.force)


def cmd_export(args: argparse.Namespace) -> int:
    from swarm_forage.experiments.sweeps import export

    return export(args.folder, per=args.per, output=args.output)


def cmd_score(args: argparse.Namespace) -> int:
    from swarm_forage.errors import UsageError
    from swarm_forage.experiments.score import score_command, summary_lines

    try:
        low, high = (float(v) for v in args.settle.split(","))
    except ValueError:
        raise UsageError(f"--settle {args.settle!r} must be two numbers LOW,HIGH") from None
    table, path = score_command(args.results, args.against, args.out, args.alpha, (low, high))
    worlds = table["world"].nunique()
    print(f"{worlds} world(s), {len(table)} row(s); the best:")
    for line in summary_lines(table, args.top):
        print("  " + line)
    print(f"wrote {path}")
    return 0


def cmd_app(args: argparse.Namespace) -> int:
    from swarm_forage.visualization import launch

    return launch(port=args.port, host=args.host)


# --- the flags ------------------------------------------------------------------------------
# Each flag below is defined once, by one helper, and any subcommand that takes it calls that
# helper: a flag means the same and says the same in every subcommand that has it.

# The scenario flags: each sets one declared parameter (``model.declarations.SCENARIO_PARAMS``),
# whose doc and default are its help. Flag and parameter share a name but for ``--steps``,
# which sets ``steps_per_run`` (the shorter flag came first and scripts use it).
SCENARIO_FLAGS: dict[str, str] = {
    "policy": "policy",
    "runs": "runs",
    "steps": "steps_per_run",
    "map": "map",
    "world": "world",
}


def _help(text: str) -> str:
    return text.replace("%", "%%")  # argparse formats help with %: a declaration's text is literal


def add_scenario_flags(p: argparse.ArgumentParser, *flags: str) -> None:
    """``--policy``, ``--runs``, ... (a choice of ``SCENARIO_FLAGS``), read from the ``Param``s.

    Each flag's value lands in ``args.<parameter name>`` and is None when the flag is not
    given, so that ``--param`` and a world's own ``[parameters]`` give way only to a flag
    actually typed (``scenario_params``). The flags added are remembered in
    ``args.scenario_flags``. ``--param`` and ``--plugin`` come with them, in the same group.
    """
    from swarm_forage.model.declarations import SCENARIO_PARAMS

    declared = {param.name: param for param in SCENARIO_PARAMS}
    group = p.add_argument_group("scenario")
    for flag in flags:
        param = declared[SCENARIO_FLAGS[flag]]
        default = param.none_means if param.default is None else param.default
        group.add_argument(
            f"--{flag}",
            dest=param.name,
            type=param.kind,
            default=None,
            metavar=flag.upper(),
            help=_help(f"{param.doc} (default: {default})"),
        )
    p.set_defaults(scenario_flags=tuple(SCENARIO_FLAGS[flag] for flag in flags))
    # every subcommand with scenario flags takes any other parameter by name, and the code
    # that declares more
    group.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any scenario parameter, e.g. --param epsilon=0.1 (repeatable)",
    )
    group.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE_OR_FILE",
        help="import this first: a module or .py file registering policies or metrics",
    )


def scenario_params(args: argparse.Namespace, apart: Sequence[str] = ()) -> dict[str, Any]:
    """The parameters a command line sets: ``--param`` pairs, then the scenario flags given
    (but those of the parameters ``apart``, which the command reads itself)."""
    params = parse_params(args.param, args.plugin)
    for name in args.scenario_flags:
        value = getattr(args, name)
        if value is not None and name not in apart:
            params[name] = value
    return params


def add_seed_flag(
    p: argparse.ArgumentParser, default: int = 0, meaning: str = "the set's seed"
) -> None:
    """``--seed``: a set's own seed (``run``, ``record``) or the root that spawns them all."""
    p.add_argument("--seed", type=int, default=default, help=f"{meaning} (default: {default})")


def add_engine_flag(p: argparse.ArgumentParser) -> None:
    """``--engine``: which driver runs the rules (both give the same trajectory)."""
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=ENGINES[0],
        help=f"{ENGINES[0]}: the compiled kernel (default), or {ENGINES[1]}: the Mesa model",
    )


def add_out_flag(p: argparse.ArgumentParser, meaning: str = "output folder") -> None:
    p.add_argument("--out", type=Path, help=meaning)


def add_workers_flag(p: argparse.ArgumentParser, meaning: str) -> None:
    p.add_argument("--workers", type=int, help=f"{meaning} (default: all cores)")


# --- the parser -----------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    from swarm_forage.model.declarations import DEFAULT_ROOT_SEED

    parser = _Parser(prog="forage", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one set of one policy, write runs.csv")
    add_scenario_flags(run, "policy", "runs", "steps", "map", "world")
    add_seed_flag(run)
    run.add_argument(
        "--events", action="store_true", help="also write events.csv (run, step, robot, kind, x, z)"
    )
    add_engine_flag(run)
    add_out_flag(run)
    run.set_defaults(func=cmd_run)

    rec = sub.add_parser("record", help="chosen runs of one set as a video (MP4 or GIF)")
    # not the scenario's --runs: which runs of the set to film (the set has the scenario's runs)
    rec.add_argument("--runs", required=True, help="runs to record, e.g. 1,40 (1-based)")
    rec.add_argument("-o", "--output", type=Path, required=True, help="video file: .mp4 or .gif")
    add_scenario_flags(rec, "policy", "steps", "map", "world")
    add_seed_flag(rec)
    rec.add_argument("--side-by-side", action="store_true", help="the chosen runs side by side")
    rec.add_argument("--versus", metavar="POLICY", help="another policy's set beside this one")
    rec.add_argument(
        "--every", type=int, default=5, help="time-steps between frames (default %(default)s)"
    )
    rec.add_argument(
        "--fps", type=float, default=30.0, help="frames a second (default %(default)g)"
    )
    rec.add_argument(
        "--overlay", default="none", help="none, max-q-0, max-q-1, visited or tabu (default none)"
    )
    rec.add_argument("--robot", type=int, default=0, help="the robot an overlay is about")
    rec.add_argument("--cell", type=int, default=16, help="pixels a cell (default %(default)s)")
    add_engine_flag(rec)
    rec.set_defaults(func=cmd_record)

    rep = sub.add_parser("reproduce", help="the paper's protocol and Table I")
    rep.add_argument("--sets", type=int, help="sets per policy (default 10)")
    add_scenario_flags(rep, "runs", "steps", "world")
    rep.add_argument("--policies", nargs="+", help="policies (default: all nine)")
    add_seed_flag(rep, DEFAULT_ROOT_SEED, "root seed, from which every set's seed is spawned")
    add_workers_flag(rep, "processes")
    rep.add_argument(
        "--quick", action="store_true", help="small preset: 2 sets x 5 runs x 3000 steps"
    )
    add_engine_flag(rep)
    add_out_flag(rep)
    rep.set_defaults(func=cmd_reproduce)

    sw = sub.add_parser("sweep", help="run a sweep file (resumable), results in SQLite")
    sw.add_argument("spec", help="sweep file (TOML), or the name of a shipped one")
    add_out_flag(sw, "output folder (default results/<name>)")
    add_workers_flag(sw, "local processes")
    add_engine_flag(sw)
    sw.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786")
    sw.add_argument(
        "--force", action="store_true", help="accept a changed sweep file over existing results"
    )
    sw.set_defaults(func=cmd_sweep)

    ex = sub.add_parser("export", help="results of a sweep folder as tidy CSV")
    ex.add_argument("folder", type=Path, help="a sweep's output folder")
    ex.add_argument("--format", choices=["csv"], default="csv")
    shape = ex.add_mutually_exclusive_group()
    shape.add_argument(
        "--per-run",
        dest="per",
        action="store_const",
        const="run",
        default="run",
        help="one row per run (default)",
    )
    shape.add_argument(
        "--per-set",
        dest="per",
        action="store_const",
        const="set",
        help="one row per parameter combination: mean and 95%% CI",
    )
    ex.add_argument("-o", "--output", default="-", help="file to write, or - for stdout")
    ex.set_defaults(func=cmd_export)

    sc = sub.add_parser("score", help="score results against a published table, world by world")
    sc.add_argument("results", type=Path, help="a reproduce, run or sweep folder, or a runs CSV")
    sc.add_argument(
        "--against", type=Path, help="the reference table (default: the paper's Table I)"
    )
    sc.add_argument("--alpha", type=float, default=0.05, help="significance level (%(default)s)")
    sc.add_argument(
        "--settle", default="3,7", help="the range a policy's gauge should settle in (%(default)s)"
    )
    sc.add_argument("--top", type=int, default=5, help="best worlds to print (%(default)s)")
    add_out_flag(sc, "folder for scores.csv (default: the results')")
    sc.set_defaults(func=cmd_score)

    app = sub.add_parser("app", help="serve the Solara app")
    app.add_argument("--port", type=int, default=DEFAULT_PORT)
    app.add_argument("--host", default=DEFAULT_HOST)
    app.set_defaults(func=cmd_app)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as err:  # UsageError, and the model's own checks
        message = " ".join(str(err).split()) or type(err).__name__
        print(f"forage {args.command}: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"forage {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
