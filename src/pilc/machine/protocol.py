"""The plant protocol, version 2: binary UDP datagrams between pilc and a plant.

pilc (the controller) sends requests; the plant answers each with exactly one
reply. Every datagram is a 32-byte header, ``count`` IEEE-754 float64 values,
in an ERROR reply a UTF-8 message, and, when the two sides share a key, a
32-byte HMAC-SHA256 tag; all little-endian (``docs/machine.md`` has the byte
tables and the plant's rules)::

    offset  size  type      field
    0       4     char[4]   magic "PILC"
    4       1     uint8     version (2)
    5       1     uint8     type (below)
    6       2     uint16    status: 0, or an error code in an ERROR reply
    8       4     uint32    session: drawn by the controller, echoed
    12      4     uint32    trial index (0-based), echoed
    16      4     uint32    sample index p (RESET: the controller's RESET serial), echoed
    20      2     uint16    count of float64 values that follow
    22      2     uint16    flags: bit 0 set = a tag ends the datagram; other bits 0
    24      8     uint64    sequence number of the request (a reply echoes its request's)
    32      8*count float64 values
    ..      ..    bytes     ERROR replies only: UTF-8 message
    end-32  32    bytes     with a key: HMAC-SHA256(key, every byte before the tag)

Requests and their replies (reply type = request type + 0x80):

* ``HELLO`` (1): no values. Reply: :func:`hello_values`.
* ``RESET`` (2) for trial ``k``: initial state for trial ``k``. Reply: ``y(0)``.
* ``STEP`` (3) for sample ``p``: apply ``u(p)``, move to ``p + 1``. Reply: ``y(p + 1)``.
* ``RELEASE`` (4): the controller is done; the plant is free. Reply: no values.

The trial-level protocol (a target that runs whole trials at its own clock,
:mod:`pilc.machine.trial_mode`, docs/realtime.md) adds four requests in the
same header, sessions, sequence numbers and tags:

* ``TARGET`` (5): no values. Reply: ``[NFF, NS, key_0 .. key_3]``, the
  exported controller's feedforward width, recorded signals and its
  ``controller_key`` (16 bytes) as four 32-bit words, most significant first.
* ``LOAD`` (6) for trial ``k``: values at offset ``sample`` of the upload
  ``[r (T x m_y); f (T x NFF)]``, row-major. Reply: ``[offset + count]``.
* ``RUN`` (7) for trial ``k`` (``sample``: the controller's RUN serial): run
  the whole trial. Reply: ``[tripped_at, deadline misses, T]``; a resend of
  the same serial gets the same reply without a second trial.
* ``FETCH`` (8) for trial ``k``: the record from offset ``sample``, up to
  1024 values per reply: per sample ``[y (m_y), u (m_u), s (NS), lateness,
  slack]`` (seconds from the deadline to the wake-up; from the end of the
  sample's work to the next deadline).

``ERROR`` (0xFF) replies echo the request's session, trial, sample and
sequence number, carry an error code in ``status`` (:data:`ERRORS`), no values
and a UTF-8 message. The first 8 bytes (magic, version, type, status) sit at
these offsets in every version; a datagram of another version is answered by
:func:`version_error`, in the 24-byte layout of version 1.
"""

import hashlib
import hmac
import ipaddress
import math
import os
import socket
import stat
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pilc.errors import PilcTypeError, PilcValueError, PlantProtocolError

__all__ = [
    "MAGIC", "VERSION", "HEADER", "HELLO", "RESET", "STEP", "RELEASE", "TARGET", "LOAD", "RUN", "FETCH", "ERROR", "REPLY", "ERRORS", "TAG_SIZE",
    "FLAG_TAGGED", "MAX_TEXT", "Message", "HelloInfo", "encode", "decode", "error_name", "error_code", "type_name",
    "hello_values", "parse_hello", "version_error", "load_key", "is_loopback", "outside_loopback",
]

MAGIC = b"PILC"
VERSION = 2
HEADER = struct.Struct("<4sBBHIIIHHQ")
"""magic, version, type, status, session, trial, sample, count, flags, sequence: 32 bytes, little-endian."""
V1_HEADER = struct.Struct("<4sBBHIIIHH")
"""The 24-byte header of version 1 (used only to answer a datagram of another version)."""

HELLO, RESET, STEP, RELEASE = 1, 2, 3, 4
TARGET, LOAD, RUN, FETCH = 5, 6, 7, 8
"""The trial-level requests (module docstring)."""
REPLY = 0x80
"""Added to a request's type to make its reply's type."""
ERROR = 0xFF
FLAG_TAGGED = 1
"""Bit of ``flags``: the datagram ends with a 32-byte HMAC-SHA256 tag."""
TAG_SIZE = 32
MAX_TEXT = 512
"""Longest ERROR message, bytes (longer ones are cut)."""
MIN_KEY = 16
"""Shortest pre-shared key, bytes."""

ERRORS = {
    1: "BAD_MESSAGE",          # shorter than the header, count does not fit the length, trailing bytes, unknown flags
    2: "UNSUPPORTED_VERSION",  # the datagram is of another version (both named in the message)
    3: "UNKNOWN_TYPE",
    4: "WRONG_SIZE",           # a STEP with a number of inputs other than m_u
    5: "OUT_OF_ORDER",         # a STEP that does not follow the last one, or of a trial this session did not RESET
    6: "BEYOND_TRIAL",         # a sample past the trial's length, a trial index past the limit or without data
    7: "NOT_FINITE",           # an input that is NaN or infinite
    8: "BUSY",                 # another session (address, session id) holds the plant's lease
    9: "AUTH_FAILED",          # tag missing, wrong, or sent to a plant without a key
    10: "REPLAYED",            # sequence number not above the last one the plant accepted
    11: "INTERNAL",            # the plant failed while handling the request (the message says how)
}
"""ERROR reply status codes."""

_CODES = {name: code for code, name in ERRORS.items()}
_MAX_DATAGRAM = 65507
_MAX_COUNT = (_MAX_DATAGRAM - HEADER.size - TAG_SIZE - MAX_TEXT) // 8
_TYPE_NAMES = {HELLO: "HELLO", RESET: "RESET", STEP: "STEP", RELEASE: "RELEASE", TARGET: "TARGET", LOAD: "LOAD",
               RUN: "RUN", FETCH: "FETCH"}
_HELLO_FIELDS = ("version", "m_u", "m_y", "trial length", "dt", "trial limit", "lease", "sequence high",
                 "sequence low")


def error_name(code):
    """The name of an ERROR status code (``"UNKNOWN(n)"`` for one this version does not define)."""
    return ERRORS.get(code, f"UNKNOWN({code})")


def error_code(name):
    """The status code of the error ``name`` (``"BUSY"`` -> 8)."""
    return _CODES[name]


def type_name(kind):
    """``"HELLO"``, ``"RESET"``, ``"STEP"``, ``"RELEASE"``, their replies or ``"ERROR"``."""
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
    seq : int
        Sequence number (a reply: its request's).
    tagged : bool
        Whether the datagram carried a tag (verified when decoded with a key).
    """

    kind: int
    session: int
    trial: int
    sample: int
    values: np.ndarray
    status: int = 0
    version: int = VERSION
    text: str = ""
    seq: int = 0
    tagged: bool = False

    def answers(self, request):
        """Whether this reply belongs to ``request``: the same session, trial, sample and sequence number,
        and its reply type or ERROR."""
        return ((self.session, self.trial, self.sample, self.seq)
                == (request.session, request.trial, request.sample, request.seq)
                and self.kind in (request.kind | REPLY, ERROR))


def _tag(key, data):
    return hmac.new(key, data, hashlib.sha256).digest()


def encode(kind, session, trial, sample, values=(), status=0, text="", version=VERSION, *, seq=0, key=None):
    """One datagram (bytes) of the protocol.

    Parameters
    ----------
    kind : int
        ``HELLO``, ``RESET``, ``STEP``, ``RELEASE``, a reply type or ``ERROR`` (module docstring).
    session, trial, sample : int
        Unsigned 32-bit.
    values : sequence of float
    status : int
        Error code (ERROR replies only).
    text : str
        Error message (ERROR replies only; cut to :data:`MAX_TEXT` bytes).
    version : int
        Written into the header (another value only to test a plant's refusal).
    seq : int
        Unsigned 64-bit sequence number.
    key : bytes, optional
        The pre-shared key: the datagram then ends with its HMAC-SHA256 tag.
    """
    values = np.ascontiguousarray(values, dtype="<f8").reshape(-1)
    if values.size > _MAX_COUNT:
        raise PlantProtocolError(f"a message holds at most {_MAX_COUNT} values, got {values.size}")
    message = text.encode("utf-8")[:MAX_TEXT] if kind == ERROR else b""
    flags = FLAG_TAGGED if key is not None else 0
    header = HEADER.pack(MAGIC, version, kind, status, session & 0xFFFFFFFF, trial & 0xFFFFFFFF,
                         sample & 0xFFFFFFFF, values.size, flags, seq & 0xFFFFFFFFFFFFFFFF)
    data = header + values.tobytes() + message
    return data + _tag(key, data) if key is not None else data


def decode(data, key=None):
    """A :class:`Message` from a datagram.

    Parameters
    ----------
    data : bytes
    key : bytes, optional
        The pre-shared key: the datagram must then carry a valid tag. Without
        a key a tag is stripped, not checked (``Message.tagged`` says it was there).

    Raises
    ------
    PlantProtocolError
        The datagram is not a valid message of this version. Its ``code``
        attribute is the :data:`ERRORS` code to answer with (``None``: not a
        pilc message, drop it), ``version`` the datagram's version byte, and
        ``message`` the :class:`Message` of its header fields where they could
        be read (else ``None``), so the answer can echo them.
    """
    data = bytes(data)
    if len(data) < 8 or data[:4] != MAGIC:
        raise _bad("the datagram does not start with the magic PILC", None)
    version = data[4]
    if version != VERSION:
        raise _bad(f"the datagram is of protocol version {version}; this side speaks version {VERSION}",
                   "UNSUPPORTED_VERSION", version)
    if len(data) < HEADER.size:
        raise _bad(f"a datagram of {len(data)} bytes is shorter than the {HEADER.size}-byte header", "BAD_MESSAGE")
    _, _, kind, status, session, trial, sample, count, flags, seq = HEADER.unpack_from(data)
    partial = Message(kind, session, trial, sample, np.empty(0), status, version, "", seq, bool(flags & FLAG_TAGGED))
    if flags & ~FLAG_TAGGED:
        raise _bad(f"unknown flags 0x{flags:04x} (only bit 0, the tag, is defined)", "BAD_MESSAGE", version, partial)
    tagged = bool(flags & FLAG_TAGGED)
    end = len(data)
    if tagged:
        if end < HEADER.size + TAG_SIZE:
            raise _bad("the tag flag is set but the datagram is too short to end with a tag", "BAD_MESSAGE",
                       version, partial)
        end -= TAG_SIZE
        if key is not None and not hmac.compare_digest(data[end:], _tag(key, data[:end])):
            raise _bad("the tag does not match (forged, corrupted, or another key)", "AUTH_FAILED", version, partial)
    elif key is not None:
        raise _bad("the datagram carries no tag and this side has a key", "AUTH_FAILED", version, partial)
    body = HEADER.size + 8 * count
    if end < body:
        raise _bad(f"count says {count} values ({body} bytes before any tag) but the datagram has {end}",
                   "BAD_MESSAGE", version, partial)
    if end > body and kind != ERROR:
        raise _bad(f"{end - body} trailing byte(s) after the {count} values of a {type_name(kind)}",
                   "BAD_MESSAGE", version, partial)
    values = np.frombuffer(data, dtype="<f8", count=count, offset=HEADER.size).astype(float)
    text = data[body:end].decode("utf-8", errors="replace") if kind == ERROR else ""
    return Message(kind, session, trial, sample, values, status, version, text, seq, tagged)


def _bad(text, name, version=None, message=None):
    error = PlantProtocolError(text)
    error.code = None if name is None else _CODES[name]
    error.version = version
    error.message = message
    return error


def version_error(data, text=None):
    """The answer to a datagram of another version: a 24-byte version-1 layout ERROR.

    Its version byte is this side's (2), ``status`` 2 (``UNSUPPORTED_VERSION``);
    session, trial and sample are echoed from bytes 8-19 (the same offsets in
    both versions) and the message names both versions. A version-1
    controller reads it as an ordinary ERROR reply.
    """
    data = bytes(data)
    fields = (data[8:20] + bytes(12))[:12]
    session, trial, sample = struct.unpack("<III", fields)
    text = text or f"this plant speaks protocol version {VERSION}; the datagram is version {data[4]}"
    return V1_HEADER.pack(MAGIC, VERSION, ERROR, _CODES["UNSUPPORTED_VERSION"], session, trial, sample, 0,
                          0) + text.encode("utf-8")[:MAX_TEXT]


def hello_values(n_inputs, n_outputs, n_samples, dt, trial_limit, lease, next_seq):
    """The 9 values of a HELLO reply.

    ``[version, m_u, m_y, n_samples (0: any), dt (NaN: unknown), trial limit (trial
    indices 0 .. limit - 1; 0: none), lease (s), next sequence number // 2**32, next
    sequence number % 2**32]``; every value an exact float64.
    """
    next_seq = int(next_seq)
    return [VERSION, n_inputs, n_outputs, n_samples or 0, math.nan if dt is None else float(dt),
            trial_limit or 0, float(lease), next_seq >> 32, next_seq & 0xFFFFFFFF]


@dataclass(frozen=True)
class HelloInfo:
    """A checked HELLO reply (:func:`parse_hello`).

    Attributes
    ----------
    n_inputs, n_outputs : int
    n_samples : int or None
    dt : float or None
    trial_limit : int or None
    lease : float
        Seconds of silence after which the plant frees a session's hold.
    next_seq : int
        The lowest sequence number the plant accepts.
    """

    n_inputs: int
    n_outputs: int
    n_samples: object
    dt: object
    trial_limit: object
    lease: float
    next_seq: int


def parse_hello(values, source="the plant"):
    """A :class:`HelloInfo` from a HELLO reply's values, every one checked.

    Raises
    ------
    PlantProtocolError
        Fewer than 9 values, another version, a count that is not an integer
        in range (NaN included), a dt that is neither NaN nor positive, a lease
        that is not positive and finite.
    """
    values = np.asarray(values, dtype=float)
    if values.size != len(_HELLO_FIELDS):
        raise PlantProtocolError(f"{source} sent a HELLO reply with {values.size} values, not {len(_HELLO_FIELDS)}")

    def integer(index, low, high):
        value = values[index]
        if not (math.isfinite(value) and value == int(value) and low <= value <= high):
            raise PlantProtocolError(f"{source} sent an invalid HELLO reply: {_HELLO_FIELDS[index]} = {float(value):g} "
                                     f"(must be an integer {low}-{high})")
        return int(value)

    if values[0] != VERSION:
        raise PlantProtocolError(f"{source} speaks protocol version {values[0]:g}; pilc speaks {VERSION}")
    n_inputs, n_outputs = integer(1, 1, _MAX_COUNT), integer(2, 1, _MAX_COUNT)
    n_samples = integer(3, 0, 2**32 - 1) or None
    dt = values[4]
    if not (math.isnan(dt) or (math.isfinite(dt) and dt > 0)):
        raise PlantProtocolError(f"{source} sent an invalid HELLO reply: dt = {float(dt):g} "
                                 "(must be > 0, or NaN: unknown)")
    trial_limit = integer(5, 0, 2**32) or None
    lease = values[6]
    if not (math.isfinite(lease) and lease > 0):
        raise PlantProtocolError(f"{source} sent an invalid HELLO reply: lease = {float(lease):g} (must be > 0 s)")
    next_seq = (integer(7, 0, 2**32 - 1) << 32) | integer(8, 0, 2**32 - 1)
    return HelloInfo(n_inputs, n_outputs, n_samples, None if math.isnan(dt) else float(dt), trial_limit,
                     float(lease), next_seq)


def load_key(path):
    """The pre-shared key in the file ``path`` (``--key-file``).

    The key is the file's bytes with one trailing newline (``\\n`` or
    ``\\r\\n``) removed; it must be at least :data:`MIN_KEY` (16) bytes, and the
    file readable by its owner only (``chmod 600``). Make one with
    ``python -c "import secrets; print(secrets.token_hex(32))" > plant.key``.

    Parameters
    ----------
    path : str or pathlib.Path

    Raises
    ------
    PilcValueError
        The file is missing, not a regular file, readable by group or others,
        or holds a key shorter than 16 bytes.
    """
    if not isinstance(path, (str, Path)):
        raise PilcTypeError(f"key_file must be a file path, got {type(path).__name__}")
    path = Path(path)
    try:
        info = path.stat()
    except OSError as exc:
        raise PilcValueError(f"key file {str(path)!r} cannot be read: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise PilcValueError(f"key file {str(path)!r} is not a regular file")
    if info.st_mode & 0o077:
        raise PilcValueError(f"key file {str(path)!r} is readable or writable by others (mode "
                             f"{stat.S_IMODE(info.st_mode):o}); make it the owner's only: chmod 600 {path}")
    try:
        key = path.read_bytes()
    except OSError as exc:
        raise PilcValueError(f"key file {str(path)!r} cannot be read: {exc.strerror}") from None
    key = key[:-2] if key.endswith(b"\r\n") else key[:-1] if key.endswith(b"\n") else key
    if len(key) < MIN_KEY:
        raise PilcValueError(f"key file {str(path)!r} holds {len(key)} bytes; a key has at least {MIN_KEY} "
                             "(e.g. python -c \"import secrets; print(secrets.token_hex(32))\" > FILE)")
    return key


def as_key(key, name="key"):
    """``key`` checked: ``None`` or bytes of at least :data:`MIN_KEY` bytes."""
    if key is None:
        return None
    if not isinstance(key, (bytes, bytearray)):
        raise PilcTypeError(f"{name} must be bytes (see pilc.machine.protocol.load_key) or None, "
                            f"got {type(key).__name__}")
    if len(key) < MIN_KEY:
        raise PilcValueError(f"{name} must be at least {MIN_KEY} bytes, got {len(key)}")
    return bytes(key)


def _addresses(host):
    try:
        return {str(ipaddress.ip_address(host))}
    except ValueError:
        pass
    try:
        return {item[4][0] for item in socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)}
    except (OSError, UnicodeError):
        return set()


def is_loopback(host):
    """Whether ``host`` names loopback addresses (127.0.0.0/8) only (``False`` for a name that does not resolve)."""
    addresses = _addresses(host)
    return bool(addresses) and all(ipaddress.ip_address(address).is_loopback for address in addresses)


def outside_loopback(host):
    """Whether ``host`` names an address other than loopback (``False`` for a name that does not resolve)."""
    return any(not ipaddress.ip_address(address).is_loopback for address in _addresses(host))


def new_nonce(bits=32):
    """A random unsigned integer of ``bits`` bits (sessions, HELLO sequence numbers)."""
    return int.from_bytes(os.urandom(bits // 8), "little")
