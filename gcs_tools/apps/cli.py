"""`bicopter-gcs` (fly, log, logs, score, plot, compare, view) and `bicopter-demo`.

Exit codes: 0 done, 1 the flight or the log failed (refusal, timeout, lost vehicle, unreadable log),
2 a bad command line or input file. Errors are one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from gcs_tools.defaults import DEFAULT_CONNECT, VIEW_GRPC_PORT, VIEW_LIVE_WINDOW_S, VIEW_TRAIL_S, VIEW_WEB_PORT
from sitl import __version__
from sitl.util.arguments import nonnegative_float, port_number, positive_float, progress_printer, whole_number


def gcs_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bicopter-gcs",
        description="Ground-station tools over MAVLink (PX4 conventions): fly scripted missions, log telemetry "
                    "as .tlog, score tracking, plot and compare flights.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    fly = sub.add_parser("fly", help="fly a mission: circle, figure8, a WPL/.plan file or a CSV of targets",
                         description="Wait for the vehicle, set parameters, upload or stream the mission, arm, take "
                                     "off, fly it, land and wait for disarm, printing progress.")
    fly.add_argument("mission", metavar="MISSION",
                     help="circle | figure8 | FILE (QGC WPL 110 text, .plan JSON, or .csv of t,x,y,z NED targets)")
    fly.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                     help="udpin:HOST:PORT or udpout:HOST:PORT (default: %(default)s)")
    fly.add_argument("--controller", choices=("lqr", "lqg"), help="set BIC_LQG before the flight (default: leave)")
    fly.add_argument("--payload", type=nonnegative_float, metavar="KG",
                     help="attach the paper's payload with this mass (0 drops it; default: leave)")
    fly.add_argument("--log", type=Path, metavar="FILE", help="record everything received and sent as a .tlog")
    fly.add_argument("--duration", type=positive_float, default=20.0,
                     help="seconds of circle or figure-8 (default: %(default)s)")
    fly.add_argument("--scale", type=positive_float, default=1.0,
                     help="size factor of the circle/figure-8 (default: 1)")
    fly.add_argument("--altitude", type=positive_float, default=2.0,
                     help="altitude of the circle/figure-8 above home [m] (default: %(default)s)")
    fly.add_argument("--rate", type=positive_float, default=50.0,
                     help="setpoint and scored-telemetry rate [Hz of vehicle time] (default: %(default)s)")
    fly.add_argument("--timeout", type=positive_float, default=300.0,
                     help="longest flight phase [s of vehicle time] (default: %(default)s)")
    fly.add_argument("--wait", type=positive_float, default=30.0,
                     help="how long to wait for the vehicle [s] (default: %(default)s)")
    fly.add_argument("--pacing", choices=("auto", "on", "off"), default="auto",
                     help="pace a vehicle in client-paced lockstep (bicopter-sitl --paced) one setpoint period at "
                          "a time, for a flight that is the same on every run: auto = if it is (default), on = "
                          "insist, off = never")

    log = sub.add_parser("log", help="record the MAVLink stream (and/or Zenoh) to a .tlog until stopped",
                         description="Record every MAVLink frame as a standard .tlog (flushed every 0.5 s), count "
                                     "sequence gaps per source, survive vehicle restarts; SIGINT/SIGTERM stop it "
                                     "cleanly.")
    log.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                     help="udpin:HOST:PORT or udpout:HOST:PORT (default: %(default)s)")
    log.add_argument("--out", type=Path, required=True, metavar="FILE.tlog", help="the .tlog to write")
    log.add_argument("--csv", type=Path, metavar="DIR", help="also write one CSV per message type into DIR")
    log.add_argument("--zenoh", metavar="ENDPOINT",
                     help="also record the bicopter/** Zenoh key space from this endpoint (e.g. tcp/127.0.0.1:7447) "
                          "into FILE.zenoh.jsonl")
    log.add_argument("--zenoh-only", action="store_true", help="record Zenoh only (no MAVLink)")
    log.add_argument("--duration", type=positive_float, help="stop after this many wall seconds")

    logs = sub.add_parser("logs", help="the vehicle's own flight logs (ULog) over MAVLink: list, download",
                          description="List the ULog flight logs the vehicle keeps, or download one byte for byte "
                                      "(LOG_REQUEST_LIST / LOG_REQUEST_DATA, as QGroundControl's Onboard Logs).")
    logs.add_argument("action", choices=("list", "download"))
    logs.add_argument("log_id", nargs="?", default="latest", metavar="ID",
                      help="download: the log's id from the list, or 'latest' (the default)")
    logs.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                      help="udpin:HOST:PORT or udpout:HOST:PORT (default: %(default)s)")
    logs.add_argument("--out", type=Path, metavar="PATH",
                      help="download: the file (default: log_ID.ulg here; a directory: log_ID.ulg in it)")
    logs.add_argument("--wait", type=positive_float, default=30.0, metavar="S",
                      help="wall seconds to wait for the vehicle (default: %(default)s)")
    logs.add_argument("--json", action="store_true", help="list: print JSON instead of a table")

    ping = sub.add_parser("ping", help="wait for a vehicle's heartbeat and say who answered",
                          description="Send heartbeats and wait for the vehicle's own: exit 0 with its system id, "
                                      "mode and arming state, 1 when none comes within --timeout (the container "
                                      "image's health check).")
    ping.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                      help="udpin:HOST:PORT or udpout:HOST:PORT (default: %(default)s)")
    ping.add_argument("--timeout", type=positive_float, default=10.0, metavar="S",
                      help="wall seconds to wait (default: %(default)s)")

    router = sub.add_parser("router", help="a Zenoh router for vehicles and subscribers to meet at",
                            description="Run a Zenoh router (zenohd's role, from the Python binding) until stopped: "
                                        "vehicles whose --zenoh-config connects to it and subscribers (bicopter-gcs "
                                        "log --zenoh, view) hear each other through it. Multicast scouting off.")
    router.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help="repeatable (default: tcp/127.0.0.1:7447; in a container: tcp/0.0.0.0:7447)")

    score = sub.add_parser("score", help="tracking error of a flight log: RMSE per axis, steps, estimator error",
                           description="Score a .tlog: position error against the reference the autopilot flew "
                                       "(POSITION_TARGET_LOCAL_NED) or against the mission geometry.")
    score.add_argument("log", type=Path, metavar="LOG")
    score.add_argument("--reference", choices=("target", "mission"), default="target",
                       help="target: the reference flown, matched in time; mission: distance to the path "
                            "(default: %(default)s)")
    score.add_argument("--window", choices=("steady", "all"), default="steady",
                       help="steady: after the settling period; all: the whole tracking phase (default: %(default)s)")
    score.add_argument("--json", action="store_true", help="print JSON instead of a table")
    score.add_argument("--allow-truncated", action="store_true", help="score a log that was cut short")

    plot = sub.add_parser("plot", help="PNG figures of a flight log like the paper's",
                          description="Trajectory 2D and 3D against the reference, position and attitude against "
                                      "time, inputs and saturation, estimate against truth.")
    plot.add_argument("log", type=Path, metavar="LOG")
    plot.add_argument("--out", type=Path, default=Path("plots"), metavar="DIR", help="(default: %(default)s)")
    plot.add_argument("--allow-truncated", action="store_true", help="plot a log that was cut short")

    compare = sub.add_parser("compare", help="side-by-side table and overlaid plots of several flight logs",
                             description="The paper's LQR-vs-LQG table for any set of logs, and overlaid plots.")
    compare.add_argument("logs", type=Path, nargs="+", metavar="LOG")
    compare.add_argument("--out", type=Path, metavar="DIR", help="write comparison.json and overlay plots here")
    compare.add_argument("--window", choices=("steady", "all"), default="steady", help="(default: %(default)s)")
    compare.add_argument("--json", action="store_true", help="print JSON instead of a table")

    view = sub.add_parser("view", help="watch flights in 3D and as time series (Rerun), live or from a .tlog",
                          description="The airframe with its tilting thrust vectors, the truth beside the estimate, "
                                      "the reference ahead and the path behind, in NED; position, attitude, u1..u4, "
                                      "estimator error, wind and battery against the vehicle's clock. Live from "
                                      "Zenoh or MAVLink, or a replayed log. Needs the view extra: pip install -e "
                                      "'.[view]'. Rerun's viewers send usage analytics unless `rerun analytics "
                                      "disable` was run once.")
    source = view.add_mutually_exclusive_group()
    source.add_argument("log", type=Path, nargs="?", metavar="LOG.tlog", help="replay this flight log")
    source.add_argument("--zenoh", action="append", metavar="ENDPOINT",
                        help="live from the bicopter/** key space at this endpoint (e.g. tcp/127.0.0.1:7447); "
                             "repeat it for each vehicle of a swarm (peers do not route for each other)")
    source.add_argument("--connect", metavar="URL",
                        help=f"live from MAVLink: udpin:HOST:PORT or udpout:HOST:PORT (the default when no source "
                             f"is given: {DEFAULT_CONNECT}, the port a PX4-style vehicle sends its GCS traffic to)")
    view.add_argument("--web", action="store_true",
                      help="serve the web viewer (open the printed URL; the data on 127.0.0.1 only)")
    view.add_argument("--port", type=port_number, default=VIEW_WEB_PORT, help="web viewer port (default: %(default)s)")
    view.add_argument("--grpc-port", type=port_number, default=VIEW_GRPC_PORT,
                      help="port the viewers take the data from (default: %(default)s)")
    view.add_argument("--save", type=Path, metavar="FILE.rrd", help="write a Rerun recording")
    view.add_argument("--spawn", action="store_true",
                      help="start Rerun's desktop viewer (the default when neither --web nor --save is given)")
    view.add_argument("--duration", type=positive_float, metavar="S",
                      help="stop after this many wall seconds (default: a replay to a file ends when written; "
                           "the rest run until Ctrl-C)")
    view.add_argument("--vehicle", type=Path, metavar="FILE",
                      help="vehicle file whose arm length and rotor height the airframe is drawn with "
                           "(default: bicopter-sitl's defaults)")
    view.add_argument("--trail", type=positive_float, default=VIEW_TRAIL_S, metavar="S",
                      help="seconds of path drawn behind each vehicle (default: %(default)s)")
    view.add_argument("--window", type=positive_float, metavar="S",
                      help=f"seconds of plot before the time cursor (default: {VIEW_LIVE_WINDOW_S:g} live, the whole "
                           f"flight for a log)")
    view.add_argument("--allow-truncated", action="store_true", help="replay a log that was cut short")
    return parser


def gcs_main(argv: list[str] | None = None) -> int:
    """Entry point of `bicopter-gcs`."""
    parser = gcs_parser()
    args = parser.parse_args(argv)
    if args.command == "log" and args.zenoh_only and not args.zenoh:
        parser.error("--zenoh-only needs --zenoh ENDPOINT")
    from gcs_tools.client.link import LinkError
    from gcs_tools.client.protocol import GcsError
    from gcs_tools.flight.missions import PlanError
    from gcs_tools.logs.flightlog import FlightLogError
    from gcs_tools.logs.tlog import TlogError
    from gcs_tools.view.viewer import ViewError

    try:
        return {"fly": _fly, "log": _log, "logs": _logs, "ping": _ping, "router": _router, "score": _score,
                "plot": _plot, "compare": _compare, "view": _view}[args.command](args)
    except (PlanError, LinkError) as exc:
        print(f"bicopter-gcs {args.command}: {exc}", file=sys.stderr)
        return 2
    except (GcsError, TlogError, FlightLogError, ViewError, OSError) as exc:
        print(f"bicopter-gcs {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"bicopter-gcs {args.command}: interrupted", file=sys.stderr)
        return 130


def _fly(args) -> int:
    from gcs_tools.flight.fly import FlightSettings, fly
    from gcs_tools.flight.missions import load_plan

    plan = load_plan(args.mission, args.duration, args.scale, args.altitude)
    settings = FlightSettings(connect=args.connect, controller=args.controller, payload_kg=args.payload,
                              log=args.log, rate_hz=args.rate, timeout_s=args.timeout, wait_s=args.wait,
                              pacing=args.pacing)
    result = fly(plan, settings, progress_printer(sys.stdout))
    print(f"flight {result.plan}: done in {result.sim_elapsed_s:.1f} s of vehicle time"
          + (f"; log {args.log}" if args.log else ""), flush=True)
    return 0


def _log(args) -> int:
    from gcs_tools.logs.logger import LoggerSettings, record

    settings = LoggerSettings(connect=None if args.zenoh_only else args.connect, out=args.out, csv_dir=args.csv,
                              zenoh=args.zenoh, duration_s=args.duration)
    summary = record(settings, progress_printer(sys.stdout))
    print(summary.describe(), flush=True)
    return 0


def _logs(args) -> int:
    from gcs_tools.client.link import GcsLink
    from gcs_tools.client.log_download import LogDownloadClient
    from gcs_tools.client.protocol import GcsError
    from gcs_tools.client.session import VehicleSession
    from sitl.util.tables import text_table

    link = GcsLink(args.connect)
    try:
        session = VehicleSession(link)
        session.wait_for_vehicle(args.wait)
        client = LogDownloadClient(session)
        entries = client.entries()
        if args.action == "list":
            rows = [{"id": e.id, "date": e.date, "size_bytes": e.size} for e in entries]
            if args.json:
                print(json.dumps(rows, indent=2))
            else:
                print(text_table(["id", "date (UTC)", "bytes"], [[r["id"], r["date"], r["size_bytes"]] for r in rows])
                      if rows else "no logs on the vehicle")
            return 0
        if not entries:
            raise GcsError("the vehicle has no logs")
        if args.log_id == "latest":
            entry = entries[-1]
        else:
            chosen = [e for e in entries if str(e.id) == args.log_id]
            if not chosen:
                raise GcsError(f"no log {args.log_id!r}: the vehicle has ids 0..{len(entries) - 1}")
            entry = chosen[0]
        out = args.out or Path(f"log_{entry.id}.ulg")
        if out.is_dir():
            out = out / f"log_{entry.id}.ulg"
        size = client.download(entry, out, progress_printer(sys.stdout))
        print(f"log {entry.id} ({entry.date}): {size} bytes -> {out}", flush=True)
        return 0
    finally:
        link.close()


def _ping(args) -> int:
    """A heartbeat of an onboard controller, not of a ground station: a health check every few seconds must
    not count as a GCS for the link-loss failsafe (NAV_DLL_ACT), or it would hide a lost one."""
    import time

    from pymavlink.dialects.v20 import common as mavlink

    from gcs_tools.client.link import GcsLink
    from gcs_tools.client.protocol import GcsError

    link = GcsLink(args.connect)
    try:
        start = time.monotonic()
        next_send = start
        while time.monotonic() - start < args.timeout:
            if time.monotonic() >= next_send:
                link.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                            mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                next_send += 1.0
            for msg in link.receive(0.1):
                if msg.get_type() == "HEARTBEAT" and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
                    from sitl.contract.modes import mode_name

                    armed = "armed" if msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
                    print(f"vehicle {msg.get_srcSystem()} on {link.endpoint}: {mode_name(msg.custom_mode)}, "
                          f"{armed}, answered in {time.monotonic() - start:.2f} s", flush=True)
                    return 0
        raise GcsError(f"no vehicle heard on {link.endpoint} within {args.timeout:g} s")
    finally:
        link.close()


def _router(args) -> int:
    from gcs_tools.client.zenoh_router import run_router

    run_router(args.listen or ["tcp/127.0.0.1:7447"], lambda line: print(line, flush=True))
    return 0


def _score(args) -> int:
    from gcs_tools.analysis.score import score, score_table
    from gcs_tools.logs.flightlog import load_flight

    flight = load_flight(args.log, allow_truncated=args.allow_truncated)
    return _report(score(flight, reference=args.reference, window=args.window), args.json, score_table)


def _plot(args) -> int:
    from gcs_tools.analysis.plot import plot_flight
    from gcs_tools.logs.flightlog import load_flight

    flight = load_flight(args.log, allow_truncated=args.allow_truncated)
    files = plot_flight(flight, args.out)
    for path in files:
        print(path)
    return 0


def _compare(args) -> int:
    from gcs_tools.analysis.compare import compare, comparison_table
    from gcs_tools.logs.flightlog import load_flight

    flights = [load_flight(path) for path in args.logs]
    return _report(compare(flights, window=args.window, out=args.out), args.json, comparison_table)


def _report(result: dict, as_json: bool, table: Callable[[dict], str]) -> int:
    """A command's result on the terminal: JSON when asked for (``--json``), else its table."""
    print(json.dumps(result, indent=2) if as_json else table(result))
    return 0


def _view(args) -> int:
    from gcs_tools.view.viewer import ViewSettings, run_view

    settings = ViewSettings(log=args.log, zenoh=args.zenoh or [], connect=args.connect,
                            web=args.web, port=args.port, grpc_port=args.grpc_port, save=args.save, spawn=args.spawn,
                            duration_s=args.duration, vehicle_file=args.vehicle, trail_s=args.trail,
                            window_s=args.window, allow_truncated=args.allow_truncated)
    summary = run_view(settings, progress_printer(sys.stdout))
    print(summary.describe(), flush=True)
    if summary.viewer_lost is not None:
        # The recording file, if one was asked for, is whole; a viewer's copy is not.
        print(f"bicopter-gcs view: a viewer stopped taking the data before the end ({summary.viewer_lost}); "
              f"it does not show all of it", file=sys.stderr)
        return 0 if settings.save is not None else 1
    return 0


def demo_main(argv: list[str] | None = None) -> int:
    """Entry point of `bicopter-demo`."""
    parser = argparse.ArgumentParser(
        prog="bicopter-demo",
        description="Start bicopter-sitl, fly the paper's circle and figure-8 with the payload under LQR and LQG "
                    "through bicopter-gcs, log, score, compare against the paper, plot, stop everything.")
    parser.add_argument("--out", type=Path, default=Path("demo-output"), metavar="DIR", help="(default: %(default)s)")
    parser.add_argument("--quick", action="store_true", help="short flights (for CI)")
    parser.add_argument("--speedup", type=positive_float, metavar="X",
                        help="run the vehicle free at X sim seconds per wall second instead of pacing it by the "
                             "flights (default: paced, as fast as the two processes allow, the same on every run)")
    parser.add_argument("--instance", type=whole_number, default=0, help="vehicle instance (ports offset; default 0)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    args = parser.parse_args(argv)
    from gcs_tools.apps.demo import DemoError, run_demo

    def interrupted(*_):
        raise KeyboardInterrupt

    # SIGTERM as SIGINT: the demo stops its vehicle process on the way out instead of leaving it running.
    signal.signal(signal.SIGTERM, interrupted)
    try:
        return run_demo(args.out, quick=args.quick, speedup=args.speedup, instance=args.instance,
                        say=progress_printer(sys.stdout))
    except DemoError as exc:
        print(f"bicopter-demo: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bicopter-demo: interrupted", file=sys.stderr)
        return 130



def soak_main(argv: list[str] | None = None) -> int:
    """Entry point of `bicopter-soak`."""
    parser = argparse.ArgumentParser(
        prog="bicopter-soak",
        description="Fly a waypoint mission again and again on a fast vehicle with a logger attached, for hours of "
                    "sim time; report memory growth, clock drift and heartbeat gaps (a long run, not for CI).")
    parser.add_argument("--sim-hours", type=positive_float, default=10.0, help="(default: %(default)s)")
    parser.add_argument("--speedup", type=positive_float, default=20.0, help="(default: %(default)s)")
    parser.add_argument("--instance", type=whole_number, default=20, help="vehicle instance (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("soak-output"), metavar="DIR", help="(default: %(default)s)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    args = parser.parse_args(argv)
    from gcs_tools.apps.soak import run_soak
    from gcs_tools.client.protocol import GcsError
    from gcs_tools.logs.tlog import TlogError

    try:
        report = run_soak(args.out, args.sim_hours, args.speedup, args.instance, progress_printer(sys.stdout))
    except (GcsError, TlogError, OSError) as exc:
        print(f"bicopter-soak: {exc}", file=sys.stderr)
        return 1
    from sitl.util.tables import text_table

    print(text_table(["figure", "value"], [
        ["sim hours / wall hours", f"{report['sim_hours']:.2f} / {report['wall_hours']:.2f}"],
        ["missions flown", report["missions"]],
        ["vehicle RSS first / last [MB]", f"{report['rss_first_mb']:.1f} / {report['rss_last_mb']:.1f}"],
        ["vehicle RSS growth [MB]", f"{report['rss_growth_mb']:.2f}"],
        ["clock behind speed-up x wall, max / last [s]",
         f"{report['clock_behind_max_s']:.3f} / {report['clock_behind_last_s']:.3f}"],
        ["heartbeats logged", report["heartbeats"]],
        ["longest heartbeat gap, wall [s]", f"{report['max_wall_gap_s']:.2f}"],
        ["longest heartbeat gap, vehicle clock [s]", f"{report['max_sim_gap_s']:.2f}"],
    ]))
    ok = report["rss_growth_mb"] <= 10 and report["max_wall_gap_s"] <= 1.5
    return 0 if ok else 1
