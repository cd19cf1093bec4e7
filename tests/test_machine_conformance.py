"""Conformance: a plant server written from docs/machine.md alone, driven by ``pilc machine run``.

:class:`SpecPlant` implements the protocol's rules (version 2) with
``struct`` and ``hmac`` only: no pilc protocol, server or UDP code. The
plant behind it is the case's simulated plant (its ``reset`` / ``exchange``),
so a campaign against it must give the in-process campaign's E bit for bit,
with a key and without.
"""

import hashlib
import hmac
import json
import math
import socket
import struct
import threading
import time

import numpy as np
import pytest

from pilc import machine
from pilc.cli.main import main
from pilc.errors import PlantProtocolError

SEED = 2
KEY = b"conformance-key-0123456789abcdef"
HEADER = struct.Struct("<4sBBHIIIHHQ")       # the header table of docs/machine.md
HELLO, RESET, STEP, RELEASE, ERROR = 1, 2, 3, 4, 0xFF
CODES = {"BAD_MESSAGE": 1, "UNSUPPORTED_VERSION": 2, "UNKNOWN_TYPE": 3, "WRONG_SIZE": 4, "OUT_OF_ORDER": 5,
         "BEYOND_TRIAL": 6, "NOT_FINITE": 7, "BUSY": 8, "AUTH_FAILED": 9, "REPLAYED": 10, "INTERNAL": 11}


class SpecPlant:
    """The plant's side by the rules of docs/machine.md, serving ``plant`` on 127.0.0.1."""

    def __init__(self, plant, key=None, lease=5.0, limit=1000):
        self.plant, self.key, self.lease, self.limit = plant, key, lease, limit
        self.info = plant.info()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.url = f"udp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.next = time.time_ns()                        # rule 3: the wall clock in ns at start-up
        self.holder, self.seen, self.reset_key, self.reset_values, self.last = None, 0.0, None, None, None
        self.running = True
        self.thread = threading.Thread(target=self.serve, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc_info):
        self.running = False
        self.thread.join(timeout=5)
        self.sock.close()

    def serve(self):
        deadline = time.monotonic() + 120
        while self.running and time.monotonic() < deadline:
            try:
                data, sender = self.sock.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            reply = self.answer(data, sender)
            if reply is not None:
                self.sock.sendto(reply, sender)

    def pack(self, kind, fields, values=(), status=0, text=b""):
        session, trial, sample, seq = fields
        body = struct.pack(f"<{len(values)}d", *values) + text
        header = HEADER.pack(b"PILC", 2, kind, status, session, trial, sample, len(values),
                             1 if self.key else 0, seq)
        data = header + body
        return data + hmac.new(self.key, data, hashlib.sha256).digest() if self.key else data

    def error(self, fields, name, text):
        return self.pack(ERROR, fields, status=CODES[name], text=text.encode()[:512])

    def answer(self, data, sender):
        if len(data) < 8 or data[:4] != b"PILC":
            return None                                      # rule 8: no magic, dropped
        if data[4] != 2:                                     # rule 8: the 24-byte version-1 layout
            echoed = struct.unpack("<III", (data[8:20] + bytes(12))[:12])
            return struct.pack("<4sBBHIIIHH", b"PILC", 2, ERROR, 2, *echoed, 0, 0) + b"this plant speaks version 2"
        if len(data) < HEADER.size:
            return self.error((0, 0, 0, 0), "BAD_MESSAGE", "short")
        _, _, kind, _, session, trial, sample, count, flags, seq = HEADER.unpack_from(data)
        fields = (session, trial, sample, seq)
        end = len(data)
        if flags & 1:
            end -= 32
            if not self.key or end < HEADER.size or not hmac.compare_digest(
                    data[end:], hmac.new(self.key, data[:end], hashlib.sha256).digest()):
                return self.error(fields, "AUTH_FAILED", "bad tag")
        elif self.key:
            return self.error(fields, "AUTH_FAILED", "no tag")
        if flags & ~1 or end != HEADER.size + 8 * count:
            return self.error(fields, "BAD_MESSAGE", "length or flags")
        values = struct.unpack_from(f"<{count}d", data, HEADER.size)
        if kind == HELLO:
            info = self.info
            return self.pack(HELLO | 0x80, fields, [2, info.n_inputs, info.n_outputs, info.n_samples or 0,
                                                    math.nan if info.dt is None else info.dt, self.limit,
                                                    self.lease, self.next >> 32, self.next & 0xFFFFFFFF])
        if kind not in (RESET, STEP, RELEASE):
            return self.error(fields, "UNKNOWN_TYPE", "type")
        if seq < self.next:
            return self.error(fields, "REPLAYED", "below next")
        peer, now = (sender, session), time.monotonic()
        if self.holder is not None and now - self.seen < self.lease and peer != self.holder:
            return self.error(fields, "BUSY", "held")
        if kind == RESET:
            reply = self.reset(fields, peer)
        elif kind == STEP:
            reply = self.step(fields, peer, values)
        else:
            if self.holder == peer:
                self.holder = self.reset_key = self.last = None
                self.next = seq + 1
            return self.pack(RELEASE | 0x80, fields)
        if self.holder == peer:
            self.next, self.seen = max(self.next, seq + 1), now
        return reply

    def reset(self, fields, peer):
        session, trial, serial, _ = fields
        if (peer, trial, serial) == self.reset_key:
            return self.pack(RESET | 0x80, fields, self.reset_values)    # rule 5: the same RESET again
        if trial >= self.limit:
            return self.error(fields, "BEYOND_TRIAL", "limit")
        self.reset_values = [float(v) for v in self.plant.reset(trial).output]
        self.holder, self.reset_key, self.last = peer, (peer, trial, serial), None
        return self.pack(RESET | 0x80, fields, self.reset_values)

    def step(self, fields, peer, values):
        session, trial, p, _ = fields
        if self.reset_key is None or self.reset_key[:2] != (peer, trial):
            return self.error(fields, "OUT_OF_ORDER", "not reset")
        if self.last is not None and p == self.last[0]:
            return self.pack(STEP | 0x80, fields, self.last[1])           # rule 6: never advance twice
        if p != (0 if self.last is None else self.last[0] + 1):
            return self.error(fields, "OUT_OF_ORDER", "order")
        if self.info.n_samples is not None and p >= self.info.n_samples:
            return self.error(fields, "BEYOND_TRIAL", "past N")
        if len(values) != self.info.n_inputs:
            return self.error(fields, "WRONG_SIZE", "inputs")
        if not all(math.isfinite(v) for v in values):
            return self.error(fields, "NOT_FINITE", "input")
        output = [float(v) for v in self.plant.exchange(p, np.array(values)).output]
        self.last = (p, output)
        return self.pack(STEP | 0x80, fields, output)


@pytest.fixture(scope="module")
def case():
    return machine.load_case("chemical", SEED)


@pytest.fixture(scope="module")
def simulated(case):
    return machine.run_trials(case.plant(), case.law(), case.reference, 3, 0.0)


@pytest.mark.parametrize("keyed", [False, True])
def test_pilc_machine_run_against_a_server_written_from_the_spec(case, simulated, keyed, tmp_path, capsys):
    key_options = []
    if keyed:
        key_file = tmp_path / "plant.key"
        key_file.write_bytes(KEY + b"\n")
        key_file.chmod(0o600)
        key_options = ["--key-file", str(key_file)]
    with SpecPlant(case.plant(), key=KEY if keyed else None) as plant:
        status = main(["machine", "run", "chemical", "--plant", plant.url, "--trials", "3", "--dt", "0",
                       "--seed", str(SEED), "--json", "--timeout-ms", "500", *key_options])
        assert status == 0, capsys.readouterr().err
        payload = json.loads(capsys.readouterr().out)
        assert payload["E"] == simulated.E.tolist()                  # bit for bit
        assert payload["resends"] == 0 and payload["faults"] == [] and payload["completed"] == 3
        assert plant.holder is None                                   # pilc released the plant at the end


def test_pilc_refuses_what_the_spec_server_refuses(case):
    """The spec server's refusals reach pilc as the named errors: BEYOND_TRIAL past the limit, BUSY held."""
    with SpecPlant(case.plant(), limit=2) as plant:
        with machine.UDPPlantIO.from_url(plant.url, timeout=0.5, busy_wait=0) as first:
            assert first.trial_limit == 2
            first.reset(1)
            with pytest.raises(PlantProtocolError, match="BEYOND_TRIAL") as caught:
                first.reset(2)
            assert caught.value.code == CODES["BEYOND_TRIAL"]
            with machine.UDPPlantIO.from_url(plant.url, timeout=0.5, busy_wait=0) as second:
                with pytest.raises(PlantProtocolError, match="BUSY"):
                    second.reset(0)
