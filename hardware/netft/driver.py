"""``NetFTSensor``: the ATI Net F/T over RDT (UDP), in pure Python.

A receive thread keeps the newest record; ``wrench()`` never waits on the network, it judges
the newest record: older than ``timeout_s`` is ``DeviceFault("no answer")``, a non-zero status
word is ``DeviceFault("reported an error")``. Sequence numbers are checked on every record, so
lost, out-of-order and duplicated packets are counted (``stats()``); datagrams that are not a
36-byte record are rejected and counted as malformed.

Counts per force and per torque come from the profile or from the sensor's netftapi2.xml. The
RDT output rate is a setting of the sensor, not of the RDT request: with a calibration URL the
driver sets it through the sensor's web configuration (``comm.cgi?comrdtrate=<Hz>``, the field
"RDT Output Rate" of the Communications page) and checks it took; without one, set it on that
page by hand and put the same figure in the profile.
"""

from __future__ import annotations

import socket
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hardware.interfaces import (
    ConnectionFailed,
    DeviceFault,
    DeviceNotConnected,
    ForceTorqueSensor,
    Wrench,
)
from hardware.netguard import refuse_unless_loopback
from hardware.netft.protocol import (
    CMD_START_REALTIME,
    CMD_STOP,
    RDT_PORT,
    Calibration,
    MalformedPacket,
    Record,
    pack_request,
    parse_netftapi2,
    seq_delta,
    unpack_record,
)

TARE_WINDOW_S = 0.05  # tare averages about this much of the stream
MISSING_WINDOW = 4096  # sequence numbers remembered as missing, to recognise late arrivals


@dataclass(frozen=True)
class NetFTStats:
    """Counters since ``connect()``; ``rate_hz`` is measured over the newest records."""

    received: int
    lost: int
    out_of_order: int
    duplicates: int
    malformed: int
    error_status: int  # records that carried a non-zero status word
    restarts: int  # start requests re-sent after a silence
    rate_hz: float
    newest_age_s: float | None
    last_status: int


@dataclass(frozen=True)
class _Sample:
    stamp_s: float  # time.monotonic() at reception: ages and timeouts
    clock_s: float  # the same instant on the HAL's clock: what readings are stamped with
    status: int
    counts: np.ndarray  # 6 int counts


def fetch_calibration(url: str, timeout_s: float) -> Calibration:
    """GET and parse netftapi2.xml; ``ConnectionFailed`` with the reason on any failure."""
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as resp:
            body = resp.read(1_000_000)
    except urllib.error.HTTPError as exc:
        raise ConnectionFailed(f"calibration {url}: HTTP {exc.code} {exc.reason}") from None
    except urllib.error.URLError as exc:
        raise ConnectionFailed(f"calibration {url}: {exc.reason}") from None
    except (OSError, ValueError) as exc:  # timeouts, resets, a malformed URL
        raise ConnectionFailed(f"calibration {url}: {exc or type(exc).__name__}") from None
    try:
        return parse_netftapi2(body)
    except ValueError as exc:
        raise ConnectionFailed(f"calibration {url}: {exc}") from None


class NetFTSensor(ForceTorqueSensor):
    """An ATI Net F/T at ``address:port``; forces in N, torques in N·m, in ``frame``."""

    def __init__(self, address: str, port: int = RDT_PORT, *,
                 counts_per_force: float | None = None, counts_per_torque: float | None = None,
                 calibration_url: str | None = None, rate_hz: float | None = None,
                 timeout_s: float = 0.5, frame: str = "ft_sensor",
                 name: str = "ft_sensor", history: int = 512,
                 clock: Callable[[], float] | None = None) -> None:
        if calibration_url is None and (counts_per_force is None or counts_per_torque is None):
            raise ValueError("give counts_per_force and counts_per_torque, or calibration_url")
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        self.address, self.port = address, int(port)
        self.calibration_url = calibration_url
        self.rate_hz = rate_hz
        self.timeout_s = float(timeout_s)
        self.frame, self.name = frame, name
        self._clock = clock  # None: readings are stamped with time.monotonic()
        self._given = (counts_per_force, counts_per_torque)
        self.calibration: Calibration | None = None
        self._scale = np.ones(6)
        self._bias = np.zeros(6)
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._history: deque[_Sample] = deque(maxlen=history)
        self._connected = False
        self._reset_counters()

    # ------------------------------------------------------------ lifecycle

    def _reset_counters(self) -> None:
        self._newest: _Sample | None = None
        self._last_seq: int | None = None
        self._missing: set[int] = set()
        self._received = self._lost = self._out_of_order = self._duplicates = 0
        self._malformed = self._error_status = self._restarts = 0
        self._last_malformed = ""
        self._thread_error: str | None = None
        self._last_start_s = 0.0
        self._history.clear()

    @property
    def peer(self) -> str:
        return f"{self.address}:{self.port}"

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        if self._connected:
            return
        refuse_unless_loopback(self.address, self.name)
        if self.calibration_url is not None:
            refuse_unless_loopback(urllib.parse.urlsplit(self.calibration_url).hostname or "", self.name)
        self._reset_counters()
        self.calibration = self._calibrate()
        self._scale = np.array([1.0 / self.calibration.counts_per_force] * 3
                               + [1.0 / self.calibration.counts_per_torque] * 3)
        self._bias = np.zeros(6)
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:
            raise ConnectionFailed(f"{self.name}: cannot open a UDP socket: {exc}") from None
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.settimeout(min(0.05, self.timeout_s / 4))
            sock.connect((self.address, self.port))  # the kernel drops other senders
            first = self._first_record(sock)
        except ConnectionFailed:
            sock.close()
            raise
        except OSError as exc:  # unreachable network, bad address
            sock.close()
            raise ConnectionFailed(f"{self.name}: cannot reach {self.peer}: "
                                   f"{exc.strerror or exc}") from None
        self._sock = sock
        self._stop.clear()
        self._ingest(first, time.monotonic())
        self._thread = threading.Thread(target=self._receive_loop, name=f"netft-{self.peer}",
                                        daemon=True)
        self._thread.start()
        self._connected = True

    def _calibrate(self) -> Calibration:
        cpf, cpt = self._given
        if self.calibration_url is None:
            return Calibration(float(cpf), float(cpt), self.rate_hz)
        http_timeout = max(self.timeout_s, 1.0)
        try:
            cal = fetch_calibration(self.calibration_url, http_timeout)
            if self.rate_hz is not None and cal.rdt_rate_hz != self.rate_hz:
                self._set_rdt_rate(self.rate_hz, http_timeout)
                cal = fetch_calibration(self.calibration_url, http_timeout)
                if cal.rdt_rate_hz != self.rate_hz:
                    raise ConnectionFailed(
                        f"RDT output rate is {cal.rdt_rate_hz} Hz, the profile asks for "
                        f"{self.rate_hz:g} Hz; set it on the sensor's Communications page")
        except ConnectionFailed as exc:
            raise ConnectionFailed(f"{self.name}: {exc}") from None
        if cpf is not None and cpt is not None:  # the profile overrides the sensor
            cal = Calibration(float(cpf), float(cpt), cal.rdt_rate_hz, cal.force_units,
                              cal.torque_units)
        return cal

    def _set_rdt_rate(self, rate_hz: float, timeout_s: float) -> None:
        url = urllib.parse.urljoin(self.calibration_url or "",
                                   f"comm.cgi?comrdtrate={round(rate_hz)}")
        try:
            with urllib.request.urlopen(url, timeout=timeout_s) as resp:
                resp.read(100_000)
        except (OSError, ValueError) as exc:  # URLError and HTTPError are OSErrors
            raise ConnectionFailed(f"setting the RDT rate via {url}: {exc}") from None

    def _send(self, sock: socket.socket, command: int, count: int = 0) -> None:
        sock.send(pack_request(command, count))
        if command == CMD_START_REALTIME:
            self._last_start_s = time.monotonic()

    def _first_record(self, sock: socket.socket) -> Record:
        """Ask for the stream and wait (at most ``timeout_s``) for one valid record."""
        self._send(sock, CMD_START_REALTIME, 0)
        deadline = time.monotonic() + self.timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ConnectionFailed(f"{self.name}: no answer from {self.peer} within "
                                       f"{self.timeout_s:g} s")
            sock.settimeout(min(remaining, 0.05))
            try:
                data = sock.recv(2048)
            except TimeoutError:
                continue
            except ConnectionRefusedError:
                raise ConnectionFailed(f"{self.name}: no answer from {self.peer}: port "
                                       "unreachable (nothing listens there)") from None
            try:
                return unpack_record(data)
            except MalformedPacket as exc:
                self._malformed += 1
                self._last_malformed = str(exc)
            finally:
                sock.settimeout(min(0.05, self.timeout_s / 4))

    def disconnect(self) -> None:
        """Stop the stream and the receive thread; safe to call twice."""
        self._connected = False
        self._stop.set()
        sock, thread = self._sock, self._thread
        if sock is not None:
            try:
                self._send(sock, CMD_STOP, 0)
            except OSError:
                pass  # the sensor may be gone; we are releasing it anyway
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=1.0)
        if sock is not None:
            sock.close()
        self._sock, self._thread = None, None

    # ------------------------------------------------------------ receiving

    def _receive_loop(self) -> None:
        sock = self._sock
        assert sock is not None
        while not self._stop.is_set():
            try:
                data = sock.recv(2048)
            except TimeoutError:
                self._maybe_restart(sock)
                continue
            except ConnectionRefusedError:  # ICMP port unreachable: the sensor went away
                self._maybe_restart(sock)
                continue
            except OSError as exc:
                if not self._stop.is_set():
                    with self._cond:
                        self._thread_error = str(exc)
                return
            now = time.monotonic()
            try:
                record = unpack_record(data)
            except MalformedPacket as exc:
                with self._cond:
                    self._malformed += 1
                    self._last_malformed = str(exc)
                continue
            self._ingest(record, now)
            self._maybe_restart(sock)

    def _maybe_restart(self, sock: socket.socket) -> None:
        """After a silence of twice ``timeout_s``, ask again (a rebooted sensor forgets its
        client). ``wrench()`` reports the fault from ``timeout_s`` on, so a behaviour polling
        at any sane rate sees it before the stream can resume."""
        now = time.monotonic()
        newest = self._newest
        silent_since = newest.stamp_s if newest is not None else self._last_start_s
        wait = 2 * self.timeout_s
        if now - silent_since > wait and now - self._last_start_s > wait:
            try:
                self._send(sock, CMD_START_REALTIME, 0)
            except OSError:
                return
            with self._cond:
                self._restarts += 1
                self._last_seq = None  # a new stream starts its sequence again
                self._missing.clear()

    def _ingest(self, record: Record, stamp_s: float) -> None:
        with self._cond:
            if record.status:
                self._error_status += 1
            seq = record.rdt_sequence
            if self._last_seq is not None:
                d = seq_delta(seq, self._last_seq)
                if d <= 0:  # older than the newest: late, or seen twice
                    if seq in self._missing:
                        self._missing.discard(seq)
                        self._lost -= 1
                        self._out_of_order += 1
                    else:
                        self._duplicates += 1
                    return
                if d > 1:
                    self._lost += d - 1
                    for k in range(max(1, d - MISSING_WINDOW), d):
                        self._missing.add((self._last_seq + k) % 2**32)
                    if len(self._missing) > MISSING_WINDOW:
                        self._missing = {s for s in self._missing
                                         if 0 < seq_delta(seq, s) <= MISSING_WINDOW}
            self._last_seq = seq
            clock_s = self._clock() if self._clock is not None else stamp_s
            sample = _Sample(stamp_s, clock_s, record.status,
                             np.asarray(record.counts, dtype=float))
            self._newest = sample
            self._history.append(sample)
            self._received += 1
            self._cond.notify_all()

    # ------------------------------------------------------------ reading

    def _check(self) -> _Sample:
        if not self._connected:
            raise DeviceNotConnected(f"{self.name}: not connected")
        with self._cond:
            sample, error = self._newest, self._thread_error
        if error is not None:
            raise DeviceFault(f"{self.name}: receiving from {self.peer} failed: {error}")
        assert sample is not None  # connect() ingested a first record
        age = time.monotonic() - sample.stamp_s
        if age > self.timeout_s:
            raise DeviceFault(f"{self.name}: no answer from {self.peer} for {age:.2f} s "
                              f"(timeout {self.timeout_s:g} s)")
        if sample.status:
            raise DeviceFault(f"{self.name}: the sensor reported an error: status word "
                              f"0x{sample.status:08X}")
        return sample

    def wrench(self) -> Wrench:
        sample = self._check()
        values = sample.counts * self._scale - self._bias
        return Wrench(values[:3].copy(), values[3:].copy(), self.frame, sample.clock_s)

    def history(self, since_s: float) -> tuple[np.ndarray, np.ndarray]:
        self._check()
        with self._cond:
            samples = [s for s in self._history if s.clock_s > since_s and not s.status]
        if not samples:
            return np.zeros(0), np.zeros((0, 3))
        counts = np.array([s.counts for s in samples])
        forces = counts[:, :3] * self._scale[:3] - self._bias[:3]
        return np.array([s.clock_s for s in samples]), forces

    def tare(self) -> None:
        """Average about 50 ms of fresh records (bounded by ``timeout_s``) as the new zero."""
        start = self._check().stamp_s
        rate = self.stats().rate_hz or (self.rate_hz or 100.0)
        wanted = max(1, min(self._history.maxlen or 1, int(rate * TARE_WINDOW_S)))
        deadline = time.monotonic() + self.timeout_s
        with self._cond:
            while True:
                fresh = [s for s in self._history if s.stamp_s > start]
                remaining = deadline - time.monotonic()
                if len(fresh) >= wanted or remaining <= 0 or self._stop.is_set():
                    break
                self._cond.wait(min(remaining, 0.05))
        if not fresh:
            self._check()  # raises the reason: silence or a fault
            raise DeviceFault(f"{self.name}: no new samples from {self.peer} to tare with")
        bad = [s.status for s in fresh if s.status]
        if bad:
            raise DeviceFault(f"{self.name}: the sensor reported an error: status word "
                              f"0x{bad[-1]:08X}")
        self._bias = np.mean([s.counts for s in fresh], axis=0) * self._scale

    def clear_bias(self) -> None:
        self._bias = np.zeros(6)

    def stats(self) -> NetFTStats:
        with self._cond:
            hist = list(self._history)[-256:]
            newest = self._newest
            rate = 0.0
            if len(hist) >= 2 and hist[-1].stamp_s > hist[0].stamp_s:
                rate = (len(hist) - 1) / (hist[-1].stamp_s - hist[0].stamp_s)
            return NetFTStats(self._received, self._lost, self._out_of_order, self._duplicates,
                              self._malformed, self._error_status, self._restarts, rate,
                              None if newest is None else time.monotonic() - newest.stamp_s,
                              0 if newest is None else newest.status)

    def read(self) -> dict:
        w = self.wrench()
        s = self.stats()
        return {"frame": w.frame, "force_n": [round(float(x), 3) for x in w.force],
                "torque_nm": [round(float(x), 4) for x in w.torque],
                "rate_hz": round(s.rate_hz, 1) if s.received > 1 else None, "lost": s.lost, "out_of_order": s.out_of_order,
                "malformed": s.malformed, "peer": self.peer}
