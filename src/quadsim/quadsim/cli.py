"""``quadsim``: the project's command.

    quadsim scenarios
    quadsim run SCENARIO [--mode processes|single|direct] [--bag PATH] [--overwrite]
                         [--duration S] [--seed N] [--controller CONTROLLER]
                         [--set KEY=VALUE ...] [--domain-id N] [--rtf R] [--timeout S] [--quiet]
                         [--foxglove [HOST:]PORT] [--foxglove-rate HZ] [--foxglove-wait S]
    quadsim params SCENARIO [--out FILE] [--rtf R] [...the same scenario options]
    quadsim controllers [CONTROLLER ...] [--output LEVEL]
    quadsim info BAG
    quadsim analyze BAG [BAG ...] [--out DIR] [--json] [--transient S]
    quadsim play BAG [--rate R] [--topics T ...] [--start S] [--duration D] [--loop] [--clock]
                     [--domain-id N] [--remap FROM:=TO ...] [--foxglove [HOST:]PORT]
    quadsim view [--domain-id N] [--namespace NS] [--scenario NAME] [--foxglove HOST:PORT]
    quadsim replay-check BAG [--nodes position,attitude] [--set KEY=VALUE ...] [--tolerance X]
    quadsim sweep (SCENARIO --runs N | --spec FILE) [--vary KEY=DIST ...] [--workers W] [--address ADDR]
                           [--out DIR] [--overwrite] [--transient S] [--fail-distance M]
                           [...the scenario options]
    quadsim rerun SWEEP_DIR INDEX [--mode processes|single|direct] [--bag PATH] [--overwrite]
    quadsim bench [CONTROLLER ...] [--suite NAME | --spec FILE] [--out DIR] [--trials N] [--workers W]

Exit codes: 0 the simulation ran (a vehicle that left the envelope is a result, reported in the
summary's status line, not an error); 1 the node graph failed (a node died, a message is
missing from the bag); 2 bad arguments, scenario, parameters or bag path (one line naming file,
key and reason; nothing written); 130 interrupted (SIGINT/SIGTERM; the bag is closed).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path

__all__ = ["main"]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_FAIL = 1
EXIT_INTERRUPTED = 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadsim", description="Quadrotor robust adaptive control simulator.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("scenarios", help="list the scenarios that ship, one line each")
    r = sub.add_parser("run", help="fly a scenario")
    _scenario_args(r)
    r.add_argument(
        "--mode",
        choices=["processes", "single", "direct"],
        default="processes",
        help="processes: each node in its own process (default); single: all nodes in this process; "
        "direct: the ROS-free loop",
    )
    r.add_argument("--bag", metavar="PATH", help="write the run as a rosbag2 MCAP bag directory")
    r.add_argument("--overwrite", action="store_true", help="replace an existing bag at PATH")
    r.add_argument(
        "--domain-id", type=int, metavar="N", help="join ROS domain N (default: a free one, localhost only)"
    )
    r.add_argument(
        "--rtf",
        type=float,
        metavar="R",
        help="free-running at R times real time instead of lockstep (node graph modes)",
    )
    r.add_argument(
        "--timeout", type=float, default=10.0, metavar="S", help="lockstep wait for a missing input, s"
    )
    r.add_argument("--log-dir", metavar="DIR", help="keep the params file and node logs here")
    r.add_argument(
        "--external",
        action="append",
        default=[],
        choices=["position_ctrl_node", "attitude_ctrl_node"],
        help="leave this controller node to one of your own (any language; started by you, with the "
        "printed params file and topics); the run gives up after --timeout s if none comes",
    )
    r.add_argument(
        "--plant",
        choices=["quadsim", "rotorpy"],
        default="quadsim",
        help="the simulator behind the ground-truth topics: quadsim (ours, default) or rotorpy "
        "(RotorPy 3.0.0; processes and single mode)",
    )
    r.add_argument(
        "--telemetry-rate",
        type=float,
        metavar="HZ",
        help="publish the four per-step telemetry topics at HZ (scenario key telemetry_rate; "
        "default: every step)",
    )
    r.add_argument("--quiet", action="store_true", help="no progress line")
    _foxglove_args(r)
    i = sub.add_parser("info", help="what a bag holds: topics, counts, rates, gaps, scenario, recovery")
    i.add_argument("bag", help="bag directory or .mcap file")
    an = sub.add_parser("analyze", help="metrics, the paper's figures and an HTML report of one or more bags")
    an.add_argument("bags", nargs="+", metavar="BAG", help="bag directories or .mcap files")
    an.add_argument("--out", metavar="DIR", help="output directory (default: next to the bag)")
    an.add_argument("--json", action="store_true", help="print the metrics as JSON")
    an.add_argument(
        "--transient", type=float, metavar="S", help="start transient excluded from windowed metrics"
    )
    pl = sub.add_parser("play", help="publish a bag's messages again with their timing and QoS")
    pl.add_argument("bag", help="bag directory or .mcap file")
    pl.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    pl.add_argument("--topics", nargs="+", default=[], metavar="T", help="only these topics")
    pl.add_argument("--start", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    pl.add_argument("--duration", type=float, metavar="D", help="play at most D seconds")
    pl.add_argument("--loop", action="store_true", help="repeat")
    pl.add_argument("--clock", action="store_true", help="publish /clock from the bag's times")
    pl.add_argument("--domain-id", type=int, metavar="N", help="ROS domain to publish on")
    pl.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO", help="publish FROM on TO")
    pl.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds until every topic has a subscriber before playing",
    )
    _foxglove_args(pl)
    v = sub.add_parser("view", help="serve the graph running on a ROS domain to Foxglove (until Ctrl-C)")
    v.add_argument("--domain-id", type=int, metavar="N", help="ROS domain to watch (default: ROS_DOMAIN_ID)")
    v.add_argument("--namespace", default="/quad", metavar="NS", help="vehicle namespace (default /quad)")
    v.add_argument("--scenario", metavar="NAME", help="draw this scenario's vehicle and planned path")
    _foxglove_args(v, always=True)
    rc = sub.add_parser(
        "replay-check", help="feed a bag's recorded controller inputs to fresh controller nodes and compare"
    )
    rc.add_argument("bag", help="bag directory or .mcap file (recorded by quadsim: it holds the scenario)")
    rc.add_argument("--nodes", default="position,attitude", help="comma-separated: position, attitude")
    rc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="change the scenario")
    rc.add_argument("--tolerance", type=float, default=0.0, help="largest accepted |difference| (default 0)")
    sw = sub.add_parser("sweep", help="Monte Carlo: fly N samples of a scenario's uncertainty set (ROS-free)")
    _scenario_args(sw, optional=True)
    sw.add_argument(
        "--spec",
        metavar="FILE",
        help="sweep spec file (YAML: scenario, runs, vary, grid, set, ...; quadsim.study.sweep); the options "
        "given here override it (--set and --vary add to it)",
    )
    sw.add_argument(
        "--runs", type=int, metavar="N", help="number of runs (per grid point with a spec's grid)"
    )
    sw.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=DIST",
        help="sample KEY (dotted, [i] for list entries) from uniform(lo,hi), normal(mean,std) or "
        "choice(a,b,...); KEY*=DIST scales and KEY+=DIST offsets the scenario's value",
    )
    sw.add_argument("--sample-seed", type=int, metavar="N", help="seed of the sampler (default 0)")
    sw.add_argument("--workers", type=int, metavar="W", help="local worker processes (default: the CPUs)")
    sw.add_argument("--address", metavar="ADDR", help="Dask distributed scheduler, e.g. tcp://host:8786")
    sw.add_argument("--out", metavar="DIR", help="output directory (default: out/sweep-SCENARIO)")
    sw.add_argument("--overwrite", action="store_true", help="replace an existing output directory")
    sw.add_argument(
        "--transient", type=float, metavar="S", help="start transient excluded from *_after metrics"
    )
    sw.add_argument(
        "--fail-distance",
        type=float,
        metavar="M",
        help="failure: |e| above M m after the transient (default 1)",
    )
    sw.add_argument("--no-figures", action="store_true", help="table and statistics only")
    sw.add_argument("--quiet", action="store_true", help="no progress line")
    rr = sub.add_parser("rerun", help="fly one run of a sweep again, by its index, and compare with its row")
    rr.add_argument("sweep", metavar="SWEEP_DIR", help="directory written by quadsim sweep")
    rr.add_argument("index", type=int, help="run index (the table's first column)")
    rr.add_argument("--mode", choices=["processes", "single", "direct"], default="processes")
    rr.add_argument("--bag", metavar="PATH", help="write the run as a bag")
    rr.add_argument("--overwrite", action="store_true", help="replace an existing bag at PATH")
    rr.add_argument("--domain-id", type=int, metavar="N", help="join ROS domain N")
    rr.add_argument("--timeout", type=float, default=10.0, metavar="S", help="lockstep wait, s")
    rr.add_argument("--tolerance", type=float, default=1e-9, help="largest accepted metric difference")
    rr.add_argument("--quiet", action="store_true", help="no progress line")
    from quadsim.study.bench_cli import add_parser as add_bench

    add_bench(sub)
    ct = sub.add_parser(
        "controllers", help="the controllers there are (shipped, registered), or what one string loads"
    )
    ct.add_argument("controller", nargs="*", help="controller strings to load and describe")
    ct.add_argument("--output", default="cmd_motor_speeds", help="a RotorPy template's output level")
    q = sub.add_parser("params", help="write the ROS 2 params file of every node for a scenario")
    _scenario_args(q)
    q.add_argument("--out", metavar="FILE", help="file to write (default: standard output)")
    q.add_argument(
        "--rtf",
        type=float,
        metavar="R",
        help="free-running at R times real time (the file `quadsim run --rtf R` uses) instead of lockstep",
    )
    q.add_argument(
        "--scenario-out",
        metavar="FILE",
        help="also write the scenario as resolved (overrides applied), for `recorder -p scenario:=FILE`",
    )
    q.add_argument(
        "--recorder",
        action="store_true",
        help="a recorder comes too (`recorder --ros-args -r __ns:=/quad -p bag:=PATH`): the nodes wait "
        "for it and the bag holds every message from step 0",
    )
    q.add_argument(
        "--plant",
        choices=["quadsim", "rotorpy"],
        default="quadsim",
        help="the plant node's section: dynamics_node (ours, default) or rotorpy_plant_node (RotorPy "
        "3.0.0, the file `quadsim run --plant rotorpy` uses; what it does not model goes to stderr)",
    )
    return p


def _scenario_args(r: argparse.ArgumentParser, optional: bool = False) -> None:
    helptext = "shipped scenario name or path to a YAML file"
    if optional:
        r.add_argument("scenario", nargs="?", help=helptext + " (or --spec)")
    else:
        r.add_argument("scenario", help=helptext)
    r.add_argument("--duration", type=float, metavar="S", help="simulated seconds (overrides the scenario)")
    r.add_argument("--seed", type=int, metavar="N", help="random seed (overrides the scenario)")
    r.add_argument(
        "--controller",
        metavar="CONTROLLER",
        help="adaptive | adaptive_integral | pd | se3, package.module:Class, path/file.py:Class or a "
        "registered name (overrides controller.type; `quadsim controllers` lists them)",
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key by dotted path",
    )


def _foxglove_args(p: argparse.ArgumentParser, always: bool = False) -> None:
    """--foxglove and its options (``always``: the command serves in any case, the flag only moves it)."""
    from quadsim.live import DEFAULT_ADDRESS, DEFAULT_MAX_RATE_HZ

    p.add_argument(
        "--foxglove",
        nargs=None if always else "?",
        const=None if always else DEFAULT_ADDRESS,
        default=DEFAULT_ADDRESS if always else None,
        metavar="[HOST:]PORT",
        help=f"serve the flight live on the Foxglove WebSocket protocol (default {DEFAULT_ADDRESS}; port 0: "
        "a free one)",
    )
    p.add_argument(
        "--foxglove-rate",
        type=float,
        default=DEFAULT_MAX_RATE_HZ,
        metavar="HZ",
        help=f"at most HZ messages per topic to Foxglove (default {DEFAULT_MAX_RATE_HZ:g}; 0: every message)",
    )
    if not always:
        p.add_argument(
            "--foxglove-wait",
            type=float,
            default=0.0,
            metavar="S",
            help="before starting, wait up to S seconds for a Foxglove client to subscribe",
        )


def _open_live(args: argparse.Namespace, scene, **kw):
    """The live view asked for by --foxglove, or None; an exit code instead (an int) when it
    cannot serve (one line printed: EXIT_USAGE) or Ctrl-C came while waiting for a client."""
    if getattr(args, "foxglove", None) is None:
        return None
    from quadsim.live import LiveError, open_live

    try:
        live = open_live(args.foxglove, scene, max_rate_hz=args.foxglove_rate, **kw)
    except LiveError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"foxglove: serving {live.server.url} (open it in Foxglove: Open connection, Foxglove WebSocket)",
          flush=True)  # fmt: skip
    wait = getattr(args, "foxglove_wait", 0.0)
    try:
        if wait > 0 and not live.wait_for_subscriber(wait):
            print(f"foxglove: no client subscribed within {wait:g} s; starting anyway", flush=True)
    except KeyboardInterrupt:  # Ctrl-C while waiting: nothing flew, nothing was written
        live.close()
        return EXIT_INTERRUPTED
    return live


_SHIPPED = {
    "adaptive": "the paper's laws (13), (14): position + attitude; gains in controller.position, .attitude",
    "adaptive_integral": "the same with an integral sliding term (not in the paper); controller.integral",
    "pd": "the PD-like terms of (13), (14) alone (adaptation off)",
    "se3": "Lee et al.'s geometric SE(3) controller: position + attitude; gains in controller.se3",
}


def _cmd_controllers(args: argparse.Namespace) -> int:
    from quad_common import controllers

    if not args.controller:
        print("shipped (controller.type, --controller; also controller.base under one of your own):")
        for name, what in _SHIPPED.items():
            print(f"  {name:20} {what}")
        registered = controllers.available()
        none = "" if registered else " none"
        print(f"registered (entry-point group {controllers.ENTRY_POINT_GROUP}):{none}")
        for name, value in registered.items():
            print(f"  {name:20} {value}")
        print("or any package.module:Class or path/to/file.py:Class (docs/controllers.md)")
        return EXIT_OK
    code = EXIT_OK
    for spec in args.controller:
        if controllers.is_shipped(spec):
            print(f"{spec}: shipped; {_SHIPPED[spec]}")
            continue
        try:
            loaded = controllers.load(spec, {"output": args.output})
        except controllers.ControllerError as exc:
            print(f"quadsim: {exc}", file=sys.stderr)
            code = EXIT_USAGE
            continue
        import inspect

        loop = "position" if loaded.level is controllers.Level.POSITION else "attitude"
        rate = f"controller.{loop}.rate"
        params = ", ".join(
            name if default is inspect.Parameter.empty else f"{name}={default!r}"
            for name, default in loaded.parameters.items()
        )
        adapter = f", through the {loaded.adapter} adapter (output {args.output})" if loaded.adapter else ""
        print(f"{spec}: {loaded.level.value}-level{adapter}, at {rate}")
        print(f"  source {loaded.source} (sha256 {loaded.source_hash[:12]})")
        print(f"  parameters (controller.params): {params or 'none'}")
    return code


def _cmd_scenarios() -> int:
    from quadsim.sim.scenario import ScenarioError, load_raw, shipped_scenarios

    for name in shipped_scenarios():
        try:
            data, _ = load_raw(name)
            desc = str(data.get("description", ""))
        except ScenarioError as exc:
            desc = f"(unreadable: {exc})"
        print(f"{name:22} {desc}")
    return EXIT_OK


def _load(args: argparse.Namespace):
    from quadsim.sim.scenario import load_scenario

    overrides = list(args.set)
    if getattr(args, "telemetry_rate", None) is not None:
        overrides.append(f"telemetry_rate={args.telemetry_rate!r}")
    scenario = load_scenario(
        args.scenario, overrides, duration=args.duration, seed=args.seed, controller=args.controller
    )
    from quad_common.controllers import ControllerError
    from quadsim.sim.flight import check_controllers
    from quadsim.sim.scenario import ScenarioError

    try:  # a controller that cannot be loaded or built is refused before anything flies
        check_controllers(scenario)
    except ControllerError as exc:
        raise ScenarioError(args.scenario, "controller.type", str(exc)) from None
    return scenario


def _cmd_info(args: argparse.Namespace) -> int:
    from quadsim.bags.format import BagError
    from quadsim.bags.info import bag_info, format_info

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if info.damage and info.messages == 0:  # damaged, and not one message readable
        print(f"quadsim: no message readable: {info.damage[0]}", file=sys.stderr)
        return EXIT_USAGE
    print(format_info(info))
    return EXIT_OK


def _cmd_play(args: argparse.Namespace) -> int:
    import signal

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from quadsim.bags.format import BagError
    from quadsim.bags.reader import BagReader
    from quadsim.graph.player import PlayOptions, parse_remaps, play

    try:
        options = PlayOptions(
            rate=args.rate,
            topics=tuple(args.topics),
            start=args.start,
            duration=args.duration,
            loop=args.loop,
            clock=args.clock,
            remaps=parse_remaps(args.remap),
            wait_for_subscribers=args.wait_for_subscribers,
        )
        BagReader(args.bag).close()
    except (ValueError, BagError) as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(f"quadsim: --domain-id: must lie in 0..232, got {args.domain_id}", file=sys.stderr)
        return EXIT_USAGE
    live = None
    if args.foxglove is not None:
        from quadsim.live import bag_live

        with BagReader(args.bag) as reader:
            scene, channels, namespace, note = bag_live(reader, args.topics or None)
        if note:
            print(f"foxglove: {note}", flush=True)
        live = _open_live(args, scene, namespace=namespace, channels=channels, fixers={})
        if isinstance(live, int):
            return live
    stop = []
    old = {s: signal.signal(s, lambda *_: stop.append(1)) for s in (signal.SIGINT, signal.SIGTERM)}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("player", context=ctx)
    try:
        tap = live.tap if live is not None else None
        stats = play(args.bag, options, node, should_stop=lambda: bool(stop), on_message=tap)
    except (ValueError, BagError) as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        node.destroy_node()
        ctx.try_shutdown()
        if live is not None:
            live.close()
        for s, h in old.items():
            signal.signal(s, h)
    played = sum(stats.counts.values())
    if stats.damage and played == 0:  # damaged, and not one message readable
        print(f"quadsim: no message readable: {stats.damage[0]}", file=sys.stderr)
        return EXIT_USAGE
    for line in stats.damage:  # what was not played, one line each
        print(f"quadsim: damaged: {line}", file=sys.stderr)
    state = "stopped" if stats.interrupted else "done"
    print(f"{state}: {played} messages on {len(stats.counts)} topics, {stats.clock} /clock")
    return EXIT_OK


def _cmd_replay(args: argparse.Namespace) -> int:
    from quadsim.bags.format import BagError
    from quadsim.graph.replay import ReplayError, format_result, replay_check
    from quadsim.sim.scenario import ScenarioError

    if not (args.tolerance >= 0.0):
        print(f"quadsim: --tolerance: must be >= 0, got {args.tolerance}", file=sys.stderr)
        return EXIT_USAGE
    try:
        result = replay_check(args.bag, [n.strip() for n in args.nodes.split(",") if n.strip()], args.set)
    except (BagError, ReplayError, ScenarioError) as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(format_result(result, args.tolerance))
    return EXIT_OK if result.passed(args.tolerance) else EXIT_FAIL


def _cmd_params(args: argparse.Namespace) -> int:
    from quadsim.graph.launch import node_parameters, write_params_file
    from quadsim.sim.scenario import ScenarioError

    try:
        scenario = _load(args)
    except ScenarioError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.rtf is not None and not 1e-3 <= args.rtf <= 1e3:
        print(f"quadsim: --rtf: must lie in [0.001, 1000], got {args.rtf}", file=sys.stderr)
        return EXIT_USAGE
    from quadsim.graph.plants import plant_choice, with_plant

    try:
        plant = plant_choice(args.plant, scenario)
    except ValueError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if plant.mapping is not None:
        print(plant.mapping.line(), file=sys.stderr)  # the file itself goes to stdout or --out
    lockstep = args.rtf is None
    params = with_plant(node_parameters(scenario, lockstep=lockstep, realtime_factor=args.rtf or 1.0), plant)
    # By hand there may be no recorder: do not wait for one, unless --recorder says one comes
    # (`recorder --ros-args -r __ns:=/quad -p bag:=PATH`): then the graph waits for it and keeps
    # within its window, as under the launcher, so the bag holds every message from step 0.
    from quadsim.graph.launch import RECORDER_WINDOW

    params[plant.node]["wait_for_nodes"] = [n for n in params if n != plant.node]
    params[plant.node]["recorder_window"] = RECORDER_WINDOW if args.recorder else 0
    for values in params.values():
        values["exit_when_done"] = True
        values["wait_for_recorder"] = bool(args.recorder)
    if args.scenario_out:
        import yaml

        from quad_common.params import to_mapping

        Path(args.scenario_out).write_text(yaml.safe_dump(to_mapping(scenario), sort_keys=False))
    if args.out:
        write_params_file(Path(args.out), params)
    else:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            print(write_params_file(Path(tmp) / "p.yaml", params).read_text(), end="")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from quadsim.sim.scenario import ScenarioError

    try:
        scenario = _load(args)
        if args.mode != "direct":
            from quadsim.graph.launch import node_parameters

            node_parameters(scenario)  # every value must have a ROS form: fail before flying
    except ScenarioError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.timeout is not None and not 0.01 <= args.timeout <= 3600:
        print(f"quadsim: --timeout: must lie in [0.01, 3600] s, got {args.timeout}", file=sys.stderr)
        return EXIT_USAGE
    if args.rtf is not None and not 1e-3 <= args.rtf <= 1e3:
        print(f"quadsim: --rtf: must lie in [0.001, 1000], got {args.rtf}", file=sys.stderr)
        return EXIT_USAGE
    if args.mode == "direct" and args.plant != "quadsim":
        print(f"quadsim: --plant {args.plant}: runs in processes or single mode", file=sys.stderr)
        return EXIT_USAGE
    live = None
    if args.foxglove is not None:
        from quadsim.live import scene_for

        live = _open_live(args, scene_for(scenario))
        if isinstance(live, int):
            return live
    try:
        if args.mode == "direct":
            return _run_direct(args, scenario, live=live)
        return _run_graph(args, scenario, live=live)
    finally:
        if live is not None:
            live.close()


def _progress_printer(args: argparse.Namespace):
    if args.quiet or not sys.stderr.isatty():
        return None

    def progress(info: dict) -> None:
        err = info.get("error")
        err_s = f"   |e| {err:6.3f} m (max {info.get('max_error', err):6.3f})" if err is not None else ""
        print(
            f"\r t = {info['t']:7.2f} s   {info['rtf']:5.2f}x real time{err_s}",
            end="",
            file=sys.stderr,
            flush=True,
        )

    return progress


def _cmd_sweep(args: argparse.Namespace) -> int:
    import dataclasses
    import shutil

    from quadsim.sim.scenario import ScenarioError
    from quadsim.study.sweep import SweepError, cpu_workers, run_sweep
    from quadsim.study.sweep_files import write_sweep

    try:
        plan = _sweep_plan(args)
        if args.seed is not None:
            plan = dataclasses.replace(plan, overrides=(*plan.overrides, f"seed={args.seed}"))
        base, _, _ = plan.base()
        scenarios = plan.scenarios()  # every sample valid before anything flies or is written
    except (SweepError, ScenarioError) as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out or f"out/sweep-{base.name}")
    if out.exists() and any(out.iterdir()) and not args.overwrite:
        print(f"quadsim: {out}: exists (use --overwrite to replace it)", file=sys.stderr)
        return EXIT_USAGE
    workers = args.workers if args.workers is not None else cpu_workers()
    show = not args.quiet and sys.stderr.isatty()

    def progress(done: int, total: int) -> None:
        if show:
            print(f"\r {done} of {total} runs", end="", file=sys.stderr, flush=True)

    try:
        result = run_sweep(
            plan, workers=workers, address=args.address, progress=progress, scenarios=scenarios
        )
    except SweepError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if show:
        print(file=sys.stderr)
    if out.exists():
        shutil.rmtree(out)
    files = write_sweep(result, out, figures=not args.no_figures)
    print(_format_sweep(out / "summary.json"))
    print("wrote " + ", ".join(str(p) for p in files.values()))
    return EXIT_OK


def _sweep_plan(args: argparse.Namespace):  # -> quadsim.study.sweep.SweepPlan
    """The plan of ``quadsim sweep``: the spec file's, with the options given on top, or the options'."""
    import dataclasses

    from quadsim.study.sweep import SweepError, SweepPlan, load_spec, parse_vary

    varies = tuple(parse_vary(v) for v in args.vary)
    if args.spec is None:
        if args.scenario is None or args.runs is None:
            raise SweepError("quadsim sweep: needs SCENARIO and --runs N, or --spec FILE")
        return SweepPlan(
            scenario=args.scenario,
            runs=args.runs,
            varies=varies,
            overrides=tuple(args.set),
            controller=args.controller,
            duration=args.duration,
            seed=args.sample_seed if args.sample_seed is not None else 0,
            transient=args.transient,
            fail_distance=args.fail_distance if args.fail_distance is not None else 1.0,
        )
    plan = load_spec(args.spec)
    given = {
        "scenario": args.scenario,
        "runs": args.runs,
        "controller": args.controller,
        "duration": args.duration,
        "seed": args.sample_seed,
        "transient": args.transient,
        "fail_distance": args.fail_distance,
    }
    plan = dataclasses.replace(plan, **{k: v for k, v in given.items() if v is not None})
    return dataclasses.replace(plan, varies=plan.varies + varies, overrides=plan.overrides + tuple(args.set))


def _format_sweep(summary_path: Path) -> str:
    import json

    s = json.loads(summary_path.read_text())
    fr = s["failure_rate"]
    lines = [
        f"sweep of {s['scenario']} (controller {s['controller']}): {s['runs']} runs, "
        f"{s['wall_time_s']:.2f} s on {s['engine']} ({s['runs_per_second']:.1f} runs/s, "
        f"{s['vehicle_steps_per_second']:.3g} vehicle-steps/s)",
        f"varied: {', '.join(s['varies']) or 'nothing'}; seeds: {s['seeds']}",
        *(f"grid: {', '.join(g['keys'])} in {g['values']}" for g in s.get("grid", [])),
        f"failed {s['failed']} of {s['runs']} = {fr['rate']:.1%} (95 % CI {fr['low']:.1%}-{fr['high']:.1%}); "
        f"{s['failure_criterion']}",
        f"{'metric':22}{'mean':>10}{'p5':>10}{'p50':>10}{'p95':>10}{'max':>10}",
    ]
    for key, st in s["statistics"].items():
        if st.get("n"):
            lines.append(f"{key:22}" + "".join(f"{st[k]:10.4g}" for k in ("mean", "p5", "p50", "p95", "max")))
    paths = s.get("paths", {})
    if paths:
        lines.append(f"paths: {paths['batched']} runs batched, {paths['single']} on the single-vehicle loop")
    for why, n in s["unbatched_runs"].items():
        lines.append(f"{n} runs flown one by one (not batched): {why}")
    for name, src in s.get("controller_sources", {}).items():
        lines.append(f"controller {name}: {src}")
    lines.append(f"worst runs: {', '.join(str(i) for i in s['worst_runs'])}")
    return "\n".join(lines)


def _cmd_rerun(args: argparse.Namespace) -> int:
    from quadsim.sim.scenario import ScenarioError
    from quadsim.study.sweep import SweepError, run_metrics
    from quadsim.study.sweep_files import compare_row, load_sweep

    try:
        plan, samples, table = load_sweep(args.sweep)
        if not 0 <= args.index < plan.total:
            raise SweepError(f"INDEX: must lie in 0..{plan.total - 1}, got {args.index}")
        scenario = plan.scenarios(samples)[args.index]
    except (SweepError, ScenarioError) as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    from quadsim.sim.config import same_controller
    from quadsim.study.sweep_files import recorded_controller_sources

    why = same_controller(scenario, recorded_controller_sources(args.sweep).get(scenario.controller.type))
    if why is not None:
        print(f"quadsim: {args.sweep}: {why}", file=sys.stderr)
        return EXIT_USAGE
    if not (args.tolerance >= 0.0):
        print(f"quadsim: --tolerance: must be >= 0, got {args.tolerance}", file=sys.stderr)
        return EXIT_USAGE
    sample = ", ".join(f"{k}={v}" for k, v in samples[args.index].items())
    print(f"run {args.index} of {args.sweep}: {sample}")
    results: list = []
    args.rtf = None
    args.log_dir = None
    code = (
        _run_direct(args, scenario, results.append)
        if args.mode == "direct"
        else _run_graph(args, scenario, results.append)
    )
    if code != EXIT_OK or not results:
        return code
    diff = compare_row(run_metrics(results[0], plan.transient, plan.fail_distance), table[args.index])
    key = max(diff, key=lambda k: diff[k])
    if diff[key] <= args.tolerance:
        print(
            f"matches row {args.index} of the sweep table: largest metric difference {diff[key]:.3g} ({key})"
        )
        return EXIT_OK
    bad = ", ".join(f"{k} {v:.3g}" for k, v in diff.items() if v > args.tolerance)
    print(f"DIFFERS from row {args.index} of the sweep table: {bad}")
    return EXIT_FAIL


def _run_direct(args: argparse.Namespace, scenario, on_result=None, live=None) -> int:
    from quadsim.sim.record import BagSink, fly_recorded
    from quadsim.study.summary import format_summary, summarize

    sink = None
    if args.bag:
        from quadsim.bags.format import BagError

        try:
            sink = BagSink(args.bag, scenario, overwrite=args.overwrite)
        except (BagError, OSError) as exc:
            print(f"quadsim: cannot write bag: {exc}", file=sys.stderr)
            return EXIT_USAGE
    live_sink = None
    if live is not None:
        from quadsim.live.feed import LiveSink

        if sink is not None:
            sink.writer = live.tapped(sink.writer)
        else:
            live_sink = LiveSink(live.tap)

    progress = None
    if not args.quiet and sys.stderr.isatty():

        def progress(k: int, log: object) -> None:
            print(f"\r t = {k * scenario.dt:7.2f} s", end="", file=sys.stderr, flush=True)

    from quad_common.controllers import ControllerFault
    from quadsim.bags.format import BagWriteError

    try:
        result = fly_recorded(scenario, sink, sink=live_sink, progress=progress)
    except BagWriteError as exc:
        if progress is not None:
            print(file=sys.stderr)
        print(
            f"quadsim: {exc.strerror} ({exc.filename}): the flight was stopped; the bag is readable up "
            f"to its last complete chunk (quadsim info {args.bag})",
            file=sys.stderr,
        )
        return EXIT_FAIL
    except ControllerFault as exc:
        _report_fault(exc, args.bag if sink is not None else None, progress is not None)
        return EXIT_FAIL
    if progress is not None:
        print(file=sys.stderr)
    if on_result is not None:
        on_result(result)
    print(format_summary(summarize(result), scenario.duration))
    if sink is not None:
        total = sum(sink.counts.values())
        print(f"bag {sink.path} ({total} messages on {len(sink.counts)} topics)")
    return EXIT_OK


def _say_external(args: argparse.Namespace, scenario, params_file: Path, domain_id: int) -> None:
    """What a node of one's own must do to take the place of each ``--external`` node."""
    from quad_common.topics import by_key, node_topics
    from quadsim.sim.config import graph_config

    position_loop = not graph_config(scenario).full

    def names(keys: tuple[str, ...]) -> str:
        return ", ".join(f"/quad/{by_key(k).name} ({by_key(k).type_name})" for k in keys)

    env = f"ROS_DOMAIN_ID={domain_id}"
    if args.domain_id is None:  # the launcher's own domain: discovery on this machine only
        env += " ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
    for node in args.external:
        ins, outs = node_topics(node, position_loop)
        print(f"--external {node}: start your node now as /quad/{node}, with {env},")
        print(f"  its parameters: --ros-args -r __ns:=/quad --params-file {params_file}")
        print(f"  it subscribes {names(ins)}")
        print(f"  and publishes, at each of its steps, stamped with the step's time: {names(outs)}")
    print(f"  (the lockstep rule: docs/graph.md; waiting up to {args.timeout:g} s for it)", flush=True)


def _report_fault(exc: BaseException, bag: str | None, newline: bool) -> None:
    """A controller's failure in flight: one line naming it, then the user's own traceback."""
    import traceback

    if newline:
        print(file=sys.stderr)
    kept = f"; the bag holds the flight up to it (quadsim info {bag})" if bag else ""
    print(f"quadsim: {exc}{kept}", file=sys.stderr)
    if exc.__cause__ is not None:
        traceback.print_exception(exc.__cause__, file=sys.stderr)


def _run_graph(args: argparse.Namespace, scenario, on_result=None, live=None) -> int:
    import shutil
    import tempfile

    from quadsim.bags.format import BagError
    from quadsim.graph.fly import fly_graph
    from quadsim.graph.launch import LaunchError
    from quadsim.graph.plants import plant_choice
    from quadsim.sim.record import LOCKSTEP, free_running, open_bag
    from quadsim.study.summary import format_summary, result_from_bag, summarize

    plant = plant_choice(getattr(args, "plant", "quadsim"), scenario)
    if plant.mapping is not None:
        print(plant.mapping.line(), flush=True)
    tmp = None
    bag_path = args.bag
    if not bag_path:
        tmp = tempfile.mkdtemp(prefix="quadsim-bag-")
        bag_path = str(Path(tmp) / "run")
    try:
        pace = LOCKSTEP if args.rtf is None else free_running(args.rtf)
        writer = open_bag(bag_path, scenario, mode=args.mode, pace=pace, overwrite=args.overwrite)
    except (BagError, OSError) as exc:
        print(f"quadsim: cannot write bag: {exc}", file=sys.stderr)
        return EXIT_USAGE
    external = getattr(args, "external", [])
    progress = _progress_printer(args)
    try:
        try:
            flight = fly_graph(
                scenario,
                writer,
                plant=plant,
                external=external,
                tap=None if live is None else live.tapped,
                mode=args.mode,
                domain_id=args.domain_id,
                lockstep=args.rtf is None,
                timeout=args.timeout,
                realtime_factor=args.rtf or 1.0,
                progress=progress,
                log_dir=Path(args.log_dir) if args.log_dir else None,
                on_start=_say_started,
                on_params=partial(_say_external, args, scenario) if external else None,
                stall_timeout=args.timeout if external else None,
            )
        except LaunchError as exc:
            print(f"quadsim: {exc}", file=sys.stderr)
            return EXIT_USAGE
        run, label = flight.run, flight.label
        if writer.failed is not None:
            print(f"quadsim: {run.reason}", file=sys.stderr)
            return EXIT_FAIL
        if progress is not None:
            print(file=sys.stderr)
        highband = on_result is not None
        result = result_from_bag(bag_path, scenario, flight.status, run.wall_time, highband=highband)
        if on_result is not None and run.exit_code == 0:
            on_result(result)
        summary = summarize(result)
        if label is not None:
            summary = dataclasses.replace(summary, controller=label)
        print(format_summary(summary, scenario.duration, _phases(run)))
        print(f"{'topic':42} {'messages':>9}")
        for name, count in run.counts.items():
            print(f"{name:42} {count:9d}")
        if run.foreign:
            left_out = sum(n for by in run.foreign.values() for n in by.values())
            print(
                f"left out of the bag: {left_out} messages of other publishers on the contract topics "
                f"{json.dumps(run.foreign, sort_keys=True)}"
            )
        extra = f", {run.timeouts} lockstep timeouts" if run.timeouts else ""
        if args.rtf is not None and run.missing:
            extra += f", {sum(run.missing.values())} due messages skipped (free-running)"
        print(f"mode {run.mode}: {run.status}{extra}" + (f" -- {run.reason}" if run.reason else ""))
        if run.fault is not None and run.fault.__cause__ is not None:
            import traceback

            traceback.print_exception(run.fault.__cause__, file=sys.stderr)
        if run.exit_code != 0 and run.log_dir is not None:
            print(f"node logs: {run.log_dir}")
        if tmp is None:
            print(f"bag {bag_path} ({sum(run.counts.values())} messages on {len(run.counts)} topics)")
        return run.exit_code
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _phases(run) -> tuple[float, float] | None:
    """(start-up, end) of a graph run, s: from this process's start to the first step, and from
    the last step to now (the summary printed); None when time never started."""
    if run.started_at is None:
        return None
    now = time.monotonic()
    began = now - _process_age()
    return run.started_at - began, now - (run.last_step_at or run.started_at)


def _process_age() -> float:
    """s since this process started (the kernel's start time, 10 ms ticks; Linux), or since the
    launcher started when /proc says nothing."""
    import os

    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        start = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22: ticks after boot
        return max(0.0, time.clock_gettime(time.CLOCK_BOOTTIME) - start)
    except (OSError, ValueError, IndexError):
        return time.monotonic() - _T0


_T0 = time.monotonic()
"""When this module was imported (the fallback of :func:`_process_age`)."""


def _say_started(run) -> None:
    where = f"; node logs in {run.log_dir}" if run.log_dir is not None else ""
    print(f"time started ({run.mode}{where})", flush=True)


def _may_fork_nodes(argv: Sequence[str]) -> bool:
    """Whether ``argv`` asks for ``run`` in processes mode on our plant (the defaults), judged from
    the words alone, before the parser is built (it imports the live view's defaults): the node
    server then starts first thing (start-up, issue 15). A wrong guess costs only time: the
    launcher starts the server anyway when it forks the nodes, and a server not used ends with
    this process."""
    if not argv or argv[0] != "run" or "-h" in argv or "--help" in argv:
        return False
    refused = {"--mode": ("single", "direct"), "--plant": ("rotorpy",)}
    for i, word in enumerate(argv):
        option, eq, value = word.partition("=")
        if not eq:
            value = argv[i + 1] if i + 1 < len(argv) else ""
        if value in refused.get(option, ()):
            return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadsim`` console script."""
    words = sys.argv[1:] if argv is None else list(argv)
    if _may_fork_nodes(words):
        from quadsim.graph.nodes import warm_up

        warm_up()  # the server the nodes are forked from imports them meanwhile
    code = None
    try:
        args = _parser().parse_args(words)
        code = _dispatch(args)
        return code
    except BrokenPipeError:  # `quadsim info BAG | head`: the reader left, not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    finally:
        if "quad_ros.forkstart" in sys.modules:  # the node server, if it was started: reaped
            sys.modules["quad_ros.forkstart"].shutdown()
        if argv is None:  # the command itself, which exits next (not a caller's test process)
            # The collector's passes over every object (numpy, rclpy, the bag's) at interpreter
            # exit took 0.2-0.8 s of a short run's end (issue 24); frozen, the objects are
            # still finalised, only not searched for cycles.
            import gc

            gc.freeze()
            if code is not None and words[:1] == ["run"]:
                _exit_now(code)


def _exit_now(code: int) -> None:
    """End the process at once with ``code``, its output flushed: what is left after a run (the
    interpreter's teardown of numpy, rclpy and Fast DDS, 0.15 s of a 0.1 s run's end here, issue
    24) does nothing for it. Only for ``quadsim run`` itself: its bag is closed, its node logs and
    temporary directories are handled in ``finally`` blocks, and the node server is reaped."""
    import os

    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "scenarios":
        return _cmd_scenarios()
    if args.command == "controllers":
        return _cmd_controllers(args)
    if args.command == "params":
        return _cmd_params(args)
    if args.command == "info":
        return _cmd_info(args)
    if args.command == "replay-check":
        return _cmd_replay(args)
    if args.command == "play":
        return _cmd_play(args)
    if args.command == "view":
        from quadsim.live.view import run_view

        return run_view(args)
    if args.command == "sweep":
        return _cmd_sweep(args)
    if args.command == "rerun":
        return _cmd_rerun(args)
    if args.command == "bench":
        from quadsim.study.bench_cli import command

        return command(args)
    if args.command == "analyze":
        from quadsim.study.analyze import analyze

        if args.transient is not None and not args.transient >= 0.0:
            print(f"quadsim: --transient: must be >= 0 s, got {args.transient}", file=sys.stderr)
            return EXIT_USAGE
        return analyze([Path(b) for b in args.bags], Path(args.out) if args.out else None, args.json,
                       args.transient)  # fmt: skip
    return _cmd_run(args)


if __name__ == "__main__":
    sys.exit(main())
