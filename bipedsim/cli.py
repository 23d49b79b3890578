"""The command line: `python -m bipedsim {run,cycle,params,summary,build,bench} ...`.

    python -m bipedsim run case3 [--steps N] [--duration S] [--set NAME=VALUE ...]
                                 [--out DIR] [--json FILE] [--quiet]

Exit codes: 0 walking; 2 bad input (a setting, a path, a missing or stale generated model),
checked before any simulation; 3 the run did not end walking (fell, stalled, max_steps,
error); 130 interrupted (SIGINT or SIGTERM: what was computed is written); 1 a bug (a
traceback: please report it).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from pathlib import Path

from .generated import StaleModelError, model_names
from .hybrid import interrupt_requested, interruptible

from .walking import EXIT_BAD_INPUT, EXIT_FELL, EXIT_INTERRUPTED


def _status_line(summary: dict) -> str:
    return f"bipedsim: {summary['model']} {summary['case']}: {summary['status']} ({summary['reason']})"


def _summary(args) -> int:
    from .model import load_model

    for name in args.models or model_names():
        print(load_model(name).summary())
    return 0


def _params(args) -> int:
    from .cases import all_cases, settings_table, walker_for
    from .model import load_model

    is_model, is_case = args.name in model_names(), args.name in all_cases()
    if not (is_model or is_case):
        raise ValueError(f"unknown case or model {args.name!r}; cases: {', '.join(all_cases())}; "
                         f"models: {', '.join(model_names())}")
    if is_case:  # a case may share its model's name (rabbit): then both tables, the case's first
        print(f"settings of {args.name} (change any with --set NAME=VALUE):")
        # settings whose value is `auto` follow others: show what they take
        print(settings_table(args.name).listing(args.name, walker_for(args.name).derived_settings))
    if is_model:
        model = load_model(args.name)
        if is_case:
            print(f"\nparameters of the model {args.name} (change any with --set NAME=VALUE):")
        print(f"{'name':<18} {'default':<12} {'unit':<8} description")
        for k, info in model.parameter_info.items():
            print(f"{k:<18} {info.default:<12.6g} {info.unit:<8} {info.description} ({info.domain})")
    return 0


def _run(args) -> int:
    from . import output
    from .api import plan
    from .hybrid import INTERRUPTS
    from .settings import parse_assignments, parse_changes

    _apply_config(args)
    planned = plan(args.case, args.overrides | parse_assignments(args.set), args.file_changes + parse_changes(args.at))
    json_path = output.check_json_path(args.json) if args.json is not None else None
    extras = _field_extras(args)
    run_dir = output.RunDir.open(args.out) if args.out is not None else None  # locked until the end
    try:
        bar = output.progress(total=args.duration if args.steps is None and args.duration is not None else None,
                              unit="s" if args.steps is None and args.duration is not None else " steps",
                              desc=args.case)
        by_time = bar.total is not None

        header = [output.TABLE_HEADER]  # printed with the first step: a bad start is an error, not a table

        def on_step(r):
            if not args.quiet:
                while header:
                    bar.write(header.pop(), file=sys.stdout)
                bar.write(output.table_row(r), file=sys.stdout)
            if not by_time:
                bar.update(1)

        def heartbeat(t):
            if by_time:
                bar.update(min(t, bar.total) - bar.n)
            bar.set_postfix_str(f"t={t:.2f} s", refresh=True)

        INTERRUPTS.progress = heartbeat if not bar.disable else None
        with bar:
            walk = planned.run(args.steps, args.duration, on_step=on_step)
        INTERRUPTS.progress = None
        result, summary = walk.result, walk.summary
        if not args.quiet:
            print(output.summary_text(summary))
        elif result.status != "walking":
            print(_status_line(summary), file=sys.stderr)
        if json_path is not None:
            output.write_json(json_path, summary | {"settings": result.settings, "params": result.params})
        if run_dir is not None:
            from .plotting import figures

            written = run_dir.write(result, summary, [figures, *extras])
            if not args.quiet:
                print(f"wrote {', '.join(str(p) for p in written)}")
    finally:
        INTERRUPTS.progress = None
        if run_dir is not None:
            run_dir.close()
    if interrupt_requested():
        return EXIT_INTERRUPTED
    return result.exit_code()


def _cycle(args) -> int:
    from . import output
    from .cases import settings_table
    from .periodic import find_cycle
    from .settings import parse_assignments

    args.steps = args.duration = None
    _apply_config(args)
    settings, model_params = settings_table(args.case).resolve(args.case, args.overrides | parse_assignments(args.set))
    json_path = output.check_json_path(args.json) if args.json is not None else None
    result = find_cycle(args.case, settings, model_params)  # a setting a stride map refuses: ValueError, before work
    print(result.text())
    if result.status != "converged":
        print(f"bipedsim: {args.case}: cycle {result.status} ({result.reason})", file=sys.stderr)
    if json_path is not None:  # whatever the status: an interrupted search keeps its best point
        output.write_json(json_path, result.to_json() | {"settings": settings, "params": model_params})
    if result.status == "interrupted" or interrupt_requested():
        return EXIT_INTERRUPTED
    return 0 if result.status == "converged" else 3


def _optimize(args) -> int:
    from . import output
    from .cases import settings_table, walker_for
    from .settings import check_number, parse_assignments
    from .walkers import optimizer_of

    args.steps = args.duration = None
    _apply_config(args)
    walker = optimizer_of(walker_for(args.case))
    speed = check_number("--speed", args.speed, "positive", "m/s", "the gait's mean forward speed")
    assigned = args.overrides | parse_assignments(args.set)
    options = {k: check_number(f"optimizer option {k}", v, "nonnegative", *walker.OPTIMIZE_OPTIONS[k][1:3])
               for k, v in assigned.items() if k in walker.OPTIMIZE_OPTIONS}
    try:
        settings, model_params = settings_table(args.case).resolve(
            args.case, {k: v for k, v in assigned.items() if k not in options})
    except ValueError as exc:
        if str(exc).startswith("unknown setting"):
            raise ValueError(f"{exc}; the optimizer's options: {', '.join(walker.OPTIMIZE_OPTIONS)}") from None
        raise
    if not args.out.endswith(".toml") or Path(args.out).is_dir():
        raise ValueError(f"--out {args.out!r}: the case file is a TOML file: give a file name ending in .toml")
    out = Path(args.out)
    json_path = output.check_json_path(args.json) if args.json is not None else None
    try:
        report = walker.optimize_case(args.case, settings, model_params, speed=speed, out=out,
                                      options=options, vary=args.vary)
    except RuntimeError as exc:  # the optimizer did not converge, or its start does not walk
        print(f"bipedsim: optimize {args.case}: {exc}", file=sys.stderr)
        return EXIT_FELL  # 3: the run (here the optimization) did not succeed
    print("\n".join(f"{k}: {format(v, '.6g') if isinstance(v, float) else v}" for k, v in report.items()))
    if json_path is not None:
        output.write_json(json_path, report)
    if report.get("check_status", "walking") != "walking":  # written (its header says so), but it does not walk
        print(f"bipedsim: optimize {args.case}: the optimized gait does not walk under the runtime "
              f"({report['check_status']}): {out} is written for inspection", file=sys.stderr)
        return EXIT_FELL
    return 0


def _sweep(args) -> int:
    from .settings import parse_assignments
    from .sweeps import Sweep, parse_grid, parse_ranges, report, run_sweep

    spec = Sweep.make(args.case, parse_grid(args.grid), parse_ranges(args.range), args.random, args.seed,
                      parse_assignments(args.set), args.steps, args.duration, args.cycle)
    table = run_sweep(spec, args.workers, args.dask, args.out, args.resume, args.plot)
    print(report(table, args.out))
    return EXIT_INTERRUPTED if table.attrs["interrupted"] else 0


def _apply_config(args) -> None:
    """--config FILE: the case, settings, --at changes and run length from the file (--set wins,
    --steps / --duration replace, --at adds)."""
    args.overrides, args.file_changes = {}, []
    if args.config is None:
        if args.case is None:
            raise ValueError("run needs a case (`python -m bipedsim cases`) or --config FILE")
        return
    from .config import load_config

    cfg = load_config(args.config)
    if args.case is not None and args.case != cfg["case"]:
        raise ValueError(f"--config {args.config} is for case {cfg['case']}, not {args.case}")
    args.case, args.overrides, args.file_changes = cfg["case"], cfg["overrides"], cfg["changes"]
    if args.steps is None and args.duration is None:
        args.steps, args.duration = cfg["steps"], cfg["duration"]


def _field_extras(args) -> list:
    """--export opensim and --animate: writers of files into the run directory (checked now)."""
    extras = []
    if (args.export or args.animate) and args.out is None:
        raise ValueError("--export and --animate write into the run directory: give --out DIR")
    if args.export == "opensim":
        from .opensim_export import export_opensim, require_opensim

        require_opensim()
        extras.append(export_opensim)
    if args.animate:
        from .animation import animate, check_animation_path

        check_animation_path("walk.gif", args.speed)  # a bad --speed is bad input, before the run
        name = "walk.mp4"
        try:
            check_animation_path(name, args.speed)
        except ValueError:  # no imageio-ffmpeg: a GIF
            name = "walk.gif"
        extras.append(lambda r, d: [animate(r, d / name, speed=args.speed)["path"]])
    return extras


def _animate(args) -> int:
    from . import output
    from .animation import animate, check_animation_path
    from .cases import settings_table, walker_for
    from .config import run_record
    from .settings import ChangeSchedule, parse_assignments, parse_changes

    _apply_config(args)
    walker = walker_for(args.case)
    settings, model_params = settings_table(args.case).resolve(args.case, args.overrides | parse_assignments(args.set))
    changes = args.file_changes + parse_changes(args.at)
    ChangeSchedule(changes, walker.SETTINGS, walker.CHANGEABLE)
    path = check_animation_path(args.out, args.speed, args.fps)
    if path.exists() and not path.is_file():
        raise ValueError(f"--out {args.out} exists and is not a file")
    with output.progress(desc=args.case, unit=" steps") as bar:
        result = walker.run(args.case, settings, model_params, steps=args.steps, duration=args.duration,
                            on_step=lambda r: bar.update(1), changes=changes)
    result.extra["run"] = run_record(args.case, args.steps, args.duration, changes)
    info = animate(result, path, speed=args.speed, fps=args.fps)
    print(f"wrote {info['path']}: {info['frames']} frames of {info['simulated_s']:.2f} s simulated "
          f"({result.status}), rendered in {info['render_s']:.1f} s")
    return result.exit_code()


def _cases(args) -> int:
    from .cases import walkers

    print(f"{'case':<15} {'model':<9} source")
    for w in walkers().values():
        for case in w.CASES:
            print(f"{case:<15} {w.MODEL:<9} {w.CASE_SOURCES[case]}")
    return 0


def _build(args) -> int:
    from .libraries import build

    built = build()
    if built is None:
        print("bipedsim: no C compiler found; the runtime will use CasADi's serialized functions", file=sys.stderr)
        return 0
    for name, lib in built.items():
        print(f"{name}: {lib}")
    return 0


def _bench(args) -> int:
    from .generated import installed
    from .output import check_json_path

    if installed():  # it times the code generation and sympy's lambdify too
        print("bipedsim: bench needs a source checkout (`pip install -e '.[codegen,bench]'`): it times the code "
              "generation too, and an installed wheel has no codegen/", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        from .bench import main as bench_main
    except ModuleNotFoundError as exc:  # an optional dependency
        print(f"bipedsim: bench needs {exc.name}: pip install -e '.[codegen,bench]'", file=sys.stderr)
        return EXIT_BAD_INPUT

    if args.json is not None:
        check_json_path(args.json)
    return bench_main(quick=args.quick, json_path=args.json)


def _config_arguments(p) -> None:
    p.add_argument("--config", metavar="FILE", help="the case, settings, --at changes and run length from a TOML "
                   "file or a run's settings.json (--set wins over it)")


def main(argv=None) -> int:
    from . import __version__

    ap = argparse.ArgumentParser(prog="python -m bipedsim", description="Planar biped models, compiled.")
    ap.add_argument("--version", action="version", version=f"bipedsim {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("summary", help="coordinates, points and parameters of the generated models")
    p.add_argument("models", nargs="*", help="model names (default: all)")
    p.set_defaults(func=_summary)
    try:  # --help works without the generated models; a command that needs them says what to do
        from .walkers import walkers

        cases = "\n".join(f"  {w.MODEL}: {', '.join(w.CASES)}" for w in walkers().values())
        optimizers = ", ".join(w.MODEL for w in walkers().values() if w.optimize_case is not None)
        walker_help = "\n".join(w.RUN_HELP for w in walkers().values()) + "\n"
        missing = None
    except StaleModelError as exc:
        missing, walker_help, optimizers = exc, "", "unavailable"
        cases = f"  (unavailable: {exc})"

    p = sub.add_parser(
        "run", help="walk a case of a walker (the cases: `run --help`)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"cases:\n{cases}\n"
               "length: --steps N and --duration S may both be given: whichever is reached first ends the run\n"
               "  (neither: each walker's default, below).\n"
               "exit codes: 0 walking, 2 bad input (before any simulation), 3 fell, stalled (no step), max_steps\n"
               "  or error, 130 interrupted (Ctrl-C or SIGTERM: everything so far is analysed and written;\n"
               "  a second Ctrl-C aborts at once), 1 a bug.\n"
               f"{walker_help}"
               "docs/modelling.md gives each walker's settings and what they measured.")
    p.add_argument("case", nargs="?", help="the case (`python -m bipedsim cases`); optional with --config")
    _config_arguments(p)
    p.add_argument("--steps", type=int, help="steps to walk (default: the walker's)")
    p.add_argument("--duration", type=float, help="simulated seconds to walk")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="change a case, controller, initial-state or model setting (repeatable); "
                        "`params CASE` lists them")
    p.add_argument("--at", nargs=2, action="append", default=[], metavar=("TIME", "NAME=VALUE"),
                   help="change a controller setting during the run (repeatable): applied at the first step start "
                        "at or after TIME s (which step start: the walker's, below), recorded in the "
                        "JSON's changes and marked in the step table")
    p.add_argument("--out", metavar="DIR", help="write trajectory (.npz, .csv), events, summary and figures")
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no table, no summary")
    p.add_argument("--export", choices=["opensim"], help="also write an OpenSim model, motion, ground reactions "
                   "and joint moments into DIR (model.osim, motion.mot, grf.mot, ...; needs bipedsim[field])")
    p.add_argument("--animate", action="store_true", help="also write an animation, DIR/walk.mp4 (walk.gif "
                   "without imageio-ffmpeg)")
    p.add_argument("--speed", type=float, default=1.0, help="animation speed, a factor of real time (default 1)")
    p.set_defaults(func=_run)
    p = sub.add_parser("animate", help="walk a case and write its animation (a stick figure, .mp4 or .gif)")
    p.add_argument("case", nargs="?", help="the case; optional with --config")
    _config_arguments(p)
    p.add_argument("--steps", type=int, help="steps to walk")
    p.add_argument("--duration", type=float, help="simulated seconds to walk")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="change a setting (repeatable)")
    p.add_argument("--at", nargs=2, action="append", default=[], metavar=("TIME", "NAME=VALUE"),
                   help="change a controller setting during the run (as in run)")
    p.add_argument("--out", default="walk.mp4", metavar="FILE", help="walk.mp4 (default) or walk.gif")
    p.add_argument("--speed", type=float, default=1.0, help="a factor of real time (default 1)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of the file (default 25)")
    p.set_defaults(func=_animate)
    with_cycle = ", ".join(w.MODEL for w in walkers().values() if w.stride_problem is not None) \
        if missing is None else "unavailable"
    p = sub.add_parser("cycle", help="the periodic gait: a fixed point of the stride map (Newton), its period "
                       f"and Floquet multipliers ({with_cycle}; exit 0 converged, 2 bad input, 3 not converged or "
                       "fell, 130 interrupted)")
    p.add_argument("case", nargs="?", help="the case (`python -m bipedsim cases`); optional with --config")
    _config_arguments(p)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="change a setting (repeatable)")
    p.add_argument("--json", metavar="FILE", help="write fixed_point, period_steps, period_time, multipliers, "
                   "max_multiplier, residual, status as JSON")
    p.set_defaults(func=_cycle)
    p = sub.add_parser("optimize", help="controller constants of a gait at a given speed, as a case file "
                       f"(walkers with an optimizer: {optimizers}; docs/modelling.md, Gait optimization)")
    p.add_argument("case", nargs="?", help="the case to start from; optional with --config")
    _config_arguments(p)
    p.add_argument("--speed", type=float, required=True, help="the gait's mean forward speed, m/s")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a setting of the case, or an option of the optimizer (repeatable; docs/modelling.md)")
    p.add_argument("--vary", nargs="+", action="extend", default=[], metavar="NAME",
                   help="the settings to optimize (for walkers whose optimizer searches over settings)")
    p.add_argument("--out", required=True, metavar="F.toml", help="the case file to write (`run --config F.toml`)")
    p.add_argument("--json", metavar="FILE", help="write the optimizer's report as JSON")
    p.set_defaults(func=_optimize)
    p = sub.add_parser("sweep", help="walk a case at every point of a grid or random sample, in parallel, into "
                       "DIR/results.parquet (resumable) with figures", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="a row a point: its swept settings, the run's summary flattened (status, reason, fall_cause, "
                              "mean_speed,\n  settled_speed, settled_step_length, settled_cadence, "
                              "settled_double_support_fraction, ..., wall_time),\n  with --cycle max_multiplier and "
                              "cycle_status; a failed point is a row with its reason.\n"
                              "exit codes: 0 every point has a row, 2 bad input (before any point runs), 130 "
                              "interrupted\n  (the finished points are kept: --resume runs the others). docs/sweeps.md.")
    p.add_argument("case", help="the case (`python -m bipedsim cases`)")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=START:STOP:N|NAME=V1,V2,...",
                   help="a swept setting: N evenly spaced values from START to STOP, or the values listed "
                        "(repeatable: the grid is their product)")
    p.add_argument("--random", type=int, metavar="N", help="N random points, uniform in the --range boxes")
    p.add_argument("--range", action="append", default=[], metavar="NAME=LO:HI", help="a randomly swept setting")
    p.add_argument("--seed", type=int, default=0, help="the random points' seed (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a setting for every point")
    p.add_argument("--steps", type=int, help="steps to walk at each point")
    p.add_argument("--duration", type=float, help="simulated seconds to walk at each point")
    p.add_argument("--cycle", action="store_true", help="also find each point's periodic gait: max_multiplier")
    p.add_argument("--workers", type=int, help="worker processes (default: the cores; 1: in this process)")
    p.add_argument("--dask", metavar="ADDRESS|local", help="run on the dask cluster at ADDRESS, or on a "
                   "LocalCluster of --workers processes")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep.json, results.parquet, parts/, figures")
    p.add_argument("--resume", action="store_true", help="continue the sweep in DIR: only points without a row run")
    p.add_argument("--plot", action="append", metavar="QUANTITY", help="a column to draw (repeatable; default "
                   "settled_speed, settled_step_length, settled_cadence, cost_of_transport, max_multiplier, "
                   "those the table has)")
    p.set_defaults(func=_sweep)
    p = sub.add_parser("cases", help="every case and gait with its source (paper, table, figure)")
    p.set_defaults(func=_cases)
    for w in (walkers().values() if missing is None else ()):  # the walkers' own studies
        for command in w.COMMANDS:
            p = sub.add_parser(command.name, help=f"{w.MODEL}: {command.help}")
            command.arguments(p)
            p.set_defaults(func=command.run)
    p = sub.add_parser("params", help="list the settings of a case, or the parameters of a model")
    p.add_argument("name", help="a case or a model (`summary` lists the models)")
    p.set_defaults(func=_params)
    p = sub.add_parser("build", help="compile the generated C into shared libraries (cached under build/ in a "
                                        "checkout, else the user's cache directory; BIPEDSIM_BUILD_DIR moves it)")
    p.set_defaults(func=_build)
    p = sub.add_parser("bench", help="per-call costs of the compiled functions, from Python and in C")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--json", metavar="FILE", help="write every figure to FILE")
    p.set_defaults(func=_bench)
    words = sys.argv[1:] if argv is None else list(argv)
    if missing is not None and words and not words[0].startswith("-") and words[0] not in sub.choices:
        print(f"bipedsim: {missing}", file=sys.stderr)  # perhaps a walker's own command: its walkers are unavailable
        return EXIT_BAD_INPUT
    args = ap.parse_args(argv)
    warnings.formatwarning = lambda message, *_args, **_kw: f"bipedsim: warning: {message}\n"
    if missing is not None:
        print(f"bipedsim: {missing}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with interruptible():
            return args.func(args)
    except (ValueError, StaleModelError) as exc:
        print(f"bipedsim: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # the second Ctrl-C: abort at once
        print("bipedsim: aborted (second interrupt); nothing more was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of our output went away (`params case3 | head`): no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nor one at exit's flush
        return 128 + signal.SIGPIPE
