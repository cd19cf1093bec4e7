"""A simulated plant served over UDP (:mod:`pilc.machine.protocol`, version 2), with fault injection.

:class:`PlantServer` puts a :class:`~pilc.machine.plant_io.PlantIO` (a
:class:`~pilc.machine.plant_io.SimulatedPlantIO`: either study's plant, or an
experiment file's, with its disturbance and noise) behind a UDP socket. It is
what ``pilc serve-plant`` runs, and the reference implementation of the
plant's side of the protocol (``docs/machine.md``):

* one session at a time: the session that RESET the plant (its address and
  session id) holds it until it sends RELEASE or stays silent for ``lease``
  seconds; a RESET or STEP of another session meanwhile is refused with
  ``BUSY``;
* a RESET with a new (session, trial, serial) resets the plant; the RESET just
  answered, repeated, is answered from the cache; a trial index past
  ``max_trials`` is refused before any work;
* a STEP for the sample after the last one moves the plant; the last one
  again is answered from the cache (the plant never moves twice); any other
  is refused with ``OUT_OF_ORDER``;
* sequence numbers: a RESET, STEP or RELEASE whose number is below the
  lowest the plant accepts (one above the holder's last) is a replay
  (``REPLAYED``); with a key, every request must carry a valid HMAC-SHA256
  tag (``AUTH_FAILED``) and every reply carries one;
* whatever else goes wrong becomes an ERROR reply: the server never dies of
  a datagram.

Fault injection, for tests and demonstrations: each request received and each
reply about to be sent is dropped with probability ``drop``; each reply waits
``delay + U(0, jitter)`` seconds; :class:`Injection` replaces a measurement
with a value (NaN, or one out of range). The injected value is part of the
cached reply, so a resend sees it too.
"""

import math
import re
import socket
import time
from dataclasses import dataclass

import numpy as np

from pilc._validation import as_float, as_int, as_positive
from pilc.errors import PilcError, PilcTypeError, PilcValueError, PlantProtocolError
from pilc.machine import protocol
from pilc.machine.plant_io import PlantIO

__all__ = ["PlantServer", "Injection", "parse_injection", "DEFAULT_LEASE", "DEFAULT_MAX_TRIALS"]

DEFAULT_LEASE = 5.0
"""Seconds of silence after which a session's hold on the plant lapses."""
DEFAULT_MAX_TRIALS = 1000
"""Trial indices a server serves by default (0-999): a RESET is bounded work (the simulated plant draws the
noise of every trial up to the one asked for)."""


@dataclass(frozen=True)
class Injection:
    """Replace the measurement ``y(sample)`` of one trial by ``value`` on every channel.

    Attributes
    ----------
    trial : int
        The trial, 1-based (trial 1 is the first).
    sample : int
        The sample index ``p`` of the measurement, 0-based.
    value : float
        NaN, or any number (e.g. one outside the controller's declared range).
    """

    trial: int
    sample: int
    value: float

    def __post_init__(self):
        as_int(self.trial, "injection trial", 1)
        as_int(self.sample, "injection sample", 0)
        if isinstance(self.value, bool) or not isinstance(self.value, (int, float)):
            raise PilcTypeError(f"injection value must be a number or NaN, got {self.value!r}")


_INJECTION = re.compile(r"^(?P<value>[^@]+)@(?P<trial>\d+):(?P<sample>\d+)$")


def parse_injection(text):
    """An :class:`Injection` from ``"VALUE@TRIAL:SAMPLE"`` (``"nan@2:40"``, ``"1e3@3:0"``).

    Parameters
    ----------
    text : str
    """
    match = _INJECTION.match(text.strip()) if isinstance(text, str) else None
    if match is None:
        raise PilcValueError(f"an injection must be VALUE@TRIAL:SAMPLE (e.g. nan@2:40, 1e3@3:0), got {text!r}")
    try:
        value = float(match["value"])
    except ValueError:
        raise PilcValueError(f"an injection's value must be a number or nan, got {match['value']!r}") from None
    trial, sample = int(match["trial"]), int(match["sample"])
    if trial < 1:
        raise PilcValueError(f"an injection's trial is 1-based (1 is the first trial), got {trial}")
    return Injection(trial, sample, value)


class PlantServer:
    """Serve a :class:`~pilc.machine.plant_io.PlantIO` over UDP (module docstring).

    Parameters
    ----------
    plant_io : PlantIO
        The plant (usually a :class:`~pilc.machine.plant_io.SimulatedPlantIO`).
    host : str, default "127.0.0.1"
        Address to bind. Without ``key`` only a loopback address (127.0.0.0/8)
        is allowed.
    port : int, default 0
        UDP port; 0 lets the system choose (see :attr:`address`).
    drop : float, default 0
        Probability, in [0, 1), of dropping each request received and each
        reply about to be sent.
    delay, jitter : float, default 0
        Each reply is sent ``delay + U(0, jitter)`` seconds late.
    injections : sequence of Injection
    fault_seed : int, default 0
        Seed of the drops and the jitter.
    key : bytes, optional
        Pre-shared key (:func:`pilc.machine.protocol.load_key`): every request
        must then carry a valid HMAC-SHA256 tag and every reply carries one.
    lease : float, default 5
        Seconds of silence after which a session's hold on the plant lapses
        (:data:`DEFAULT_LEASE`).
    max_trials : int, default 1000
        Trial indices served: 0 to ``max_trials - 1`` (:data:`DEFAULT_MAX_TRIALS`);
        a RESET past them is refused before any work.
    """

    def __init__(self, plant_io, host="127.0.0.1", port=0, drop=0.0, delay=0.0, jitter=0.0, injections=(),
                 fault_seed=0, *, key=None, lease=DEFAULT_LEASE, max_trials=DEFAULT_MAX_TRIALS):
        if not isinstance(plant_io, PlantIO):
            raise PilcTypeError(f"plant_io must be a pilc.machine.PlantIO, got {type(plant_io).__name__}")
        port = as_int(port, "port", 0)
        if port > 65535:
            raise PilcValueError(f"port must be an integer 0-65535, got {port}")
        self.drop = as_float(drop, "drop")
        if not 0.0 <= self.drop < 1.0:
            raise PilcValueError(f"drop must be a probability in [0, 1), got {drop}")
        self.delay, self.jitter = as_float(delay, "delay"), as_float(jitter, "jitter")
        if self.delay < 0 or self.jitter < 0:
            raise PilcValueError(f"delay and jitter must be >= 0 seconds, got {delay} and {jitter}")
        if not all(isinstance(item, Injection) for item in injections):
            raise PilcTypeError("injections must be pilc.machine.Injection objects (see parse_injection)")
        self.key = protocol.as_key(key)
        self.lease = as_positive(lease, "lease")
        self.max_trials = as_int(max_trials, "max_trials", 1, 2**32)
        self.injections = {(item.trial - 1, item.sample): float(item.value) for item in injections}
        self.plant_io = plant_io
        self.info = plant_io.info()
        self._random = np.random.default_rng(as_int(fault_seed, "fault_seed", 0))
        refused = PilcValueError(f"serving on {host} without a key is refused: without a key (--key-file) only a "
                                 "loopback address such as 127.0.0.1 may be bound, since anyone who reaches the port "
                                 "could drive the plant")
        if self.key is None and (not isinstance(host, str) or protocol.outside_loopback(host)):
            raise refused     # before binding: not even a moment on a network address
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.bind((host, port))
        except (OSError, OverflowError, UnicodeError, TypeError) as exc:
            self._socket.close()
            raise PilcValueError(f"cannot serve on udp://{host}:{port}: {exc}") from exc
        if self.key is None and not protocol.is_loopback(self._socket.getsockname()[0]):
            self._socket.close()
            raise refused
        # Sequence numbers below _floor are replays. Starting from the wall clock in ns puts every datagram of
        # an earlier run of this server below it (no run accepts a request per nanosecond).
        self._floor = time.time_ns()
        self._clock = time.monotonic
        self._stopping = False
        self._holder = None       # (sender, session) holding the plant
        self._seen = 0.0          # self._clock() of the holder's last accepted request
        self._current = None      # (holder, trial, serial) of the last RESET
        self._reset_reply = None  # values of its reply
        self._last = None         # (sample, values) of the last STEP answered
        self.counts = dict(requests=0, replies=0, dropped_requests=0, dropped_replies=0, cached=0, errors=0,
                           busy=0, replayed=0, auth_failed=0, internal=0, foreign_dropped=0)

    @property
    def address(self):
        """``(host, port)`` the server listens on."""
        return self._socket.getsockname()

    @property
    def url(self):
        """``udp://HOST:PORT``."""
        host, port = self.address
        return f"udp://{host}:{port}"

    def handle(self, data, sender=None):
        """The reply (bytes) to one request datagram, or ``None`` for no reply (not a pilc message).

        Never raises: whatever goes wrong while handling a request becomes an
        ERROR reply (``INTERNAL`` for a failure of the plant itself).

        Parameters
        ----------
        data : bytes
        sender : tuple, optional
            ``(host, port)`` of the request's sender: part of the session's
            identity (``None``: one local caller).
        """
        request = None
        try:
            try:
                request = protocol.decode(data, self.key)
            except PlantProtocolError as exc:
                if exc.code is None:
                    return None
                if exc.code == protocol.error_code("UNSUPPORTED_VERSION"):
                    self.counts["errors"] += 1
                    return protocol.version_error(data)
                if exc.code == protocol.error_code("AUTH_FAILED"):
                    self.counts["auth_failed"] += 1
                request = exc.message or protocol.Message(0, 0, 0, 0, np.empty(0))
                return self._error(request, protocol.error_name(exc.code), str(exc))
            if request.tagged and self.key is None:
                self.counts["auth_failed"] += 1
                return self._error(request, "AUTH_FAILED", "the datagram carries a tag but this plant has no key")
            return self._dispatch(request, sender)
        except Exception as exc:  # the server never dies of a datagram
            self.counts["internal"] += 1
            request = request or protocol.Message(0, 0, 0, 0, np.empty(0))
            try:
                return self._error(request, "INTERNAL", f"{type(exc).__name__}: {exc}")
            except Exception:
                return None

    def _dispatch(self, request, sender):
        if request.kind == protocol.HELLO:
            info = self.info
            return self._reply(request, protocol.hello_values(info.n_inputs, info.n_outputs, info.n_samples, info.dt,
                                                              self.max_trials, self.lease, self._floor))
        if request.kind not in (protocol.RESET, protocol.STEP, protocol.RELEASE):
            return self._error(request, "UNKNOWN_TYPE", f"unknown request type {request.kind}")
        if request.seq < self._floor:
            self.counts["replayed"] += 1
            return self._error(request, "REPLAYED", f"sequence number {request.seq} is below {self._floor}, the "
                                                    "lowest this plant accepts (a replay, or a stale resend)")
        peer, now = (sender, request.session), self._clock()
        held = self._holder is not None and now - self._seen < self.lease
        if held and peer != self._holder:
            self.counts["busy"] += 1
            host = "this process" if self._holder[0] is None else "udp://%s:%s" % self._holder[0][:2]
            return self._error(request, "BUSY", f"the plant is held by session {self._holder[1]:#010x} of {host} "
                                                f"for up to {self.lease - (now - self._seen):.3g} s more")
        if request.kind == protocol.RESET:
            reply = self._reset(request, peer)
        elif request.kind == protocol.STEP:
            reply = self._step(request, peer)
        else:
            reply = self._release(request, peer)
        if self._holder == peer:
            self._floor, self._seen = max(self._floor, request.seq + 1), now
        return reply

    def _reply(self, request, values):
        return protocol.encode(request.kind | protocol.REPLY, request.session, request.trial, request.sample, values,
                               seq=request.seq, key=self.key)

    def _error(self, request, name, text):
        self.counts["errors"] += 1
        return protocol.encode(protocol.ERROR, request.session, request.trial, request.sample,
                               status=protocol.error_code(name), text=text, seq=request.seq, key=self.key)

    def _measurement(self, trial, sample, output):
        value = self.injections.get((trial, sample))
        output = np.array(output, dtype=float)
        if value is not None:
            output[:] = value
        return output

    def _reset(self, request, peer):
        key = (peer, request.trial, request.sample)
        if key == self._current and self._reset_reply is not None:
            self.counts["cached"] += 1
            return self._reply(request, self._reset_reply)
        if request.trial >= self.max_trials:
            return self._error(request, "BEYOND_TRIAL", f"trial index {request.trial} is past this plant's limit: "
                                                        f"it serves trial indices 0-{self.max_trials - 1}")
        try:
            reply = self.plant_io.reset(request.trial)
        except PilcError as exc:
            return self._error(request, "BEYOND_TRIAL", str(exc))
        self._holder, self._current, self._last = peer, key, None
        self._reset_reply = self._measurement(request.trial, 0, reply.output)
        return self._reply(request, self._reset_reply)

    def _step(self, request, peer):
        if self._current is None or (self._current[0], self._current[1]) != (peer, request.trial):
            return self._error(request, "OUT_OF_ORDER", "STEP for a trial that was not RESET in this session")
        if self._last is not None and request.sample == self._last[0]:
            self.counts["cached"] += 1
            return self._reply(request, self._last[1])
        expected = 0 if self._last is None else self._last[0] + 1
        if request.sample != expected:
            return self._error(request, "OUT_OF_ORDER", f"STEP for sample {request.sample}; expected {expected}")
        n_samples = self.info.n_samples
        if n_samples is not None and request.sample >= n_samples:
            return self._error(request, "BEYOND_TRIAL", f"sample {request.sample} is past the {n_samples} samples "
                                                        f"(STEP indices 0-{n_samples - 1})")
        if request.values.size != self.info.n_inputs:
            return self._error(request, "WRONG_SIZE",
                               f"STEP carries {request.values.size} inputs; this plant has {self.info.n_inputs}")
        if not np.all(np.isfinite(request.values)):
            return self._error(request, "NOT_FINITE", "the input must be finite")
        reply = self.plant_io.exchange(request.sample, request.values)
        values = self._measurement(request.trial, request.sample + 1, reply.output)
        self._last = (request.sample, values)
        return self._reply(request, values)

    def _release(self, request, peer):
        if self._holder == peer:
            self._holder, self._current, self._reset_reply, self._last = None, None, None, None
            self._floor = max(self._floor, request.seq + 1)
        return self._reply(request, ())

    def _dropped(self):
        return self.drop > 0 and self._random.random() < self.drop

    def serve(self, duration=None, max_requests=None):
        """Answer requests until ``duration`` seconds or ``max_requests`` requests have passed (default: forever).

        Parameters
        ----------
        duration : float, optional
        max_requests : int, optional
        """
        stop = None if duration is None else time.monotonic() + as_float(duration, "duration")
        while max_requests is None or self.counts["requests"] < max_requests:
            if stop is not None:
                remaining = stop - time.monotonic()
                if remaining <= 0:
                    return
                self._socket.settimeout(remaining)
            try:
                data, sender = self._socket.recvfrom(65536)
            except TimeoutError:
                return
            except OSError:
                if self._socket.fileno() < 0:
                    return
                continue      # e.g. ICMP port unreachable of an earlier reply
            if self._stopping:
                return
            self.counts["requests"] += 1
            if self.key is None and not protocol.is_loopback(sender[0]):
                self.counts["foreign_dropped"] += 1
                continue
            if self._dropped():
                self.counts["dropped_requests"] += 1
                continue
            reply = self.handle(data, sender)
            if reply is None:
                continue
            if self._dropped():
                self.counts["dropped_replies"] += 1
                continue
            wait = self.delay + (self._random.random() * self.jitter if self.jitter > 0 else 0.0)
            if wait > 0:
                time.sleep(wait)
            try:
                self._socket.sendto(reply, sender)
                self.counts["replies"] += 1
            except OSError:
                continue

    def stop(self):
        """End :meth:`serve` running in another thread (it returns at once, before answering anything more;
        the server does not serve again)."""
        self._stopping = True
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as waker:   # wakes the blocked receive
            waker.sendto(b"", self.address)

    def close(self):
        """Close the socket."""
        self._socket.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def __repr__(self):
        return f"PlantServer({self.plant_io!r}, {self.url}, drop={self.drop}, delay={self.delay}, jitter={self.jitter})"


def describe_injections(injections):
    """Text for the server's start-up line."""
    return ", ".join(f"{'nan' if math.isnan(i.value) else f'{i.value:g}'}@{i.trial}:{i.sample}" for i in injections)
