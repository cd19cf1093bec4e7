"""A plant at the other end of a UDP socket (:mod:`pilc.machine.protocol`, version 1).

Each request waits ``timeout`` seconds for its reply and is sent again, with
the same sequence numbers, at most ``resends`` times; the plant answers a
repeated request from its cache without moving, so a lost request or a lost
reply costs time, never a wrong trial. Replies to earlier requests (late
duplicates) are recognised by their session, trial and sample and dropped.
After the last attempt :class:`~pilc.errors.PlantNotAnsweringError` is
raised: a dead plant is a clean error after at most
``(resends + 1) * timeout`` seconds.
"""

import math
import os
import socket
import time
from urllib.parse import urlsplit

import numpy as np

from pilc._validation import as_int, as_positive
from pilc.errors import PilcTypeError, PilcValueError, PlantNotAnsweringError, PlantProtocolError
from pilc.machine import protocol
from pilc.machine.plant_io import PlantInfo, PlantIO, Reply

__all__ = ["UDPPlantIO", "parse_udp_url"]


def _new_session():
    return int.from_bytes(os.urandom(4), "little")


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


class UDPPlantIO(PlantIO):
    """A plant served over UDP (:mod:`pilc.machine.protocol`), e.g. by ``pilc serve-plant``.

    Parameters
    ----------
    host : str
        Address of the plant.
    port : int
        Its UDP port (1-65535).
    timeout : float, default 0.02
        Seconds to wait for a reply before sending the request again.
    resends : int, default 5
        Times a request is sent again before the plant counts as not answering.

    Attributes
    ----------
    session : int
        Random 32-bit identifier in every request, drawn anew for each RESET.
    resends_total : int
        Resends so far (all requests).
    """

    def __init__(self, host, port, timeout=0.02, resends=5):
        if not isinstance(host, str) or not host:
            raise PilcTypeError(f"host must be a non-empty string, got {host!r}")
        self.port = as_int(port, "port", 1)
        if self.port > 65535:
            raise PilcValueError(f"port must be an integer 1-65535, got {port}")
        self.host = host
        self.timeout = as_positive(timeout, "timeout")
        self.resends = as_int(resends, "resends", 0)
        self.session = _new_session()
        self.resends_total = 0
        try:
            self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._socket.connect((host, self.port))
        except OSError as exc:
            raise PilcValueError(f"cannot reach udp://{host}:{self.port}: {exc}") from exc
        self._info = None
        self._trial = None

    @classmethod
    def from_url(cls, url, **options):
        """A :class:`UDPPlantIO` for ``"udp://HOST:PORT"``; ``options`` as for the constructor."""
        host, port = parse_udp_url(url)
        return cls(host, port, **options)

    @property
    def url(self):
        """``udp://HOST:PORT``."""
        return f"udp://{self.host}:{self.port}"

    def _request(self, kind, trial, sample, values=()):
        """Send a request until its reply comes; returns ``(message, resends)``."""
        request = protocol.Message(kind, self.session, trial, sample, np.empty(0))
        datagram = protocol.encode(kind, self.session, trial, sample, values)
        refused = False
        for attempt in range(self.resends + 1):
            try:
                self._socket.send(datagram)
            except ConnectionRefusedError:
                refused = True
            give_up = time.monotonic() + self.timeout
            while (remaining := give_up - time.monotonic()) > 0:
                self._socket.settimeout(remaining)
                try:
                    data = self._socket.recv(65536)
                except TimeoutError:
                    break
                except ConnectionRefusedError:
                    refused = True  # nothing listens (yet): wait out the attempt, then resend
                    continue
                try:
                    reply = protocol.decode(data)
                except PlantProtocolError:
                    continue
                if not reply.answers(request):
                    continue  # a late duplicate of an earlier reply
                self.resends_total += attempt
                if reply.kind == protocol.ERROR:
                    raise PlantProtocolError(
                        f"the plant at {self.url} refused {protocol.type_name(kind)} (trial index {trial}, "
                        f"sample {sample}): {protocol.error_name(reply.status)}: {reply.text}"
                    )
                return reply, attempt
        self.resends_total += self.resends
        hint = " (connection refused: is a plant server running there?)" if refused else ""
        raise PlantNotAnsweringError(
            f"the plant at {self.url} did not answer {protocol.type_name(kind)} (trial index {trial}, sample "
            f"{sample}) in {self.resends + 1} attempt(s) of {self.timeout * 1e3:g} ms{hint}"
        )

    def info(self):
        if self._info is None:
            reply, _ = self._request(protocol.HELLO, 0, 0)
            values = reply.values
            if values.size < 5:
                raise PlantProtocolError(f"the plant at {self.url} sent a HELLO reply with {values.size} values, not 5")
            if int(values[0]) != protocol.VERSION:
                raise PlantProtocolError(f"the plant at {self.url} speaks protocol version {int(values[0])}; "
                                         f"pilc speaks {protocol.VERSION}")
            n_samples = int(values[3]) or None
            self._info = PlantInfo(int(values[1]), int(values[2]), n_samples,
                                   None if math.isnan(values[4]) else float(values[4]))
        return self._info

    def _output(self, reply, what):
        n_outputs = self.info().n_outputs
        if reply.values.size != n_outputs:
            raise PlantProtocolError(f"the plant at {self.url} sent {reply.values.size} values for {what}; "
                                     f"expected {n_outputs}")
        return reply.values

    def reset(self, trial_index):
        trial_index = as_int(trial_index, "trial_index", 0)
        # A fresh session per RESET: the plant then resets even for a trial index it has seen (a second
        # campaign on this connection), and replies of an earlier trial never match.
        self.session = _new_session()
        reply, resends = self._request(protocol.RESET, trial_index, 0)
        self._trial = trial_index
        return Reply(self._output(reply, "y(0)"), resends)

    def exchange(self, sample, u):
        if self._trial is None:
            raise PilcValueError("exchange() before reset(): reset the plant for a trial first")
        reply, resends = self._request(protocol.STEP, self._trial, sample, u)
        return Reply(self._output(reply, f"y({sample + 1})"), resends)

    def close(self):
        self._socket.close()

    def __repr__(self):
        return f"UDPPlantIO({self.url!r}, timeout={self.timeout}, resends={self.resends})"
