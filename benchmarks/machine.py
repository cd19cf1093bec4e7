"""The targets of docs/machine.md, measured with the command line as a user runs it.

Usage::

    python benchmarks/machine.py [--case robot] [--trials 5] [--json]

Starts ``pilc serve-plant`` processes on free local ports and runs ``pilc
machine run`` against them (each command is printed as it starts), then
compares with :func:`pilc.simulate_trials` in this process:

1. loop-back run at the case's dt, no faults: E_k against ``simulate_trials``
   (the compiled engine, and the step engine);
2. the same with ``--drop 0.02 --jitter-ms 5``: E_k, and every resend
   counted (the client's resends against the requests the server received
   beyond the distinct ones);
3. round trip median / p99 at dt = 0.05 s, at dt = 1 ms (with the deadline
   misses) and free-running;
4. the controller process killed with SIGKILL mid-campaign, then ``--resume``:
   E_k and the last trial's input against the uninterrupted run (1);
5. a NaN and an out-of-range measurement injected: the faults, what was done,
   what was learned, what the log holds.

Only loopback traffic (127.0.0.1); every process it starts is stopped.
"""

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import pilc
from pilc import machine

PILC = [sys.executable, "-m", "pilc.cli.main"]


def shown(command):
    return "pilc " + " ".join(command[len(PILC):])


def start_server(case, seed, *options):
    command = PILC + ["serve-plant", case, "--port", "0", "--seed", str(seed), *options]
    print(f"$ {shown(command)} &", file=sys.stderr, flush=True)
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    line = process.stderr.readline()
    match = re.search(r"listening on (udp://[0-9.]+:\d+)", line)
    if not match:
        process.kill()
        raise RuntimeError(f"serve-plant did not start: {line}")
    return process, match[1]


def stop_server(process):
    process.send_signal(signal.SIGTERM)
    rest = process.communicate(timeout=60)[1]
    found = re.search(r"stopped; (.*)", rest)
    return {key.strip(): int(value) for key, value in (item.rsplit(" ", 1) for item in found[1].split(", "))}


def run_client(case, url, trials, dt, *options):
    command = PILC + ["machine", "run", case, "--plant", url, "--trials", str(trials), "--dt", str(dt), "--json",
                      *options]
    print(f"$ {shown(command)}", file=sys.stderr, flush=True)
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{shown(command)} failed: {done.stderr}")
    return json.loads(done.stdout)


def simulated(case, trials, engine):
    experiment = case.experiment
    d_in, d_out = experiment.disturbances(case.seed)
    result = pilc.simulate_trials(experiment.plant, case.law(), experiment.reference, trials, input_disturbance=d_in,
                                  output_disturbance=d_out, noise_std=experiment.noise_std, seed=case.seed,
                                  engine=engine)
    return result.E


def compare(E, reference):
    E, reference = np.asarray(E, dtype=float), np.asarray(reference, dtype=float)
    return {"max_abs": float(np.max(np.abs(E - reference))),
            "max_rel": float(np.max(np.abs(E - reference) / np.abs(reference)))}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--case", default="robot")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    case = machine.load_case(args.case, args.seed)
    dt, K, n_samples = case.dt, args.trials, case.reference.shape[0]
    report = {"case": args.case, "trials": K, "dt": dt, "uptime_before": os.getloadavg()}
    folder = tempfile.mkdtemp(prefix="pilc-machine-")

    # 1. no faults, at the case's dt, logged (the uninterrupted run of 4.)
    server, url = start_server(args.case, args.seed)
    clean_log = os.path.join(folder, "clean")
    clean = run_client(args.case, url, K, dt, "--log", clean_log)
    compiled, steps = simulated(case, K, "auto"), simulated(case, K, "steps")
    report["loopback"] = {"E": clean["E"], "vs_compiled": compare(clean["E"], compiled),
                          "vs_steps": compare(clean["E"], steps), "resends": clean["resends"],
                          "latency_ms": clean["latency_ms"], "deadline_misses": clean["deadline_misses"]}

    # 3. round trip at 1 ms and free-running (same server)
    fast = run_client(args.case, url, K, 0.001)
    free = run_client(args.case, url, K, 0)
    report["round_trip"] = {f"dt={dt:g}": clean["latency_ms"] | {"deadline_misses": clean["deadline_misses"]},
                            "dt=0.001": fast["latency_ms"] | {"deadline_misses": fast["deadline_misses"],
                                                               "samples": K * n_samples,
                                                               "E_vs_steps": compare(fast["E"], steps)},
                            "free": free["latency_ms"] | {"E_vs_steps": compare(free["E"], steps)}}

    # 4. SIGKILL mid-campaign, then --resume
    killed_log = os.path.join(folder, "killed")
    command = PILC + ["machine", "run", args.case, "--plant", url, "--trials", str(K), "--dt", str(dt), "--log",
                      killed_log, "--json"]
    print(f"$ {shown(command)} & (killed with SIGKILL once trial_0002 is on disk)", file=sys.stderr, flush=True)
    victim = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while victim.poll() is None and not list(Path(killed_log).glob("trial_0002.*")):
        time.sleep(0.01)
    time.sleep(0.3 * dt * n_samples)              # well into trial 3
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    survived = machine.read_log(killed_log)
    resumed = run_client(args.case, url, K, dt, "--log", killed_log, "--resume")
    last_input = machine.read_log(killed_log).result.inputs[-1]
    clean_input = machine.read_log(clean_log).result.inputs[-1]
    report["kill_resume"] = {"trials_on_disk_after_kill": len(survived.trials),
                             "partial_files_left": sorted(n for n in os.listdir(killed_log) if n.startswith(".tmp")),
                             "E_equal": resumed["E"] == clean["E"],
                             "last_input_equal": bool(np.array_equal(last_input, clean_input))}
    stop_server(server)

    # 2. drops and jitter
    server, url = start_server(args.case, args.seed, "--drop", "0.02", "--jitter-ms", "5")
    dropped = run_client(args.case, url, K, dt)
    counts = stop_server(server)
    distinct = 1 + K * (1 + n_samples)
    report["drop_jitter"] = {"E_equal_to_loopback": dropped["E"] == clean["E"], "vs_steps": compare(dropped["E"], steps),
                             "client_resends": dropped["resends"],
                             "server_requests_beyond_distinct": counts["requests"] - distinct,
                             "dropped": counts["dropped requests"] + counts["dropped replies"],
                             "deadline_misses": dropped["deadline_misses"], "latency_ms": dropped["latency_ms"]}

    # 5. NaN and out-of-range measurements
    server, url = start_server(args.case, args.seed, "--inject", "nan@2:100", "--inject", "5@3:50")
    faults_log = os.path.join(folder, "faults")
    faulty = run_client(args.case, url, K, 0.001, "--output-range", "-3", "3", "--log", faults_log)
    stop_server(server)
    logged = machine.read_log(faults_log).result
    report["injection"] = {"faults": faulty["faults"], "learned": faulty["learned"], "E": faulty["E"],
                           "logged_fault_codes": {f"trial {k + 1}, sample {p}": int(logged.fault_codes[k, p])
                                                  for k, p in zip(*np.nonzero(logged.fault_codes))}}
    report["uptime_after"] = os.getloadavg()
    if args.json:
        print(json.dumps(report))
    else:
        print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
