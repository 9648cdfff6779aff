"""Console entry points: `bicopter-paper`, `bicopter-bench`, `bicopter-sitl`, `bicopter-fuzz` and `bicopter-sweep`."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

from sitl import __version__
from sitl.contract.wire import INSTANCE_ENV
from sitl.util.arguments import HelpOnErrorParser, nonnegative_float, positive_float, progress_printer, whole_number

SWEEP_MODULES = ("dask", "distributed", "pyarrow")
"""What bicopter-sweep needs beyond the core install: the ``sweep`` extra."""


def paper_main(argv: list[str] | None = None) -> int:
    """Reproduce the paper's tables and figures."""
    parser = argparse.ArgumentParser(
        prog="bicopter-paper",
        description="Reproduce every table and figure of the bicopter LQG paper from simulation, with the "
                    "paper's values beside ours, and write results.json, report.md and PNG figures.")
    parser.add_argument("--out", type=Path, default=Path("paper-output"), help="output folder (default: %(default)s)")
    parser.add_argument("--mode", choices=("paper", "flight", "both"), default="both",
                        help="which controller modes to run the tracking tables in (default: %(default)s)")
    parser.add_argument("--duration", type=positive_float, default=10.0,
                        help="simulated seconds of each tracking run (default: %(default)s)")
    parser.add_argument("--seed", type=whole_number, default=0, help="noise seed of the flight-mode runs (default: 0)")
    parser.add_argument("--seeds", type=_positive_int, default=8,
                        help="flight mode: also fly LQR and LQG on this many seeds from --seed on, paired, and "
                             "report each axis's mean difference with its 95 %% interval (default: %(default)s)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    args = parser.parse_args(argv)

    from sitl.tools.paper_report import print_tables, reproduce, write_outputs

    modes = ("paper", "flight") if args.mode == "both" else (args.mode,)
    start = time.perf_counter()
    progress = progress_printer()

    try:
        rep = reproduce(args.out, modes, args.duration, args.seed, progress, seeds=args.seeds)
        command = "bicopter-paper " + " ".join(argv if argv is not None else sys.argv[1:])
        files = write_outputs(rep, args.out, command.strip())
    except OSError as exc:
        print(f"bicopter-paper: cannot write to {args.out}: {exc}", file=sys.stderr)
        return 1
    print_tables(rep)
    print(f"\nwrote {len(files)} files to {args.out}/ in {time.perf_counter() - start:.1f} s "
          "(report.md explains every difference)")
    return 0


def bench_main(argv: list[str] | None = None) -> int:
    """Measure our loop against solve_ivp RK45 and python-control on the same closed loop."""
    parser = argparse.ArgumentParser(
        prog="bicopter-bench",
        description="Time one vehicle, the same closed loop under scipy solve_ivp RK45 and python-control "
                    "input_output_response, and batches of vehicles; print a table (or JSON).")
    parser.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    parser.add_argument("--quick", action="store_true", help="short runs and small batches (for CI)")
    parser.add_argument("--report", type=Path, metavar="FILE",
                        help="also write the results as a Markdown page naming the machine and the command "
                             "(docs/results/benchmark.md is one)")
    parser.add_argument("--instance", type=whole_number, default=15,
                        help="the benchmark's two vehicle processes are instances N and N+1 (default: 15)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    args = parser.parse_args(argv)

    import json

    from sitl.tools.bench import BenchSettings, markdown_report, run_benchmark, text_tables

    settings = BenchSettings.quick() if args.quick else BenchSettings()
    progress = progress_printer()

    results = run_benchmark(settings, progress, args.instance)
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print("\n" + "\n\n".join(text_tables(results)))
    if args.report is not None:
        try:
            args.report.write_text(markdown_report(results, "bicopter-bench" + (" --quick" if args.quick else "")))
        except OSError as exc:
            print(f"bicopter-bench: cannot write the report {args.report}: {exc.strerror}", file=sys.stderr)
            return 1
        print(f"report: {args.report}")
    return 0




def _system_id(text: str) -> int:
    value = whole_number(text)
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"must be 1..255, got {text!r}")
    return value


def sitl_parser() -> argparse.ArgumentParser:
    """The command line of `bicopter-sitl`."""
    from sitl.contract.geodesy import Home
    from sitl.link.pacing import DEFAULT_GRACE_S

    parser = HelpOnErrorParser(
        prog="bicopter-sitl",
        description="Simulated tilt-rotor bicopter with an LQR/LQG autopilot, speaking MAVLink 2 over UDP "
                    "like PX4 SITL: sends to 127.0.0.1:14540 (API) and 127.0.0.1:14550 (GCS) and answers "
                    "every peer that writes to it.")
    parser.add_argument("--config", type=Path, help="vehicle TOML file (default: the packaged paper values)")
    pacing = parser.add_mutually_exclusive_group()
    pacing.add_argument("--speedup", type=nonnegative_float, default=1.0,
                        help="sim seconds per wall second; 0 = as fast as possible (default: 1)")
    pacing.add_argument("--lockstep", action="store_true", help="as fast as possible (same as --speedup 0)")
    parser.add_argument("--paced", action="store_true",
                        help="client-paced lockstep: sim time advances only as far as a pacing client (bicopter-gcs "
                             "fly) allows, so a flight is the same at any machine load; waits for one at start; "
                             "runs free at --speedup after --pace-grace s without word from it")
    parser.add_argument("--pace-grace", type=positive_float, default=DEFAULT_GRACE_S, metavar="S",
                        help="wall seconds a paced vehicle waits for a silent pacer before it runs free "
                             "(default: %(default)s)")
    parser.add_argument("--instance", type=whole_number, default=os.environ.get(INSTANCE_ENV, "0"),
                        help=f"offset every port by N and use sysid N+1 (default: ${INSTANCE_ENV} or 0)")
    parser.add_argument("--sysid", type=_system_id, help="MAVLink system id (default: instance + 1)")
    parser.add_argument("--remote", default="127.0.0.1", metavar="HOST",
                        help="where the API and GCS links send (default: %(default)s; from a container with "
                             "published ports: host.docker.internal)")
    parser.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                        help="also send to this address (repeatable)")
    parser.add_argument("--listen", action="append", default=[], metavar="udp:HOST:PORT",
                        help="also listen on this address and answer whoever writes (repeatable)")
    parser.add_argument("--home", type=Home.parse, default=Home(), metavar="LAT,LON,ALT",
                        help="home position (default: 47.397742,8.545594,488)")
    parser.add_argument("--seed", type=whole_number, help="noise seed (default: the vehicle file's)")
    parser.add_argument("--duration", type=positive_float, help="stop after this many sim seconds")
    zenoh_group = parser.add_mutually_exclusive_group()
    zenoh_group.add_argument("--zenoh-config", type=Path, metavar="FILE",
                             help="Zenoh JSON5 session config (default: peer on tcp/127.0.0.1:7447+instance, "
                                  "multicast scouting off)")
    zenoh_group.add_argument("--no-zenoh", action="store_true", help="do not publish on Zenoh")
    parser.add_argument("--zenoh-rate", type=positive_float, default=20.0,
                        help="Zenoh samples per sim second (default: 20)")
    signing = parser.add_mutually_exclusive_group()
    signing.add_argument("--signing-key-file", type=Path, metavar="FILE",
                         help="MAVLink 2 signing: sign everything sent and drop unsigned, wrong-key, replayed and "
                              "stale messages, with the key in FILE (32 raw bytes or 64 hex characters; refused "
                              "unless only its owner may read it). Or set $BICOPTER_SIGNING_KEY to 64 hex "
                              "characters. MAVSDK 4 cannot sign")
    signing.add_argument("--signing-passphrase", metavar="P",
                         help="signing with the key sha256(P), as MAVProxy's 'signing key P'. The least safe way: "
                              "every local user sees a command line in the process list; prefer the key file")
    parser.add_argument("--signing-timestamp-file", type=Path, metavar="FILE",
                        help="where the signing timestamp is kept across restarts (default: "
                             "~/.local/state/bicopter-sitl/signing-timestamp-SYSID)")
    parser.add_argument("--storage-dir", type=Path, metavar="DIR",
                        help="the vehicle's storage, / of its MAVLink FTP (PX4's SD card), with the flight logs in "
                             "DIR/log and generated files in DIR/etc (default: "
                             "~/.local/state/bicopter-sitl/instance-N, or under $XDG_STATE_HOME)")
    logs = parser.add_mutually_exclusive_group()
    logs.add_argument("--log-dir", type=Path, metavar="DIR",
                      help="where the vehicle writes its ULog flight logs, DIR/YYYY-MM-DD/HH_MM_SS.ulg, when "
                           "SDLOG_MODE says (default: from arming to disarming; default DIR: the storage's log)")
    logs.add_argument("--no-log", action="store_true", help="write no flight log")
    parser.add_argument("--summary", type=Path, metavar="FILE",
                        help="at exit, write the run's figures (sim and wall time, speed-up, tick lateness, message "
                             "faults) to FILE as JSON")
    parser.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    return parser


def signing_key(args) -> bytes | None:
    """The signing key from the key file, the passphrase or the environment (None: signing off)."""
    from sitl.link.signing import key_from_environment, key_from_file, key_from_passphrase

    if args.signing_key_file is not None:
        return key_from_file(args.signing_key_file)
    if args.signing_passphrase is not None:
        if not args.signing_passphrase:
            raise ValueError("signing passphrase must not be empty")
        return key_from_passphrase(args.signing_passphrase)
    return key_from_environment()


def sitl_main(argv: list[str] | None = None) -> int:
    """Run the MAVLink vehicle; once it runs, the process ends here (see :func:`sitl.process.runtime.end_process`)."""
    import logging

    from sitl.model.config import ConfigError, load_config
    from sitl.process.runtime import Sitl, SitlSettings, end_process, exit_after_loop_death, install_signal_handlers

    parser = sitl_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s: %(message)s", stream=sys.stderr)

    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"bicopter-sitl: {exc}", file=sys.stderr)
        return 2
    settings = SitlSettings(speedup=0.0 if args.lockstep else args.speedup, paced=args.paced,
                            pace_grace_s=args.pace_grace, instance=args.instance, sysid=args.sysid,
                            remote_host=args.remote, outs=args.out, listens=args.listen, home=args.home, seed=args.seed,
                            duration_s=args.duration, zenoh=not args.no_zenoh, zenoh_config=args.zenoh_config,
                            zenoh_rate_hz=args.zenoh_rate, signing_timestamp_file=args.signing_timestamp_file,
                            storage_dir=args.storage_dir, log_dir=args.log_dir, flight_log=not args.no_log)
    try:
        settings.signing_key = signing_key(args)
        sitl = Sitl(config, settings)
    except (OSError, ValueError) as exc:
        print(f"bicopter-sitl: {exc}", file=sys.stderr)
        return 1
    pace = "lockstep" if not settings.speedup else f"{settings.speedup:g}x real time"
    if settings.paced:
        pace = f"paced by its client (waiting for one; {pace} once one is lost)"
    print(f"bicopter-sitl {__version__}: sysid {settings.system_id}, {pace}, "
          f"controller {config.controller.mode}/{config.controller.estimator}"
          f"{', MAVLink signing on' if settings.signing_key else ''}", flush=True)
    for link in sitl.links:
        print(link.describe(), flush=True)
    if sitl.telemetry is not None:
        print(sitl.telemetry.describe(), flush=True)
    if sitl.flight_log is not None:
        print(f"flight logs: {sitl.flight_log.log_dir} (SDLOG_MODE {sitl.autopilot.params.log_mode})", flush=True)
    install_signal_handlers(sitl)
    try:
        sitl.run()
    except Exception:  # noqa: BLE001 - the loop died: say why on stderr and end the process, never linger
        exit_after_loop_death(sitl)
    print("bicopter-sitl: stopped", flush=True)
    if args.summary is not None and sitl.run_summary is not None:
        import json

        try:
            args.summary.write_text(json.dumps(sitl.run_summary.as_dict(), indent=2) + "\n")
        except OSError as exc:
            print(f"bicopter-sitl: cannot write the summary to {args.summary}: {exc.strerror}", file=sys.stderr)
            end_process(1)
    end_process(0)
    return 0  # not reached


def _pairs(text: str) -> int | None:
    """argparse type of ``--pairs``: a count >= 0, or ``all``."""
    return None if text == "all" else whole_number(text)


def fuzz_main(argv: list[str] | None = None) -> int:
    """Fuzz a vehicle's MAVLink input; exit 1 on any fault, state change or heartbeat gap."""
    from sitl.tools.fuzz_fields import STATES

    parser = argparse.ArgumentParser(
        prog="bicopter-fuzz",
        description="Send a vehicle (in this process, lockstep, real UDP on loopback) hostile input and check after "
                    "each message that it did not raise, that nothing changed that should not have, and that its "
                    "heartbeat never stopped for more than 1.5 s. By default: random datagrams of seven kinds. "
                    "With --structured: every numeric field of every message the vehicle handles set to NaN, "
                    "+-inf, -0.0, +-1e38, 0 and its wire type's extremes, alone and in pairs, in each flight state.")
    parser.add_argument("--datagrams", type=int, default=1_000_000, help="random datagrams (default: %(default)s)")
    parser.add_argument("--structured", action="store_true", help="run the structured field campaign instead")
    parser.add_argument("--pairs", type=_pairs, default=None, metavar="N|all",
                        help="with --structured: pairs of fields per message, drawn by the seed (default: all)")
    parser.add_argument("--states", default=",".join(STATES),
                        help="with --structured: comma-separated flight states (default: %(default)s)")
    parser.add_argument("--seed", type=whole_number, default=0, help="generator seed (default: 0)")
    parser.add_argument("--instance", type=whole_number, default=40, help="port offset of the vehicle (default: 40)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    args = parser.parse_args(argv)
    if args.datagrams < 1:
        parser.error("--datagrams must be >= 1")
    states = tuple(s for s in args.states.split(",") if s)
    if not states or set(states) - set(STATES):
        parser.error(f"--states takes some of {','.join(STATES)}, got {args.states!r}")

    progress = progress_printer()

    from sitl.util.tables import text_table

    if args.structured:
        return _structured_fuzz(states, args, progress)
    from sitl.tools.fuzz import run_campaign

    try:
        report = run_campaign(args.datagrams, args.seed, args.instance, progress=progress)
    except OSError as exc:
        print(f"bicopter-fuzz: {exc}", file=sys.stderr)
        return 1
    print(text_table(["datagram kind", "count"], sorted(report.by_kind.items())))
    print(f"\n{report.datagrams} datagrams in {report.wall_s:.1f} s ({report.datagrams / report.wall_s:.0f}/s): "
          f"{len(report.faults)} faults, {len(report.state_changes)} state changes from stray datagrams, "
          f"{report.heartbeats} heartbeats, longest gap {report.max_heartbeat_gap_s:.2f} s of CPU time "
          f"({report.max_heartbeat_wall_gap_s:.2f} s of wall time)")
    for line in (report.faults + report.state_changes)[:20]:
        print(f"  {line[:300]}")
    return 0 if report.ok else 1


def _structured_fuzz(states: tuple[str, ...], args, progress) -> int:
    import json

    from sitl.tools.fuzz_fields import run_structured
    from sitl.util.tables import text_table

    try:
        report = run_structured(states, args.pairs, args.instance, args.seed, progress=progress)
    except OSError as exc:
        print(f"bicopter-fuzz: {exc}", file=sys.stderr)
        return 1
    rows = []
    for name, count in sorted(report.cases.items()):
        acks = report.acks.get(name)
        rows.append([name, count, ", ".join(f"{k} {v}" for k, v in sorted(acks.items())) if acks else "-"])
    print(text_table(["message (base)", "cases", "COMMAND_ACK results"], rows))
    print(f"\nstates {','.join(states)}: {report.total} cases in {report.wall_s:.1f} s, {len(report.faults)} faults, "
          f"{len(report.illegitimate_changes)} illegitimate state changes, {len(report.unanswered)} commands not "
          f"answered as the protocol says, {report.heartbeats} heartbeats, longest gap "
          f"{report.max_heartbeat_gap_s:.2f} s of CPU time ({report.max_heartbeat_wall_gap_s:.2f} s of wall time; "
          f"{report.resets} re-flown states)")
    print("cases per command: " + json.dumps(report.by_command()))
    for line in (report.faults + report.illegitimate_changes + report.unanswered)[:20]:
        print(f"  {line[:300]}")
    return 0 if report.ok else 1


def _positive_int(text: str) -> int:
    value = whole_number(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def sweep_main(argv: list[str] | None = None) -> int:
    """Fly a Monte Carlo / design sweep on Dask."""
    parser = argparse.ArgumentParser(
        prog="bicopter-sweep",
        description="Fly every combination of a spec's axes (payload, sensor noise, flight-mode tolerances, "
                    "wind, turbulence, gust, controller) times its seeds with the batch kernel, on Dask: an "
                    "embedded LocalCluster by default, or an existing cluster. Writes runs.parquet (one row per "
                    "vehicle-run), summary.json and a table of quantiles per grid point; an interrupted sweep "
                    "keeps what it finished and --resume completes the rest.")
    parser.add_argument("spec", type=Path, nargs="?",
                        help="the sweep's TOML file (see sitl/tools/sweep_example.toml)")
    parser.add_argument("--out", type=Path, default=Path("sweep-output"), help="output folder (default: %(default)s)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="a Dask scheduler (tcp://HOST:8786) to run on, or 'synchronous' for Dask's "
                             "synchronous scheduler in this process (default: an embedded LocalCluster)")
    parser.add_argument("--workers", type=_positive_int,
                        help="LocalCluster worker processes, one thread each (default: one per core)")
    parser.add_argument("--resume", action="store_true", help="finish the sweep already in --out")
    parser.add_argument("--force", action="store_true", help="run a grid larger than the limit")
    parser.add_argument("--csv", action="store_true", help="write runs.csv beside runs.parquet")
    parser.add_argument("--verify", type=_positive_int, metavar="K",
                        help="then re-fly K grid points (seed 0) through a real bicopter-sitl with bicopter-gcs fly "
                             "and print offline against SITL RMSE")
    parser.add_argument("--bench", type=_positive_int, metavar="RUNS",
                        help="instead of a spec: time RUNS vehicles on the batch kernel (all cores, one process) "
                             "and as a sweep on LocalClusters of one worker per core and of one worker")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    args = parser.parse_args(argv)
    missing = [name for name in SWEEP_MODULES if importlib.util.find_spec(name) is None]
    if missing:
        names = ", ".join(missing[:-1]) + (" and " if len(missing) > 1 else "") + missing[-1]
        print(f"bicopter-sweep: needs {names} (the sweep extra): pip install 'bicopter-sitl[sweep]', "
              f"or pip install -e '.[sweep]' in a checkout", file=sys.stderr)
        return 2
    if args.workers is not None and args.scheduler is not None:
        parser.error("--workers sizes the embedded LocalCluster; it cannot be given with --scheduler")
    if (args.spec is None) == (args.bench is None):
        parser.error("give a spec file, or --bench RUNS")
    if args.bench is not None:
        from sitl.tools.sweep import bench
        from sitl.util.tables import text_table

        r = bench(args.bench, args.workers, say=progress_printer())
        n = r["workers"]
        print(text_table(["what", "vehicle-s per wall s", "ratio"], [
            [f"batch kernel, one process, {r['numba_threads']} numba threads", f"{r['batch']:.0f}", "1"],
            [f"sweep, LocalCluster {n} x 1 thread", f"{r[f'sweep_{n}']:.0f}", f"{r['sweep_over_batch']:.2f}"],
            ["sweep, LocalCluster 1 x 1 thread", f"{r['sweep_1']:.0f}", f"{r['sweep_1'] / r['batch']:.2f}"]]))
        print(f"{r['runs']} vehicles x {r['vehicle_s'] / r['runs']:.1f} s in {r['chunks']} chunks of "
              f"{r['chunk_vehicles']}; the sweep keeps {100 * r['sweep_over_batch']:.0f} % of the batch kernel "
              f"(target >= 80 %); {n} workers give {r['scaling']:.2f}x one (target >= 1.7x)")
        return 0

    from sitl.tools.sweep import SweepError, run_sweep, summary_table, verify, write_report
    from sitl.tools.sweep_spec import SpecError, load_spec
    from sitl.util.tables import text_table

    try:
        spec = load_spec(args.spec, force=args.force)
    except SpecError as exc:
        print(f"bicopter-sweep: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        summary = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                            csv=args.csv, say=progress_printer())
    except SweepError as exc:
        print(f"bicopter-sweep: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"bicopter-sweep: cannot write to {args.out}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        kept = len(list((args.out / "chunks").glob("*.parquet")))
        print(f"bicopter-sweep: interrupted; {kept} finished chunks kept in {args.out}/chunks, "
              f"--resume flies the rest", file=sys.stderr)
        return 130
    headers, rows = summary_table(spec, summary)
    print(text_table(headers, rows))
    if len(summary["points"]) > len(rows):
        print(f"... {len(summary['points']) - len(rows)} more grid points in {args.out / 'summary.json'}")
    paired = summary["lqg_minus_lqr"]
    if paired and paired["all"]["ci95_m"]:
        low, high = paired["all"]["ci95_m"]
        print(f"\nLQG - LQR, steady RMSE 3D, paired over {paired['all']['n']} seeds x points: "
              f"{paired['all']['mean_m']:+.4f} m (95 % CI {low:+.4f} .. {high:+.4f})")
    seconds = time.perf_counter() - start
    command = "bicopter-sweep " + " ".join(argv if argv is not None else sys.argv[1:])
    try:
        write_report(spec, summary, args.out, command.strip(), seconds)
    except OSError as exc:
        print(f"bicopter-sweep: cannot write the report into {args.out}: {exc.strerror}", file=sys.stderr)
        return 1
    print(f"\n{summary['runs']} vehicle-runs in {seconds:.1f} s; runs.parquet, summary.json, report.md and "
          f"{len(summary['figures'])} figures in {args.out}/")
    if args.verify:
        try:
            checked = verify(spec, args.out, args.verify, say=progress_printer())
        except SweepError as exc:
            print(f"bicopter-sweep: {exc}", file=sys.stderr)
            return 1
        names = list(spec.axes)
        print("\nsteady RMSE [m], offline (the sweep) against SITL (bicopter-sitl + bicopter-gcs fly), seed 0")
        print(text_table(["point", *names, "offline x", "SITL x", "offline y", "SITL y", "offline 3D", "SITL 3D"],
                         [[c["point"], *[c[n] for n in names], c["offline_steady_rmse_x_m"], c["sitl_steady_rmse_x_m"],
                           c["offline_steady_rmse_y_m"], c["sitl_steady_rmse_y_m"], c["offline_steady_rmse_3d_m"],
                           c["sitl_steady_rmse_3d_m"]] for c in checked]))
    return 0
