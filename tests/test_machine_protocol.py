"""The hardened plant protocol (version 2): bounded requests, sessions, keys, replays, versions.

Every server listens on 127.0.0.1 on a port the system picks; every socket
has a timeout and every loop a bound. A real ``pilc serve-plant`` process
serves the denial-of-service and version tests; the others run
:class:`pilc.machine.PlantServer` in a thread.
"""

import hashlib
import hmac
import json
import math
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from pilc import machine
from pilc.errors import PilcValueError, PlantNotAnsweringError, PlantProtocolError
from pilc.machine import PlantServer, UDPPlantIO, protocol, run_trials
from pilc.machine.plant_io import PlantIO, PlantInfo

SEED = 2
KEY = b"0123456789abcdef0123456789abcdef"


@pytest.fixture(scope="module")
def case():
    return machine.load_case("chemical", SEED)


@pytest.fixture(scope="module")
def simulated(case):
    """Three trials of the case's law on the case's plant in this process (no network)."""
    return run_trials(case.plant(), case.law(), case.reference, 3, 0.0)


class Threaded:
    """A PlantServer answering in a thread until closed (bounded: at most ``seconds``)."""

    def __init__(self, plant_io, seconds=120, **options):
        self.server = PlantServer(plant_io, **options)
        self.thread = threading.Thread(target=self.server.serve, kwargs=dict(duration=seconds), daemon=True)

    def __enter__(self):
        self.thread.start()
        return self.server

    def __exit__(self, *exc_info):
        self.server.stop()
        self.thread.join(timeout=5)
        self.server.close()


def _raw(url):
    host, port = machine.parse_udp_url(url)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(2.0)
    sock.connect((host, port))
    return sock


def _ask(sock, datagram, key=None):
    sock.send(datagram)
    return protocol.decode(sock.recv(65536), key)


def _next_seq(sock, key=None):
    hello = _ask(sock, protocol.encode(protocol.HELLO, 1, 0, 0, seq=protocol.new_nonce(64), key=key), key)
    return protocol.parse_hello(hello.values).next_seq


@pytest.fixture(scope="module")
def robot_server():
    """A real ``pilc serve-plant robot`` process."""
    command = [sys.executable, "-m", "pilc.cli.main", "serve-plant", "robot", "--port", "0", "--seed", "0"]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        match = re.search(r"listening on (udp://[0-9.]+:\d+)", process.stderr.readline())
        assert match, "the server did not start"
        yield process, match[1]
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


# --------------------------------------------------------------------------
# Bounded requests; the server never dies of a datagram
# --------------------------------------------------------------------------
def test_a_huge_trial_reset_is_refused_within_a_second_and_the_server_serves_on(robot_server):
    process, url = robot_server
    with _raw(url) as sock:
        seq = _next_seq(sock)
        start = time.monotonic()
        answer = _ask(sock, protocol.encode(protocol.RESET, 5, 2**32 - 1, 1, seq=seq))
        assert time.monotonic() - start < 1.0
        assert (answer.kind, protocol.error_name(answer.status)) == (protocol.ERROR, "BEYOND_TRIAL")
        assert "0-999" in answer.text
        reset = _ask(sock, protocol.encode(protocol.RESET, 5, 0, 1, seq=seq + 1))
        assert reset.kind == protocol.RESET | protocol.REPLY and reset.values.size == 2
    with UDPPlantIO.from_url(url, timeout=0.5) as plant:
        assert plant.info().n_samples == 221 and plant.trial_limit == 1000
        assert plant.reset(999).output.shape == (2,)            # the last trial index served
        with pytest.raises(PlantProtocolError, match="BEYOND_TRIAL: trial index 1000 is past") as caught:
            plant.reset(1000)
        assert caught.value.name == "BEYOND_TRIAL"
    assert process.poll() is None


class _Exploding(PlantIO):
    """A plant whose exchange fails with an exception pilc does not define."""

    def info(self):
        return PlantInfo(1, 1, 10, 0.1)

    def reset(self, trial_index):
        return machine.Reply(np.zeros(1))

    def exchange(self, sample, u):
        raise ZeroDivisionError("the drive tripped")


def test_every_exception_in_handling_becomes_an_internal_error_reply():
    with Threaded(_Exploding()) as server, _raw(server.url) as sock:
        seq = _next_seq(sock)
        _ask(sock, protocol.encode(protocol.RESET, 3, 0, 1, seq=seq))
        answer = _ask(sock, protocol.encode(protocol.STEP, 3, 0, 0, [0.5], seq=seq + 1))
        assert protocol.error_name(answer.status) == "INTERNAL"
        assert "ZeroDivisionError: the drive tripped" in answer.text
        assert _ask(sock, protocol.encode(protocol.HELLO, 3, 0, 0)).kind == protocol.HELLO | protocol.REPLY
        assert server.counts["internal"] == 1


@pytest.mark.parametrize("mangle, name", [
    (lambda data: data + b"\0", "BAD_MESSAGE"),                       # trailing byte
    (lambda data: data[:-1], "BAD_MESSAGE"),                          # count does not fit
    (lambda data: data[:22] + b"\x02\x00" + data[24:], "BAD_MESSAGE"),  # an unknown flag
    (lambda data: data[:22] + b"\x01\x00" + data[24:] + bytes(32), "AUTH_FAILED"),  # a tag, and no key here
    (lambda data: data[:5] + b"\x09" + data[6:], "UNKNOWN_TYPE"),
])
def test_malformed_requests_are_refused_and_change_nothing(case, mangle, name):
    plant = case.plant()
    with Threaded(plant) as server, _raw(server.url) as sock:
        seq = _next_seq(sock)
        _ask(sock, protocol.encode(protocol.RESET, 3, 0, 1, seq=seq))
        answer = _ask(sock, mangle(protocol.encode(protocol.STEP, 3, 0, 0, [0.5], seq=seq + 1)))
        assert (answer.kind, protocol.error_name(answer.status)) == (protocol.ERROR, name)
        assert plant.position == (0, 0)


def test_a_datagram_of_the_old_version_is_refused_naming_both_versions(robot_server):
    _, url = robot_server
    v1_hello = struct.pack("<4sBBHIIIHH", b"PILC", 1, 1, 0, 77, 0, 0, 0, 0)   # version 1's 24-byte HELLO
    with _raw(url) as sock:
        sock.send(v1_hello)
        data = sock.recv(65536)
    magic, version, kind, status, session, trial, sample, count, _ = struct.unpack_from("<4sBBHIIIHH", data)
    assert (magic, kind, status, session, count) == (b"PILC", 0xFF, 2, 77, 0)   # version 1 reads it as an ERROR
    assert version == 2
    assert re.search(r"version 2.*version 1", data[24:].decode())


def _fake_plant(answer):
    """A UDP socket on 127.0.0.1 that answers each datagram with ``answer(datagram)`` (in a thread, bounded)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)

    def run():
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                data, sender = sock.recvfrom(65536)
            except (TimeoutError, OSError):
                if sock.fileno() < 0:
                    return
                continue
            reply = answer(data)
            if reply is not None:
                sock.sendto(reply, sender)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return sock, f"udp://127.0.0.1:{sock.getsockname()[1]}"


def _hello_reply(values):
    def answer(data):
        request = protocol.decode(data)
        return protocol.encode(protocol.HELLO | protocol.REPLY, request.session, 0, 0, values, seq=request.seq)
    return answer


@pytest.mark.parametrize("values, pattern", [
    ([2, math.nan, 1, 10, 0.1, 0, 5, 0, 0], r"m_u = nan \(must be an integer 1-8116\)"),
    ([2, 1, 1.5, 10, 0.1, 0, 5, 0, 0], r"m_y = 1.5"),
    ([2, 1, 1, -1, 0.1, 0, 5, 0, 0], r"trial length = -1"),
    ([2, 1, 1, 10, -0.1, 0, 5, 0, 0], r"dt = -0.1"),
    ([2, 1, 1, 10, 0.1, 0, math.inf, 0, 0], r"lease = inf"),
    ([2, 1, 1, 10, 0.1, 0, 5, 2**32, 0], r"sequence high"),
    ([2, 1, 1, 10, 0.1], r"HELLO reply with 5 values, not 9"),
    ([1, 1, 1, 10, 0.1, 0, 5, 0, 0], r"speaks protocol version 1; pilc speaks 2"),
])
def test_invalid_hello_values_are_refused_before_any_reset(values, pattern):
    sock, url = _fake_plant(_hello_reply(values))
    try:
        with UDPPlantIO.from_url(url, timeout=0.5) as plant, pytest.raises(PlantProtocolError, match=pattern):
            plant.info()
    finally:
        sock.close()


def test_a_version_1_plant_is_refused_naming_both_versions():
    def old_plant(data):     # what a version-1 plant answers to any other version
        return struct.pack("<4sBBHIIIHH", b"PILC", 1, 0xFF, 2, *struct.unpack_from("<III", data, 8), 0, 0) + \
            b"this plant speaks version 1, not 2"

    sock, url = _fake_plant(old_plant)
    try:
        with UDPPlantIO.from_url(url, timeout=0.5) as plant:
            with pytest.raises(PlantProtocolError, match=r"answered in protocol version 1 .*pilc speaks version 2"):
                plant.info()
    finally:
        sock.close()


def test_replies_with_another_status_or_trailing_bytes_are_not_taken():
    def nonzero_status(data):
        request = protocol.decode(data)
        return protocol.encode(protocol.HELLO | protocol.REPLY, request.session, 0, 0, [2, 1, 1, 10, 0.1, 0, 5, 0, 0],
                               status=3, seq=request.seq)

    sock, url = _fake_plant(nonzero_status)
    try:
        with UDPPlantIO.from_url(url, timeout=0.5) as plant, pytest.raises(PlantProtocolError, match="status 3"):
            plant.info()
    finally:
        sock.close()
    sock, url = _fake_plant(lambda data: _hello_reply([2, 1, 1, 10, 0.1, 0, 5, 0, 0])(data) + b"x")
    try:
        with UDPPlantIO.from_url(url, timeout=0.05, resends=1) as plant, pytest.raises(PlantNotAnsweringError):
            plant.info()
        assert plant.rejected == 2
    finally:
        sock.close()


# --------------------------------------------------------------------------
# Sessions and the lease
# --------------------------------------------------------------------------
def test_a_foreign_reset_during_a_campaign_is_refused_and_the_campaign_is_unchanged(robot_server):
    _, url = robot_server
    case = machine.load_case("robot", 0)
    expected = run_trials(case.plant(), case.law(), case.reference, 3, 0.0)
    refusals = []

    def intruder(record, result):
        with UDPPlantIO.from_url(url, timeout=0.5, busy_wait=0) as stranger:
            busy = r"refused RESET .*BUSY: the plant is held by session"
            with pytest.raises(PlantProtocolError, match=busy) as caught:
                stranger.reset(0)
            refusals.append(caught.value.name)
            stranger._trial = record.index             # a forged STEP for the running trial: u = 1000
            with pytest.raises(PlantProtocolError, match="BUSY"):
                stranger.exchange(0, [1000.0, 1000.0])

    with UDPPlantIO.from_url(url, timeout=0.5) as plant:
        result = run_trials(plant, case.law(), case.reference, 3, 0.0, progress=intruder)
    assert refusals == ["BUSY"] * 3
    np.testing.assert_array_equal(result.E, expected.E)
    assert result.learned.all() and not result.faults


def test_the_lease_lapses_and_release_frees_the_plant_at_once(case):
    clock = [0.0]     # the server's clock, moved by hand: the lease's logic without racing the machine's load
    with Threaded(case.plant(), lease=0.3) as server:
        server._clock = lambda: clock[0]
        first = UDPPlantIO.from_url(server.url, timeout=0.5, busy_wait=0)
        first.reset(0)
        second = UDPPlantIO.from_url(server.url, timeout=0.5, busy_wait=0)
        clock[0] += 0.29                                 # still within the lease
        with pytest.raises(PlantProtocolError, match="BUSY"):
            second.reset(0)
        clock[0] += 0.02                                 # the first controller "crashed": its hold lapses
        second.reset(0)
        with pytest.raises(PlantProtocolError, match="BUSY"):
            first.exchange(0, [0.0])                     # the lapsed holder is now the stranger
        busy = server.counts["busy"]
        waiting = UDPPlantIO.from_url(server.url, timeout=0.5)   # default: waits up to the lease + 1 s
        lapse = threading.Timer(0.1, lambda: clock.__setitem__(0, clock[0] + 0.31))
        lapse.start()
        waiting.reset(0)                                 # refused (BUSY) until the timer lets the lease lapse
        lapse.join()
        assert server.counts["busy"] > busy
        waiting.close()                                  # RELEASE: the next controller need not wait
        first.reset(1)                                   # busy_wait=0: a BUSY would raise
        for plant in (first, second):
            plant.close()


# --------------------------------------------------------------------------
# Keys, forgeries, replays, addresses
# --------------------------------------------------------------------------
def test_a_keyed_campaign_equals_the_simulation_and_a_wrong_or_missing_key_is_refused(case, simulated):
    with Threaded(case.plant(), key=KEY) as server:
        with UDPPlantIO.from_url(server.url, key=KEY) as plant:
            result = run_trials(plant, case.law(), case.reference, 3, 0.0)
        np.testing.assert_array_equal(result.E, simulated.E)
        with UDPPlantIO.from_url(server.url, timeout=0.5) as plant:
            with pytest.raises(PlantProtocolError, match="AUTH_FAILED: the datagram carries no tag"):
                plant.info()
        with UDPPlantIO.from_url(server.url, timeout=0.05, resends=1, key=b"another key of 32 bytes........") as plant:
            with pytest.raises(PlantNotAnsweringError, match="missing or wrong tag"):
                plant.info()


def test_forged_and_replayed_requests_are_refused_with_a_key(case):
    plant = case.plant()
    with Threaded(plant, key=KEY) as server, _raw(server.url) as sock:
        seq = _next_seq(sock, KEY)
        reset = protocol.encode(protocol.RESET, 3, 0, 1, seq=seq, key=KEY)
        step = protocol.encode(protocol.STEP, 3, 0, 0, [0.5], seq=seq + 1, key=KEY)
        assert _ask(sock, reset, KEY).kind == protocol.RESET | protocol.REPLY
        assert _ask(sock, step, KEY).kind == protocol.STEP | protocol.REPLY
        forged = bytearray(protocol.encode(protocol.STEP, 3, 0, 1, [1000.0], seq=seq + 2, key=KEY))
        forged[32:40] = np.float64(999.0).tobytes()            # altered input, old tag
        answer = _ask(sock, bytes(forged), KEY)
        assert protocol.error_name(answer.status) == "AUTH_FAILED" and plant.position == (0, 1)
        unkeyed = protocol.encode(protocol.STEP, 3, 0, 1, [1000.0], seq=seq + 2)
        assert protocol.error_name(_ask(sock, unkeyed, KEY).status) == "AUTH_FAILED"
        for replay in (reset, step):                            # captured, sent again
            answer = _ask(sock, replay, KEY)
            assert protocol.error_name(answer.status) == "REPLAYED" and plant.position == (0, 1)
        release = protocol.encode(protocol.RELEASE, 3, 0, 0, seq=seq + 2, key=KEY)
        assert _ask(sock, release, KEY).kind == protocol.RELEASE | protocol.REPLY
        answer = _ask(sock, reset, KEY)                         # the plant is free: a replayed RESET still fails
        assert protocol.error_name(answer.status) == "REPLAYED" and plant.position == (0, 1)
        assert server.counts["auth_failed"] == 2 and server.counts["replayed"] == 3


class _Forger:
    """A UDP relay on 127.0.0.1 between pilc and the plant that rewrites the values of the first reply to each of
    the first ``n`` STEP samples."""

    def __init__(self, target, n):
        self.target = machine.parse_udp_url(target)
        self.left = n
        self.forged = set()
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(self.target)
        self.url = f"udp://127.0.0.1:{self.front.getsockname()[1]}"
        self.stop = False
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        deadline = time.monotonic() + 120
        client = None
        while not self.stop and time.monotonic() < deadline:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            try:
                if self.front in ready:
                    data, client = self.front.recvfrom(65536)
                    self.back.send(data)
                if self.back not in ready or client is None:
                    continue
                data = self.back.recv(65536)
            except OSError:
                continue
            sample = struct.unpack_from("<II", data, 12)
            if data[5] == protocol.STEP | protocol.REPLY and self.left > 0 and sample not in self.forged:
                self.left -= 1
                self.forged.add(sample)       # once per sample: the resend's reply passes (one resend each)
                data = data[:32] + np.full(data[20], 5.0).tobytes() + data[32 + 8 * data[20]:]
            self.front.sendto(data, client)

    def close(self):
        self.stop = True
        self.thread.join(timeout=5)
        self.front.close()
        self.back.close()


def test_forged_measurements_are_dropped_with_a_key_and_learned_without(case, simulated):
    with Threaded(case.plant(), key=KEY) as server:
        forger = _Forger(server.url, 20)
        try:
            with UDPPlantIO.from_url(forger.url, key=KEY, timeout=0.1, resends=5) as plant:
                result = run_trials(plant, case.law(), case.reference, 3, 0.0)
                rejected = plant.rejected
        finally:
            forger.close()
    np.testing.assert_array_equal(result.E, simulated.E)
    assert rejected == 20 and result.total_resends >= 20    # each forgery costs a resend (load may add more)
    with Threaded(case.plant()) as server:                    # without a key the same forgery is learned from
        forger = _Forger(server.url, 20)
        try:
            with UDPPlantIO.from_url(forger.url) as plant:
                result = run_trials(plant, case.law(), case.reference, 3, 0.0)
        finally:
            forger.close()
    assert not np.array_equal(result.E, simulated.E)


def test_without_a_key_only_loopback_is_allowed(case):
    with pytest.raises(PilcValueError, match="serving on 0.0.0.0 without a key is refused"):
        PlantServer(case.plant(), host="0.0.0.0")
    with pytest.raises(PilcValueError, match="a plant at 192.0.2.7 without a key is refused"):
        UDPPlantIO("192.0.2.7", 5701)
    assert protocol.is_loopback("127.0.0.1") and protocol.is_loopback("localhost")
    assert protocol.outside_loopback("192.0.2.7") and not protocol.outside_loopback("127.0.0.2")


def test_load_key_reads_a_private_file_and_refuses_bad_ones(tmp_path):
    good = tmp_path / "plant.key"
    good.write_bytes(KEY + b"\n")
    good.chmod(0o600)
    assert protocol.load_key(good) == KEY
    open_file = tmp_path / "open.key"
    open_file.write_bytes(KEY)
    open_file.chmod(0o644)
    short = tmp_path / "short.key"
    short.write_bytes(b"abc\n")
    short.chmod(0o600)
    for path, pattern in [(tmp_path / "missing.key", "cannot be read"), (tmp_path, "not a regular file"),
                          (open_file, r"readable or writable by others \(mode 644\).*chmod 600"),
                          (short, "holds 3 bytes; a key has at least 16")]:
        with pytest.raises(PilcValueError, match=pattern):
            protocol.load_key(path)
    with pytest.raises(PilcValueError, match="key must be at least 16 bytes"):
        PlantServer(machine.load_case("chemical").plant(), key=b"short")


def test_the_tag_is_hmac_sha256_of_every_byte_before_it():
    data = protocol.encode(protocol.STEP, 1, 2, 3, [4.0], seq=5, key=KEY)
    assert len(data) == 32 + 8 + 32 and data[22] & 1
    assert data[-32:] == hmac.new(KEY, data[:-32], hashlib.sha256).digest()
    assert protocol.decode(data, KEY).tagged
    with pytest.raises(PlantProtocolError, match="tag does not match") as caught:
        protocol.decode(data[:-1] + bytes([data[-1] ^ 1]), KEY)
    assert caught.value.code == protocol.error_code("AUTH_FAILED")


def _key_file(folder, mode=0o600):
    path = folder / "plant.key"
    path.write_bytes(KEY + b"\n")
    path.chmod(mode)
    return path


def test_key_file_on_both_sides_of_the_cli(tmp_path, simulated, capsys):
    from pilc.cli.main import main

    key_file = _key_file(tmp_path)
    command = [sys.executable, "-m", "pilc.cli.main", "serve-plant", "chemical", "--port", "0", "--seed", str(SEED),
               "--key-file", str(key_file)]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        line = process.stderr.readline()
        assert "HMAC-SHA256 key" in line, line
        url = re.search(r"listening on (udp://[0-9.]+:\d+)", line)[1]
        run = ["machine", "run", "chemical", "--plant", url, "--trials", "3", "--dt", "0", "--seed", str(SEED),
               "--json", "--timeout-ms", "500"]
        assert main(run + ["--key-file", str(key_file)]) == 0
        assert json.loads(capsys.readouterr().out)["E"] == simulated.E.tolist()
        assert main(run + ["--resends", "0"]) == 2                   # no key: the plant refuses, one line
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "AUTH_FAILED" in err[0], err
    finally:
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=10)
    (tmp_path / "open").mkdir()
    shared = _key_file(tmp_path / "open", 0o644)
    for argv in (["serve-plant", "chemical", "--port", "0", "--key-file", str(shared)],
                 ["machine", "run", "chemical", "--plant", "udp://127.0.0.1:9", "--trials", "1",
                  "--key-file", str(shared)]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "chmod 600" in err[0], err
    assert main(["serve-plant", "chemical", "--port", "0", "--host", "0.0.0.0"]) == 2
    assert "without a key is refused" in capsys.readouterr().err
