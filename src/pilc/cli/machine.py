"""The machine commands of ``pilc``: ``pilc serve-plant`` and ``pilc machine run``.

* ``pilc serve-plant CASE --port P [--host H] [--seed S] [--drop F] [--delay-ms D] [--jitter-ms J]
  [--key-file FILE] [--inject VALUE@TRIAL:SAMPLE ...] [--fault-seed N] [--duration S]``
* ``pilc machine run CASE --plant udp://HOST:PORT --trials K [--mode sample|trial] [--key-file FILE] [--dt S] [--log DIR] [--resume] [--json]
  [--law LABEL] [--seed S] [--timeout-ms T] [--resends N] [--on-no-reply A] [--on-error A] [--retries N]
  [--on-measurement A] [--on-deadline A]
  [--on-watchdog A] [--fallback zeros|reference] [--output-range LO HI] [--late-ms L]
  [--error-limit E] [--learn-faulty] [--log-format auto|nc|npz]``

``CASE`` is ``chemical``, ``robot`` or an experiment file (:mod:`pilc.machine.cases`).
"""

import json
import signal
import sys

from pilc.cli._args import Parser, finite, json_flag, non_negative, port, positive, positive_int, seed

__all__ = ["add_commands"]

_ACTIONS = ("hold", "fallback", "abort")
"""The actions a fault option can choose (``--on-deadline`` also takes ``ignore``)."""

_PLANT_ACTIONS = ("retry", "abort", "stop")
"""The actions of ``--on-no-reply`` and ``--on-error`` (pilc.machine.faults.PLANT_ACTIONS)."""


def add_commands(commands):
    """Add ``serve-plant`` and ``machine`` to the ``pilc`` sub-command parsers ``commands``."""
    serve = commands.add_parser("serve-plant", help="serve a simulated plant over UDP (docs/machine.md)")
    serve.add_argument("case", help="chemical, robot or an experiment file (.toml)")
    serve.add_argument("--port", type=port, required=True, help="UDP port (0: any free port, printed)")
    serve.add_argument("--host", default="127.0.0.1",
                       help="address to bind (default 127.0.0.1; any other needs --key-file)")
    serve.add_argument("--key-file", default=None, metavar="FILE",
                       help="pre-shared key (chmod 600): every datagram then carries an HMAC-SHA256 tag")
    serve.add_argument("--seed", type=seed, default=0, help="seed of the case's disturbance and noise (default 0)")
    serve.add_argument("--drop", type=non_negative, default=0.0,
                       help="probability of dropping each request and each reply (default 0)")
    serve.add_argument("--delay-ms", type=non_negative, default=0.0, help="delay of every reply, ms (default 0)")
    serve.add_argument("--jitter-ms", type=non_negative, default=0.0,
                       help="extra uniform random delay of every reply, 0..J ms (default 0)")
    serve.add_argument("--inject", action="append", default=[], metavar="VALUE@TRIAL:SAMPLE",
                       help="replace measurement y(SAMPLE) of trial TRIAL (1-based) by VALUE (nan or a number); "
                            "repeatable")
    serve.add_argument("--fault-seed", type=seed, default=0, help="seed of the drops and the jitter (default 0)")
    serve.add_argument("--duration", type=positive, default=None, help="stop after this many seconds")
    serve.set_defaults(handler=_serve_plant)

    machine = commands.add_parser("machine", help="run a law against a plant in real time")
    actions = machine.add_subparsers(dest="machine_command", required=True, parser_class=Parser)
    run = actions.add_parser("run", help="run trials against a plant over UDP, logging every trial")
    run.add_argument("case", help="chemical, robot or an experiment file (.toml)")
    run.add_argument("--plant", required=True, help="the plant: udp://HOST:PORT (not loopback: needs --key-file)")
    run.add_argument("--key-file", default=None, metavar="FILE", help="the plant's pre-shared key (chmod 600)")
    run.add_argument("--mode", choices=("sample", "trial"), default="sample",
                     help="sample: pilc steps the law every sample (default); trial: the plant is a trial-level "
                          "target running the law's exported controller at its own clock (docs/realtime.md)")
    run.add_argument("--trials", type=positive_int, required=True, help="trials of the campaign (with --resume: in all)")
    run.add_argument("--dt", type=non_negative, default=None,
                     help="sample period the loop is paced to, s (default: the case's; 0 runs free)")
    run.add_argument("--log", default=None, help="folder of the crash-safe trial log")
    run.add_argument("--resume", action="store_true", help="continue the campaign in --log")
    json_flag(run, "print one JSON object and nothing else on stdout")
    run.add_argument("--law", default=None, help="the case's law to run (default: its main law)")
    run.add_argument("--seed", type=seed, default=0, help="seed the case's law is built for (default 0)")
    run.add_argument("--timeout-ms", type=positive, default=None,
                     help="reply timeout per attempt, ms (default: dt, at least 20)")
    run.add_argument("--resends", type=seed, default=5, help="resends before the plant counts as dead (default 5)")
    run.add_argument("--on-no-reply", choices=_PLANT_ACTIONS, default="abort",
                     help="a RESET or STEP unanswered after every resend: run the trial again, abort it, or stop the "
                          "campaign (default abort)")
    run.add_argument("--on-error", choices=_PLANT_ACTIONS, default="abort",
                     help="a request the plant refused (an ERROR reply): as --on-no-reply (default abort)")
    run.add_argument("--retries", type=seed, default=1, help="runs of a trial again under 'retry' (default 1)")
    run.add_argument("--on-measurement", choices=_ACTIONS, default="hold",
                     help="NaN, out-of-range or late measurement (default hold)")
    run.add_argument("--on-deadline", choices=("ignore",) + _ACTIONS, default="ignore",
                     help="missed deadline (default ignore: counted only)")
    run.add_argument("--on-watchdog", choices=_ACTIONS, default=None,
                     help="tracking error beyond --error-limit (default fallback; needs --error-limit)")
    run.add_argument("--fallback", choices=("zeros", "reference"), default=None,
                     help="the fallback input of every 'fallback' action (default zeros)")
    run.add_argument("--output-range", type=finite, nargs=2, default=None, metavar=("LOWER", "UPPER"),
                     help="declared range of every measurement")
    run.add_argument("--late-ms", type=positive, default=None, help="a measurement later than this is a fault, ms")
    run.add_argument("--error-limit", type=positive, default=None, help="watchdog on max |r - y|")
    run.add_argument("--learn-faulty", action="store_true", help="learn from completed trials that had faults")
    run.add_argument("--log-format", choices=("auto", "nc", "npz"), default="auto",
                     help="trial files of a new log (default auto: netCDF when installed, else npz)")
    run.set_defaults(handler=_machine_run)


def _serve_plant(args):
    from pilc.errors import PilcValueError
    from pilc.machine.cases import load_case
    from pilc.machine.protocol import VERSION, load_key
    from pilc.machine.server import PlantServer, describe_injections, parse_injection

    if args.drop >= 1:
        raise PilcValueError(f"--drop must be a probability in [0, 1), got {args.drop}")
    injections = [parse_injection(text) for text in args.inject]
    key = None if args.key_file is None else load_key(args.key_file)
    case = load_case(args.case, args.seed)
    server = PlantServer(case.plant(), host=args.host, port=args.port, drop=args.drop, delay=args.delay_ms / 1e3,
                         jitter=args.jitter_ms / 1e3, injections=injections, fault_seed=args.fault_seed, key=key)
    info = server.info
    faults = [f"drop {args.drop:g}" if args.drop else "", f"delay {args.delay_ms:g} ms" if args.delay_ms else "",
              f"jitter {args.jitter_ms:g} ms" if args.jitter_ms else "",
              f"inject {describe_injections(injections)}" if injections else ""]
    faults = ", ".join(item for item in faults if item) or "none"
    print(f"pilc serve-plant: {case.name} (seed {case.seed}), {info.n_inputs} input(s) / {info.n_outputs} output(s), "
          f"{info.n_samples} samples per trial, faults: {faults}; listening on {server.url} (protocol v{VERSION}, "
          f"{'HMAC-SHA256 key' if key else 'no key: loopback only'}, trial indices 0-{server.max_trials - 1}, "
          f"lease {server.lease:g} s)",
          file=sys.stderr, flush=True)

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    try:
        server.serve(duration=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        counts = ", ".join(f"{key.replace('_', ' ')} {value}" for key, value in server.counts.items())
        print(f"pilc serve-plant: stopped; {counts}", file=sys.stderr, flush=True)


def _trial_line(record, result, n_trials):
    E = record.error_energy(result.reference)
    faults = ", ".join(f"{fault.kind}@{fault.sample} ({fault.action})" for fault in record.faults) or "none"
    latency = record.latency[record.latency == record.latency]
    worst = f"{latency.max() * 1e3:.3g} ms" if latency.size else "-"
    learned = "learned" if record.learned else "not learned"
    return (f"trial {record.index + 1}/{n_trials}  E = {E:.6g}  faults: {faults}  resends {record.total_resends}  "
            f"worst latency {worst}  deadline misses {record.deadline_misses}  {learned}")


def _machine_run(args):
    from pilc.machine.cases import load_case
    from pilc.machine.faults import FaultPolicy
    from pilc.machine.runner import run_trials
    from pilc.machine.protocol import load_key
    from pilc.machine.udp import UDPPlantIO, default_timeout, parse_udp_url

    from pilc.errors import PilcError, PilcValueError

    host, port = parse_udp_url(args.plant, "--plant")
    key = None if args.key_file is None else load_key(args.key_file)
    if args.on_watchdog is not None and args.error_limit is None:
        raise PilcValueError("--on-watchdog acts when the tracking error passes --error-limit; give --error-limit E")
    on_watchdog = args.on_watchdog or "fallback"
    actions = [args.on_measurement, args.on_deadline] + ([on_watchdog] if args.error_limit is not None else [])
    if args.fallback is not None and "fallback" not in actions:
        raise PilcValueError("--fallback is the input of a 'fallback' action, and no action here is one "
                             "(set --on-measurement, --on-deadline or, with --error-limit, --on-watchdog to fallback)")
    policy = FaultPolicy(
        on_measurement=args.on_measurement, on_deadline=args.on_deadline, on_watchdog=on_watchdog,
        fallback="reference" if args.fallback == "reference" else None,
        output_range=None if args.output_range is None else tuple(args.output_range),
        late_limit=None if args.late_ms is None else args.late_ms / 1e3, error_limit=args.error_limit,
        learn_from_faulty=args.learn_faulty, on_no_reply=args.on_no_reply, on_error=args.on_error,
        retries=args.retries,
    )
    if args.resume and args.log is None:
        raise PilcValueError("--resume needs --log DIR (the campaign to resume)")
    case = load_case(args.case, args.seed)
    law = case.law(args.law)
    dt = case.dt if args.dt is None else args.dt
    timeout = args.timeout_ms / 1e3 if args.timeout_ms is not None else (default_timeout(dt) if dt else None)
    if args.mode == "trial":
        from pilc.machine.trial_mode import UDPTargetIO

        if args.dt is not None:
            raise PilcValueError("--dt paces pilc's loop; with --mode trial the target keeps the clock (set its dt "
                                 "on the target)")

        plant = UDPTargetIO(host, port, timeout=timeout, resends=args.resends, key=key)
        dt = 0.0  # the target keeps the clock
    else:
        plant = UDPPlantIO(host, port, timeout=timeout, resends=args.resends, key=key)
    label = args.law or case.main_law

    def progress(record, result):
        print(_trial_line(record, result, args.trials), file=sys.stderr, flush=True)

    def stop(signum, frame):
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        with plant:
            result = run_trials(plant, law, case.reference, args.trials, dt or 0.0, policy=policy, log=args.log,
                                resume=args.resume, label=label, log_format=args.log_format, progress=progress)
    except (PilcError, OSError, KeyboardInterrupt) as exc:
        # Every exit path reports: the trials so far (status, reason) as JSON or as the summary, the reason as
        # one line.
        result = getattr(exc, "result", None)
        reason = str(exc) or type(exc).__name__
        if args.json:
            summary = result.to_dict() if result is not None else _no_trials("failed", reason)
            print(json.dumps({"case": case.name, "law": label, **summary, "reason": reason}), flush=True)
        elif result is not None:
            _print_summary(result, case.name, label, dt, plant.url)
        if not hasattr(exc, "result") and not isinstance(exc, KeyboardInterrupt):
            raise                                    # before the campaign: main's one line, exit 2
        print(f"pilc: error: {reason}", file=sys.stderr, flush=True)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    if args.json:
        print(json.dumps({"case": case.name, "law": label, **result.to_dict()}))
    else:
        _print_summary(result, case.name, label, dt, plant.url)
    if result.status != "completed":
        print(f"pilc: campaign {result.status}: {result.reason}", file=sys.stderr, flush=True)
        return 1
    if result.completed == 0:
        print(f"pilc: no trial completed ({len(result.faults)} fault(s); the first: "
              f"{result.faults[0].kind}: {result.faults[0].detail})", file=sys.stderr, flush=True)
        return 1
    return 0


def _print_summary(result, case_name, label, dt, url):
    summary = result.to_dict()
    print(f"{case_name}, law {label}, {result.n_trials} trial(s) at dt = {dt or 0:g} s against {url}: "
          f"{summary['status']}, {summary['completed']} completed")
    for k, E in enumerate(summary["E"]):
        print(f"  E_{k + 1} = {'-' if E is None else f'{E:.10g}'}")
    latency = summary["latency_ms"]
    if latency["count"]:
        print(f"round trip: median {latency['median']:.3g} ms, p99 {latency['p99']:.3g} ms, "
              f"max {latency['max']:.3g} ms; resends {summary['resends']}, deadline misses "
              f"{summary['deadline_misses']}, faults {len(summary['faults'])}")


def _no_trials(status, reason):
    """The JSON result of a campaign that ended before its first trial."""
    return {"status": status, "reason": reason, "trials": 0, "completed": 0, "E": [], "resends": 0,
            "deadline_misses": 0, "faults": [], "learned": [],
            "latency_ms": {"median": None, "p99": None, "max": None, "count": 0}}
