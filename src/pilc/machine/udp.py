"""A plant at the other end of a UDP socket (:mod:`pilc.machine.protocol`, version 2).

Each request waits ``timeout`` seconds (default: the plant's dt, at least
20 ms, :func:`default_timeout`) for its reply and is sent again at most
``resends`` times, with the same type, session, trial, sample and values but
a new sequence number (and tag); the plant answers a repeated request from
its cache without moving, so a lost request or a lost reply costs time, never
a wrong trial. A reply is taken only if it echoes the session, trial, sample
and the sequence number of one of the request's attempts (late duplicates
and replays are dropped) and, with a key, its tag is valid. After the last
attempt :class:`~pilc.errors.PlantNotAnsweringError` is raised: a dead plant
is a clean error after at most ``(resends + 1) * timeout`` seconds.

One :class:`UDPPlantIO` is one session: its session id is drawn when it is
made; each RESET carries a new serial in its sample field, so a second
campaign on the same object resets the plant again. :meth:`UDPPlantIO.close`
releases the plant (RELEASE) for the next controller.
"""

import socket
import time
from urllib.parse import urlsplit

from pilc._validation import as_float, as_int, as_positive
from pilc.errors import PilcTypeError, PilcValueError, PlantNotAnsweringError, PlantProtocolError
from pilc.machine import protocol
from pilc.machine.plant_io import PlantInfo, PlantIO, Reply

__all__ = ["UDPPlantIO", "parse_udp_url", "default_timeout"]

_BUSY_POLL = 0.05
"""Seconds between RESET attempts while the plant is held by another session."""

MIN_TIMEOUT = 0.02
"""Shortest default timeout, s (a loopback round trip of ``pilc serve-plant`` is well under 1 ms)."""

HELLO_TIMEOUT = 0.1
"""Seconds each HELLO attempt waits when the timeout is derived from dt (the plant's dt is not known yet)."""


def default_timeout(dt):
    """The timeout of one attempt when none is given: ``max(dt, 20 ms)`` (20 ms for ``dt`` None or 0).

    A plant answers within its sample period or the loop misses its deadline
    anyway; waiting at least one period keeps a slow but working plant from
    counting as dead.
    """
    return MIN_TIMEOUT if not dt else max(float(dt), MIN_TIMEOUT)


def parse_udp_url(url, name="plant"):
    """``(host, port)`` from ``"udp://HOST:PORT"``.

    Parameters
    ----------
    url : str
    name : str
        The parameter's name in error messages.
    """
    if not isinstance(url, str):
        raise PilcTypeError(f"{name} must be a string udp://HOST:PORT, got {url!r}")
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "udp" or not parts.hostname or port is None or port == 0 or parts.path not in ("", "/"):
        raise PilcValueError(f"{name} must be udp://HOST:PORT with a port 1-65535, got {url!r}")
    return parts.hostname, port


def _refusal(url, kind, trial, sample, reply):
    name = protocol.error_name(reply.status)
    error = PlantProtocolError(f"the plant at {url} refused {protocol.type_name(kind)} (trial index {trial}, "
                               f"sample {sample}): {name}: {reply.text}")
    error.code, error.name = reply.status, name
    return error


class UDPPlantIO(PlantIO):
    """A plant served over UDP (:mod:`pilc.machine.protocol`), e.g. by ``pilc serve-plant``.

    Parameters
    ----------
    host : str
        Address of the plant. Without ``key`` only a loopback address.
    port : int
        Its UDP port (1-65535).
    timeout : float, optional
        Seconds to wait for a reply before sending the request again.
        Default: :func:`default_timeout` of the dt the plant's HELLO announces
        (``max(dt, 20 ms)``; each HELLO attempt waits 0.1 s).
    resends : int, default 5
        Times a request is sent again before the plant counts as not answering.
    key : bytes, optional
        Pre-shared key (:func:`pilc.machine.protocol.load_key`), the plant's:
        every request then carries an HMAC-SHA256 tag and every reply must.
    busy_wait : float, optional
        Seconds a RESET waits for a plant held by another session (``BUSY``)
        before it fails. Default: the lease the plant announces plus 1 s (a
        crashed controller's hold lapses by then); 0 fails at once.

    Attributes
    ----------
    session : int
        Random 32-bit identifier of this controller's session.
    resends_total : int
        Resends so far (all requests).
    rejected : int
        Datagrams received and dropped: bad tags, other versions, malformed.
    """

    def __init__(self, host, port, timeout=None, resends=5, *, key=None, busy_wait=None):
        if not isinstance(host, str) or not host:
            raise PilcTypeError(f"host must be a non-empty string, got {host!r}")
        self.port = as_int(port, "port", 1)
        if self.port > 65535:
            raise PilcValueError(f"port must be an integer 1-65535, got {port}")
        self.host = host
        self.timeout = None if timeout is None else as_positive(timeout, "timeout")
        self._derived = timeout is None
        self.resends = as_int(resends, "resends", 0)
        self.key = protocol.as_key(key)
        self.busy_wait = None if busy_wait is None else as_float(busy_wait, "busy_wait", 0.0)
        self.session = protocol.new_nonce(32)
        self.resends_total = 0
        self.rejected = 0
        refused = PilcValueError(f"a plant at {host} without a key is refused: without a key (key_file, --key-file) "
                                 "pilc talks only to a loopback address such as 127.0.0.1")
        if self.key is None and protocol.outside_loopback(host):
            raise refused
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.connect((host, self.port))
        except (OSError, OverflowError, UnicodeError) as exc:
            self._socket.close()
            raise PilcValueError(f"cannot reach udp://{host}:{self.port}: {exc}") from exc
        if self.key is None and not protocol.is_loopback(self._socket.getpeername()[0]):
            self._socket.close()
            raise refused
        self._info = None
        self._hello = None
        self._seq = None
        self._trial = None
        self._serial = 0
        self._notes = set()
        self._late = 0

    @classmethod
    def from_url(cls, url, **options):
        """A :class:`UDPPlantIO` for ``"udp://HOST:PORT"``; ``options`` as for the constructor."""
        host, port = parse_udp_url(url)
        return cls(host, port, **options)

    @property
    def url(self):
        """``udp://HOST:PORT``."""
        return f"udp://{self.host}:{self.port}"

    def _next_seq(self, kind):
        if kind == protocol.HELLO:
            return protocol.new_nonce(64)   # HELLO is not replay-checked; a nonce makes its reply fresh
        seq, self._seq = self._seq, self._seq + 1
        return seq

    def _decode(self, data):
        """The reply in ``data``, or ``None`` for one to drop (noted for the final error)."""
        try:
            return protocol.decode(data, self.key)
        except PlantProtocolError as exc:
            self.rejected += 1
            if exc.code == protocol.error_code("UNSUPPORTED_VERSION"):
                text = data[24:].decode("utf-8", errors="replace")[:200]
                note = (f"answered in protocol version {exc.version} ({text!r}); pilc speaks version "
                        f"{protocol.VERSION}")
                if self.key is None:
                    raise PlantProtocolError(f"the plant at {self.url} {note}") from None
                note = "the plant " + note
                self._notes.add(note)   # with a key, an untagged datagram may be forged: note it, wait on
            elif exc.code == protocol.error_code("AUTH_FAILED"):
                self._notes.add("replies with a missing or wrong tag came (is the key the plant's?)")
            return None

    def _request(self, kind, trial, sample, values=()):
        """Send a request until its reply comes; returns ``(message, resends)``."""
        if kind != protocol.HELLO and self._seq is None:
            self.info()
        sent = []
        refused = False
        for attempt in range(self.resends + 1):
            seq = self._next_seq(kind)
            sent.append(protocol.Message(kind, self.session, trial, sample, (), seq=seq))
            datagram = protocol.encode(kind, self.session, trial, sample, values, seq=seq, key=self.key)
            try:
                self._socket.send(datagram)
            except ConnectionRefusedError:
                refused = True
            timeout = HELLO_TIMEOUT if self.timeout is None else self.timeout
            give_up = time.monotonic() + timeout
            while (remaining := give_up - time.monotonic()) > 0:
                self._socket.settimeout(remaining)
                try:
                    data = self._socket.recv(65536)
                except TimeoutError:
                    break
                except ConnectionRefusedError:
                    refused = True  # nothing listens (yet): wait out the attempt, then resend
                    continue
                reply = self._decode(data)
                if reply is None:
                    continue
                if not any(reply.answers(request) for request in sent):
                    if reply.session == self.session and reply.kind != protocol.ERROR:
                        self._late += 1   # a reply to an earlier request: the plant answers slower than the timeout
                    continue  # a late duplicate of an earlier reply, a replay, or not a reply
                if reply.kind == protocol.ERROR and reply.status == protocol.error_code("REPLAYED"):
                    continue  # an earlier attempt arrived after a later one: that one's reply comes
                self.resends_total += attempt
                if reply.kind == protocol.ERROR:
                    raise _refusal(self.url, kind, trial, sample, reply)
                if reply.status != 0:
                    raise PlantProtocolError(f"the plant at {self.url} sent a {protocol.type_name(reply.kind)} with "
                                             f"status {reply.status}; a reply other than ERROR has status 0")
                return reply, attempt
        self.resends_total += self.resends
        hint = " (connection refused: is a plant server running there?)" if refused else ""
        notes = sorted(self._notes)
        if self._late:
            notes.append(f"{self._late} reply(ies) to earlier requests came after their attempts had timed out: "
                         "the plant may answer slower than the timeout (raise it: timeout=, --timeout-ms)")
        notes = "".join(f"; {note}" for note in notes)
        raise PlantNotAnsweringError(
            f"the plant at {self.url} did not answer {protocol.type_name(kind)} (trial index {trial}, sample "
            f"{sample}) in {self.resends + 1} attempt(s) of {timeout * 1e3:g} ms{hint}{notes}"
        )

    def info(self):
        if self._info is None:
            reply, _ = self._request(protocol.HELLO, 0, 0)
            hello = protocol.parse_hello(reply.values, f"the plant at {self.url}")
            self._hello, self._seq = hello, hello.next_seq
            if self._derived:
                self.timeout = default_timeout(hello.dt)
            self._info = PlantInfo(hello.n_inputs, hello.n_outputs, hello.n_samples, hello.dt)
        return self._info

    @property
    def trial_limit(self):
        """Trial indices the plant serves (0 to ``trial_limit - 1``; ``None``: any), from its HELLO."""
        self.info()
        return self._hello.trial_limit

    def _output(self, reply, what):
        n_outputs = self.info().n_outputs
        if reply.values.size != n_outputs:
            raise PlantProtocolError(f"the plant at {self.url} sent {reply.values.size} values for {what}; "
                                     f"expected {n_outputs}")
        return reply.values

    def reset(self, trial_index):
        trial_index = as_int(trial_index, "trial_index", 0, 2**32 - 1)
        self.info()
        # A new serial per reset() call: the plant resets even for a trial index it has just served (a second
        # campaign on this object); a resend carries the same serial and is answered from the plant's cache.
        self._serial = (self._serial + 1) & 0xFFFFFFFF
        wait = self._hello.lease + 1.0 if self.busy_wait is None else self.busy_wait
        give_up = time.monotonic() + wait
        while True:
            try:
                reply, resends = self._request(protocol.RESET, trial_index, self._serial)
                break
            except PlantProtocolError as exc:
                if getattr(exc, "name", None) != "BUSY" or time.monotonic() >= give_up:
                    raise
                time.sleep(min(_BUSY_POLL, max(0.0, give_up - time.monotonic())))
        self._trial = trial_index
        return Reply(self._output(reply, "y(0)"), resends)

    def exchange(self, sample, u):
        if self._trial is None:
            raise PilcValueError("exchange() before reset(): reset the plant for a trial first")
        reply, resends = self._request(protocol.STEP, self._trial, sample, u)
        return Reply(self._output(reply, f"y({sample + 1})"), resends)

    def release(self):
        """Tell the plant this session is done (one RELEASE, not resent; a lost one lapses with the lease)."""
        if self._trial is None or self._seq is None:
            return
        self._trial = None
        seq = self._next_seq(protocol.RELEASE)
        try:
            self._socket.send(protocol.encode(protocol.RELEASE, self.session, 0, 0, seq=seq, key=self.key))
            self._socket.settimeout(min(self.timeout or MIN_TIMEOUT, 0.05))
            self._socket.recv(65536)
        except OSError:
            pass

    def close(self):
        """Release the plant (:meth:`release`) and close the socket."""
        if self._socket.fileno() >= 0:
            self.release()
            self._socket.close()

    def __repr__(self):
        return f"UDPPlantIO({self.url!r}, timeout={self.timeout}, resends={self.resends})"
