"""The command line: `python -m bipedsim {summary,params,build,bench} ...`."""

from __future__ import annotations

import argparse
import sys

from .generated import StaleModelError, model_names

EXIT_BAD_INPUT = 2


def _summary(args) -> int:
    from .model import load_model

    for name in args.models or model_names():
        print(load_model(name).summary())
    return 0


def _params(args) -> int:
    from .model import load_model

    model = load_model(args.model)
    print(f"{'name':<18} {'default':<12} {'unit':<8} description")
    for k, info in model.parameter_info.items():
        print(f"{k:<18} {info.default:<12.6g} {info.unit:<8} {info.description} ({info.domain})")
    return 0


def _build(args) -> int:
    from .backend import compiler, shared_library
    from .generated import check_current

    if compiler() is None:
        print("bipedsim: no C compiler found; the runtime will use CasADi's serialized functions", file=sys.stderr)
        return 0
    for name in model_names():
        check_current(name)
        print(f"{name}: {shared_library(name)}")
    return 0


def _bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(quick=args.quick, json_path=args.json)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bipedsim", description="Planar biped models, compiled.")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("summary", help="coordinates, points and parameters of the generated models")
    p.add_argument("models", nargs="*", help="model names (default: all)")
    p.set_defaults(func=_summary)
    p = sub.add_parser("params", help="list a model's parameters: names, defaults, units")
    p.add_argument("model")
    p.set_defaults(func=_params)
    p = sub.add_parser("build", help="compile the generated C into shared libraries (cached under build/)")
    p.set_defaults(func=_build)
    p = sub.add_parser("bench", help="per-call costs of the compiled functions, from Python and in C")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--json", metavar="FILE", help="write every figure to FILE")
    p.set_defaults(func=_bench)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, StaleModelError) as exc:
        print(f"bipedsim: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
