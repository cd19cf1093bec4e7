"""pilc on a machine: a real-time trial runner, plant I/O, faults, crash-safe trial logs.

* :func:`run_trials` - a law's step API against a plant, paced to a
  drift-free deadline, recording per sample the measurement, the input, the
  latency, the deadline slack and any fault (:class:`MachineResult`);
* :class:`PlantIO` - what the runner needs of a plant, with
  :class:`SimulatedPlantIO` (any :class:`pilc.lti.plants.Plant`) and :class:`UDPPlantIO`
  (a plant over UDP, :mod:`pilc.machine.protocol`);
* :class:`PlantServer` - a simulated plant served over UDP, with fault
  injection (``pilc serve-plant``);
* :class:`FaultPolicy` - a plant that does not answer or refuses a request,
  bad measurements, missed deadlines, the watchdog, and what to do about
  each (:mod:`pilc.machine.faults`);
* :class:`TrialLog` / :func:`read_log` - every trial on disk as it ends, with
  the law's state and a checksum, one writer per folder, so a stopped
  campaign resumes (``resume=True``) from files known to be pilc's.

``docs/machine.md`` describes the protocol byte by byte and the measured
figures.
"""

from pilc.machine.cases import CASES, Case, load_case
from pilc.machine.faults import ACTIONS, FAULT_BITS, FAULT_KINDS, PLANT_ACTIONS, Fault, FaultPolicy
from pilc.machine.plant_io import PlantInfo, PlantIO, Reply, SimulatedPlantIO
from pilc.machine.result import MachineResult, MachineTrial
from pilc.machine.runner import run_trials
from pilc.machine.server import Injection, PlantServer, parse_injection
from pilc.machine.trial_log import LOG_FORMATS, LoggedRun, TrialLog, read_log
from pilc.machine.udp import UDPPlantIO, default_timeout, parse_udp_url

__all__ = [
    "run_trials",
    "PlantIO",
    "PlantInfo",
    "Reply",
    "SimulatedPlantIO",
    "UDPPlantIO",
    "parse_udp_url",
    "default_timeout",
    "PlantServer",
    "Injection",
    "parse_injection",
    "FaultPolicy",
    "Fault",
    "FAULT_KINDS",
    "FAULT_BITS",
    "ACTIONS",
    "PLANT_ACTIONS",
    "MachineResult",
    "MachineTrial",
    "TrialLog",
    "LoggedRun",
    "read_log",
    "LOG_FORMATS",
    "Case",
    "CASES",
    "load_case",
]
