"""The plant protocol, version 1: binary UDP datagrams between pilc and a plant.

pilc (the controller) sends requests; the plant answers each with exactly one
reply. Every datagram is a 24-byte header followed by ``count`` IEEE-754
float64 values, all little-endian (``docs/machine.md`` has the byte table)::

    offset  size  type      field
    0       4     char[4]   magic "PILC"
    4       1     uint8     version (1)
    5       1     uint8     type (below)
    6       2     uint16    status: 0 in requests and replies, an error code in ERROR replies
    8       4     uint32    session: drawn by the controller for each RESET, echoed
    12      4     uint32    trial index (0-based), echoed
    16      4     uint32    sample index p (0-based), echoed
    20      2     uint16    count of float64 values that follow
    22      2     uint16    reserved, 0
    24      8*count float64 values

Requests and their replies (reply type = request type + 0x80):

* ``HELLO`` (1): no values. Reply: ``[version, m_u, m_y, n_samples, dt]``
  (``n_samples`` 0 and ``dt`` NaN when the plant has none).
* ``RESET`` (2) for trial ``k``: put the plant in its initial state for trial
  ``k`` (its disturbance and noise for that trial). Reply: ``y(0)``, ``m_y``
  values.
* ``STEP`` (3) for sample ``p``: apply ``u(p)`` (``m_u`` values) and move to
  sample ``p + 1``. Reply: ``y(p + 1)``, ``m_y`` values.

Idempotence: a request equal in type, session, trial and sample to the one
just answered gets the same reply again, byte for byte, and the plant does
not move; so a controller resends a request whose reply it lost without
ever advancing the plant twice.

``ERROR`` (0xFF) replies echo the request's session, trial and sample, carry
an error code in ``status`` (:data:`ERRORS`), no values, and a UTF-8 message
in the bytes after the header.
"""

import math
import struct
from dataclasses import dataclass

import numpy as np

from pilc.errors import PlantProtocolError

__all__ = [
    "MAGIC", "VERSION", "HEADER", "HELLO", "RESET", "STEP", "ERROR", "REPLY", "ERRORS", "Message",
    "encode", "decode", "error_name",
]

MAGIC = b"PILC"
VERSION = 1
HEADER = struct.Struct("<4sBBHIIIHH")
"""magic, version, type, status, session, trial, sample, count, reserved: 24 bytes, little-endian."""

HELLO, RESET, STEP = 1, 2, 3
REPLY = 0x80
"""Added to a request's type to make its reply's type."""
ERROR = 0xFF

ERRORS = {
    1: "BAD_MESSAGE",          # too short, or count does not match the length
    2: "UNSUPPORTED_VERSION",  # the plant speaks another version (its own in the message)
    3: "UNKNOWN_TYPE",
    4: "WRONG_SIZE",           # a STEP with a number of inputs other than m_u
    5: "OUT_OF_ORDER",         # a STEP that does not follow the last one, or of a trial that was not RESET
    6: "BEYOND_TRIAL",         # a sample past the trial's length, or a trial the plant has no data for
    7: "NOT_FINITE",           # an input that is NaN or infinite
}
"""ERROR reply status codes."""

_CODES = {name: code for code, name in ERRORS.items()}
_MAX_COUNT = (65507 - HEADER.size) // 8
_TYPE_NAMES = {HELLO: "HELLO", RESET: "RESET", STEP: "STEP"}


def error_name(code):
    """The name of an ERROR status code (``"UNKNOWN(n)"`` for one this version does not define)."""
    return ERRORS.get(code, f"UNKNOWN({code})")


def type_name(kind):
    """``"HELLO"``, ``"RESET"``, ``"STEP"``, their replies or ``"ERROR"``."""
    if kind == ERROR:
        return "ERROR"
    if kind & REPLY and kind & ~REPLY in _TYPE_NAMES:
        return _TYPE_NAMES[kind & ~REPLY] + "_REPLY"
    return _TYPE_NAMES.get(kind, f"type {kind}")


@dataclass(frozen=True)
class Message:
    """One decoded datagram.

    Attributes
    ----------
    kind : int
        Message type.
    session, trial, sample : int
    values : ndarray of float64
    status : int
        Error code of an ERROR reply, else 0.
    version : int
    text : str
        Message of an ERROR reply.
    """

    kind: int
    session: int
    trial: int
    sample: int
    values: np.ndarray
    status: int = 0
    version: int = VERSION
    text: str = ""

    def answers(self, request):
        """Whether this reply belongs to ``request`` (same session, trial, sample; its reply or an error)."""
        return ((self.session, self.trial, self.sample) == (request.session, request.trial, request.sample)
                and self.kind in (request.kind | REPLY, ERROR))


def encode(kind, session, trial, sample, values=(), status=0, text="", version=VERSION):
    """One datagram (bytes) of the protocol.

    Parameters
    ----------
    kind : int
        ``HELLO``, ``RESET``, ``STEP``, a reply type or ``ERROR`` (module docstring).
    session, trial, sample : int
        Unsigned 32-bit.
    values : sequence of float
    status : int
        Error code (ERROR replies only).
    text : str
        Error message (ERROR replies only).
    version : int
    """
    values = np.ascontiguousarray(values, dtype="<f8").reshape(-1)
    if values.size > _MAX_COUNT:
        raise PlantProtocolError(f"a message holds at most {_MAX_COUNT} values, got {values.size}")
    header = HEADER.pack(MAGIC, version, kind, status, session & 0xFFFFFFFF, trial & 0xFFFFFFFF,
                         sample & 0xFFFFFFFF, values.size, 0)
    return header + values.tobytes() + text.encode("utf-8")


def decode(data):
    """A :class:`Message` from a datagram.

    Raises
    ------
    PlantProtocolError
        ``data`` is shorter than the header, lacks the magic, or its count of
        values does not fit its length. Its ``code`` attribute is the
        :data:`ERRORS` code to answer with (``None``: not a pilc message).
    """
    if len(data) < HEADER.size:
        raise _bad(f"a datagram of {len(data)} bytes is shorter than the {HEADER.size}-byte header", None)
    magic, version, kind, status, session, trial, sample, count, _ = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise _bad(f"the datagram does not start with {MAGIC!r}", None)
    body = HEADER.size + 8 * count
    if len(data) < body:
        raise _bad(f"count says {count} values ({body} bytes) but the datagram has {len(data)} bytes",
                   _CODES["BAD_MESSAGE"])
    values = np.frombuffer(data, dtype="<f8", count=count, offset=HEADER.size).astype(float)
    text = data[body:].decode("utf-8", errors="replace") if kind == ERROR else ""
    return Message(kind, session, trial, sample, values, status, version, text)


def _bad(message, code):
    error = PlantProtocolError(message)
    error.code = code
    return error


def hello_values(n_inputs, n_outputs, n_samples, dt):
    """The values of a HELLO reply."""
    return [VERSION, n_inputs, n_outputs, n_samples or 0, math.nan if dt is None else float(dt)]
