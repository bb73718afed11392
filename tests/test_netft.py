"""The Net F/T driver against the RDT emulator, over loopback on ephemeral ports."""

from __future__ import annotations

import itertools
import socket
import threading
import time

import numpy as np
import pytest
from conftest import wait_for

from hardware.interfaces import ConnectionFailed, DeviceFault, DeviceNotConnected
from hardware.netft import NetFTSensor
from hardware.netft.emulator import RDTEmulator
from hardware.netft.protocol import (
    CMD_START_REALTIME,
    CMD_STOP,
    RECORD,
    pack_request,
    parse_netftapi2,
    seq_delta,
    unpack_record,
)

TIMEOUT_S = 0.2
CPF = 1_000_000.0


class Source:
    """A wrench the test can change while the emulator streams it."""

    def __init__(self, values=(1.5, -2.25, 9.81, 0.125, -0.05, 0.3)) -> None:
        self.values = list(values)

    def __call__(self) -> list[float]:
        return list(self.values)


@pytest.fixture
def source():
    return Source()


@pytest.fixture
def emulator(source):
    with RDTEmulator(source, "127.0.0.1", 0, rate_hz=1000.0, counts_per_force=CPF,
                     counts_per_torque=CPF) as emu:
        yield emu


@pytest.fixture
def sensor(emulator):
    s = NetFTSensor("127.0.0.1", emulator.port, counts_per_force=CPF, counts_per_torque=CPF,
                    timeout_s=TIMEOUT_S, frame="wrist_ft")
    s.connect()
    yield s
    s.disconnect()


def test_readings_match_the_emulators_values(sensor, source):
    w = sensor.wrench()
    assert np.allclose(np.r_[w.force, w.torque], source.values, atol=1e-6)
    assert w.frame == "wrist_ft"
    assert 0 <= time.monotonic() - w.stamp_s < TIMEOUT_S
    source.values = [-20.0, 0.5, 3.0, 1.0, -1.0, 0.002]
    assert wait_for(lambda: np.allclose(np.r_[sensor.wrench().force, sensor.wrench().torque],
                                        source.values, atol=1e-6))
    assert sensor.wrench().force_norm == pytest.approx(np.linalg.norm(source.values[:3]))


def test_counts_per_force_and_torque_scale_the_readings(emulator, source):
    s = NetFTSensor("127.0.0.1", emulator.port, counts_per_force=2 * CPF,
                    counts_per_torque=4 * CPF, timeout_s=TIMEOUT_S)
    with s:
        w = s.wrench()
        assert np.allclose(w.force, np.array(source.values[:3]) / 2, atol=1e-6)
        assert np.allclose(w.torque, np.array(source.values[3:]) / 4, atol=1e-6)


def test_calibration_from_netftapi2_xml_converts_the_sensors_units(source):
    with RDTEmulator(source, rate_hz=500.0, counts_per_force=1_000.0, counts_per_torque=2_000.0,
                     force_units="lbf", torque_units="lbf-in") as emu:
        s = NetFTSensor("127.0.0.1", emu.port, calibration_url=emu.http_url, timeout_s=TIMEOUT_S)
        with s:
            assert s.calibration.force_units == "lbf"
            assert s.calibration.counts_per_force == pytest.approx(1_000.0 / 4.4482216152605)
            w = s.wrench()
            # one count is 1/1000 lbf = 4.4 mN and 1/2000 lbf-in = 0.06 mN·m
            assert np.allclose(w.force, source.values[:3], atol=0.0025)
            assert np.allclose(w.torque, source.values[3:], atol=0.0001)


def test_the_streaming_rate_is_set_through_the_web_configuration(source):
    with RDTEmulator(source, rate_hz=1000.0) as emu:
        s = NetFTSensor("127.0.0.1", emu.port, calibration_url=emu.http_url, rate_hz=250.0,
                        timeout_s=TIMEOUT_S)
        with s:
            assert emu.rate_hz == 250.0 and s.calibration.rdt_rate_hz == 250.0
            n0, t0 = s.stats().received, time.monotonic()
            time.sleep(0.4)
            rate = (s.stats().received - n0) / (time.monotonic() - t0)
            assert 150 < rate < 300  # 250 Hz, not the 1000 Hz it started with


def test_tare_takes_the_current_reading_as_zero(sensor, source):
    sensor.tare()
    w = sensor.wrench()
    assert np.allclose(np.r_[w.force, w.torque], 0.0, atol=1e-6)
    source.values[2] += 5.0  # 5 N more along z
    assert wait_for(lambda: abs(sensor.wrench().force[2] - 5.0) < 1e-6)
    assert np.allclose(sensor.wrench().force[:2], 0.0, atol=1e-6)
    sensor.clear_bias()
    assert sensor.wrench().force[2] == pytest.approx(source.values[2], abs=1e-6)


def test_lost_packets_are_counted(sensor, emulator):
    before = sensor.stats()
    emulator.drop(5)
    assert wait_for(lambda: sensor.stats().received > before.received + 20)
    stats = sensor.stats()
    assert stats.lost - before.lost == 5
    assert stats.out_of_order == 0 and stats.duplicates == 0


def test_reordered_packets_are_counted_and_not_as_lost(sensor, emulator):
    emulator.reorder()
    assert wait_for(lambda: sensor.stats().out_of_order == 1)
    time.sleep(0.02)
    stats = sensor.stats()
    assert stats.out_of_order == 1 and stats.lost == 0


def test_a_silent_sensor_is_a_fault_in_bounded_time(sensor, emulator, source):
    sensor.wrench()
    emulator.silent = True
    t0 = time.monotonic()
    while True:
        try:
            sensor.wrench()
        except DeviceFault as exc:
            assert "no answer" in str(exc)
            break
        assert time.monotonic() - t0 < TIMEOUT_S + 0.2, "no fault after the timeout"
        time.sleep(0.002)
    elapsed = time.monotonic() - t0
    assert TIMEOUT_S - 0.01 < elapsed < TIMEOUT_S + 0.25  # slack: a loaded 2-core machine
    t1 = time.monotonic()
    with pytest.raises(DeviceFault):
        sensor.tare()  # bounded too
    assert time.monotonic() - t1 < TIMEOUT_S + 0.25
    emulator.silent = False  # it comes back: so do the readings
    assert wait_for(lambda: _answers(sensor), 1.0)


def test_a_rebooted_sensor_is_asked_again_and_recovers(sensor, emulator):
    emulator.forget_client()
    assert wait_for(lambda: not _answers(sensor), TIMEOUT_S + 0.2)
    assert wait_for(lambda: _answers(sensor), 1.0)
    assert sensor.stats().restarts >= 1
    assert emulator.commands.count((CMD_START_REALTIME, 0)) >= 2


def test_an_error_status_is_a_fault(sensor, emulator):
    emulator.status = 0x8000_0001
    with pytest.raises(DeviceFault, match="reported an error.*0x80000001"):
        assert wait_for(lambda: not _answers(sensor))
        sensor.wrench()
    assert sensor.stats().error_status > 0
    emulator.status = 0
    assert wait_for(lambda: _answers(sensor))


def test_malformed_packets_are_rejected_and_counted(sensor, emulator, source):
    for kind in ("short", "long", "empty"):
        emulator.send_malformed(kind)
    assert wait_for(lambda: sensor.stats().malformed == 3)
    w = sensor.wrench()
    assert np.allclose(np.r_[w.force, w.torque], source.values, atol=1e-6)
    assert sensor.stats().lost == 0


def test_calls_before_connect_and_after_disconnect_raise_device_not_connected(emulator):
    s = NetFTSensor("127.0.0.1", emulator.port, counts_per_force=CPF, counts_per_torque=CPF,
                    timeout_s=TIMEOUT_S)
    with pytest.raises(DeviceNotConnected):
        s.wrench()
    threads = threading.active_count()
    s.connect()
    assert s.is_connected and s.read()["peer"].endswith(str(emulator.port))
    s.disconnect()
    s.disconnect()  # twice is fine
    assert not s.is_connected
    with pytest.raises(DeviceNotConnected):
        s.tare()
    assert wait_for(lambda: emulator.client is None)  # the stop request arrived
    assert emulator.commands[-1] == (CMD_STOP, 0)
    assert threading.active_count() == threads  # the receive thread is gone


def test_nothing_listening_fails_to_connect_quickly():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens on that port now
    s = NetFTSensor("127.0.0.1", port, counts_per_force=CPF, counts_per_torque=CPF,
                    timeout_s=TIMEOUT_S)
    t0 = time.monotonic()
    with pytest.raises(ConnectionFailed, match="no answer"):
        s.connect()
    assert time.monotonic() - t0 < TIMEOUT_S + 0.25 and not s.is_connected


def test_a_peer_that_never_answers_fails_to_connect_within_the_timeout():
    mute = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mute.bind(("127.0.0.1", 0))
    try:
        s = NetFTSensor("127.0.0.1", mute.getsockname()[1], counts_per_force=CPF,
                        counts_per_torque=CPF, timeout_s=TIMEOUT_S)
        t0 = time.monotonic()
        with pytest.raises(ConnectionFailed, match=f"no answer .* within {TIMEOUT_S:g} s"):
            s.connect()
        assert TIMEOUT_S - 0.01 < time.monotonic() - t0 < TIMEOUT_S + 0.25
        assert mute.recv(64) == pack_request(CMD_START_REALTIME, 0)  # it did ask, by the book
    finally:
        mute.close()


def test_an_unreachable_calibration_url_fails_to_connect(emulator):
    mute = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    mute.bind(("127.0.0.1", 0))
    port = mute.getsockname()[1]
    mute.close()
    s = NetFTSensor("127.0.0.1", emulator.port,
                    calibration_url=f"http://127.0.0.1:{port}/netftapi2.xml", timeout_s=TIMEOUT_S)
    with pytest.raises(ConnectionFailed, match="calibration .*refused"):
        s.connect()


def test_emulator_follows_the_protocol_sample_count_and_sequence(emulator, source):
    """A raw RDT client: start with a sample count of 10 gets exactly 10 records, numbered 1..10."""
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(0.5)
    try:
        client.sendto(b"\x12\x34\x00\x02\x00\x00\x00\x0a", emulator.address)
        records = [unpack_record(client.recv(64)) for _ in range(10)]
        assert [r.rdt_sequence for r in records] == list(range(1, 11))
        assert all(b.ft_sequence >= a.ft_sequence for a, b in itertools.pairwise(records))
        assert records[0].counts == tuple(round(v * CPF) for v in source.values)
        assert RECORD.size == 36
        client.settimeout(0.1)
        with pytest.raises(TimeoutError):
            client.recv(64)  # and then nothing more
    finally:
        client.close()


def test_protocol_helpers():
    assert seq_delta(0, 2**32 - 1) == 1 and seq_delta(5, 7) == -2
    with pytest.raises(ValueError, match="cfgcpt"):
        parse_netftapi2("<netft><cfgcpf>1000</cfgcpf></netft>")
    with pytest.raises(ValueError, match="not XML"):
        parse_netftapi2("<netft>")


def _answers(sensor: NetFTSensor) -> bool:
    try:
        sensor.wrench()
        return True
    except DeviceFault:
        return False


# ---------------------------------------------------------------- profile and factory


def _netft_profile(tmp_path, **ft) -> str:
    import yaml

    from hardware.profile import PROFILES_DIR

    data = yaml.safe_load((PROFILES_DIR / "sim.yaml").read_text())
    data["name"] = "netft_test"
    data["devices"]["ft_sensor"] = {"backend": "netft", **ft}
    path = tmp_path / "netft_test.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_a_netft_profile_builds_a_netft_sensor_that_hw_check_reads(tmp_path, emulator, source):
    from app.commands.hw import check_devices
    from hardware.hal import build_hal
    from hardware.profile import load_profile

    profile = load_profile(_netft_profile(tmp_path, address="127.0.0.1", port=emulator.port,
                                          calibration_url=emulator.http_url, rate_hz=500,
                                          timeout_s=0.3, frame="ft_link"))
    c = profile.devices["ft_sensor"]
    assert c["counts_per_force"] is None and c["rate_hz"] == 500.0
    hal = build_hal(profile)
    assert isinstance(hal.ft_sensor, NetFTSensor) and hal.ft_sensor.frame == "ft_link"
    assert hal.ft_sensor.timeout_s == 0.3
    report = check_devices(hal)
    hal.disconnect()
    ft = report["ft_sensor"]
    assert ft["ok"], ft
    assert ft["readings"]["force_n"] == pytest.approx(source.values[:3], abs=1e-3)
    assert emulator.rate_hz == 500.0
    assert not hal.ft_sensor.is_connected


def test_a_netft_that_does_not_answer_is_named_with_the_reason(tmp_path):
    from app.commands.hw import check_devices
    from hardware.hal import build_hal
    from hardware.profile import load_profile

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    hal = build_hal(load_profile(_netft_profile(tmp_path, address="127.0.0.1", port=port,
                                                counts_per_force=1e6, counts_per_torque=1e6,
                                                timeout_s=0.2)))
    report = check_devices(hal)
    hal.disconnect()
    assert not report["ft_sensor"]["ok"]
    assert f"127.0.0.1:{port}" in report["ft_sensor"]["error"]
    assert "no answer" in report["ft_sensor"]["error"]
    assert report["ft_sensor"]["seconds"] < 0.5
    assert report["arm"]["ok"]


@pytest.mark.parametrize("fields, words", [
    ({"address": "127.0.0.1", "counts_per_force": 1e6},
     "give counts_per_force and counts_per_torque, or calibration_url"),
    ({"counts_per_force": 1e6, "counts_per_torque": 1e6}, "devices.ft_sensor.address: missing"),
    ({"address": "127.0.0.1", "calibration_url": "ftp://x/y"}, "calibration_url: expected an"),
    ({"address": "127.0.0.1", "calibration_url": "auto", "rate_hz": 9000}, "at most 7000 Hz"),
    ({"address": "127.0.0.1", "calibration_url": "auto", "port": 70000}, "above the maximum"),
    ({"address": "127.0.0.1", "calibration_url": "auto", "noise_n": 1}, "unknown key 'noise_n'"),
])
def test_bad_netft_profiles_name_the_file_and_field(tmp_path, fields, words):
    from hardware.config import ConfigError
    from hardware.profile import load_profile

    path = _netft_profile(tmp_path, **fields)
    with pytest.raises(ConfigError) as err:
        load_profile(path)
    assert str(err.value).startswith(f"{path}: devices.ft_sensor") and words in str(err.value)


def test_calibration_url_auto_means_the_sensors_own_xml(tmp_path):
    from hardware.hal import build_hal
    from hardware.profile import load_profile

    hal = build_hal(load_profile(_netft_profile(tmp_path, address="127.55.0.9",
                                                calibration_url="auto")))
    assert hal.ft_sensor.calibration_url == "http://127.55.0.9/netftapi2.xml"
    assert hal.ft_sensor.port == 49152
    hal.disconnect()
