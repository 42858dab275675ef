"""``quadsim``: the project's command.

    quadsim scenarios
    quadsim run SCENARIO [--mode direct] [--bag PATH] [--overwrite] [--duration S] [--seed N]
                         [--controller adaptive|pd] [--set KEY=VALUE ...] [--quiet]

Exit codes: 0 the simulation ran (a vehicle that left the envelope is a result, reported in the
summary's status line, not an error); 2 bad arguments, scenario, parameters or bag path (one
line naming file, key and reason; nothing written).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from quadsim.scenario import ScenarioError, load_raw, load_scenario, shipped_scenarios

__all__ = ["main"]

EXIT_OK = 0
EXIT_USAGE = 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadsim", description="Quadrotor robust adaptive control simulator.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("scenarios", help="list the scenarios that ship, one line each")
    r = sub.add_parser("run", help="fly a scenario")
    r.add_argument("scenario", help="shipped scenario name or path to a YAML file")
    r.add_argument("--mode", choices=["direct"], default="direct", help="direct: the ROS-free loop")
    r.add_argument("--bag", metavar="PATH", help="write the run as a rosbag2 MCAP bag directory")
    r.add_argument("--overwrite", action="store_true", help="replace an existing bag at PATH")
    r.add_argument("--duration", type=float, metavar="S", help="simulated seconds (overrides the scenario)")
    r.add_argument("--seed", type=int, metavar="N", help="random seed (overrides the scenario)")
    r.add_argument(
        "--controller", choices=["adaptive", "pd"], help="controller type (overrides the scenario)"
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key by dotted path",
    )
    r.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def _cmd_scenarios() -> int:
    for name in shipped_scenarios():
        try:
            data, _ = load_raw(name)
            desc = str(data.get("description", ""))
        except ScenarioError as exc:
            desc = f"(unreadable: {exc})"
        print(f"{name:22} {desc}")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from quadsim.flight import fly
    from quadsim.summary import format_summary, summarize

    try:
        scenario = load_scenario(
            args.scenario, args.set, duration=args.duration, seed=args.seed, controller=args.controller
        )
    except ScenarioError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    sink = None
    if args.bag:
        from quadsim.bag import BagError
        from quadsim.record import BagSink

        try:
            sink = BagSink(args.bag, scenario, overwrite=args.overwrite)
        except (BagError, OSError) as exc:
            print(f"quadsim: cannot write bag: {exc}", file=sys.stderr)
            return EXIT_USAGE

    progress = None
    if not args.quiet and sys.stderr.isatty():

        def progress(k: int, log: object) -> None:
            print(f"\r t = {k * scenario.dt:7.2f} s", end="", file=sys.stderr, flush=True)

    try:
        result = fly(scenario, sink=sink, progress=progress)
    finally:
        if sink is not None:
            sink.close()
    if progress is not None:
        print(file=sys.stderr)
    print(format_summary(summarize(result), scenario.duration))
    if sink is not None:
        total = sum(sink.counts.values())
        print(f"bag {sink.path} ({total} messages on {len(sink.counts)} topics)")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadsim`` console script."""
    args = _parser().parse_args(argv)
    if args.command == "scenarios":
        return _cmd_scenarios()
    return _cmd_run(args)


if __name__ == "__main__":
    sys.exit(main())
