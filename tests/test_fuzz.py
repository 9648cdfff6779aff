"""Fuzzing the vehicle's MAVLink input in-process (bounded here; `bicopter-fuzz` runs the long campaign)."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sitl.contract.wire import parse_datagram
from sitl.tools.fuzz import KINDS, DatagramFuzzer, FuzzHarness, run_campaign
from sitl.tools.fuzz_fields import COMMAND_BASES, STATES, bases, run_structured, specials


@pytest.fixture(scope="module")
def harness(lane):
    h = FuzzHarness(instance=lane.instance(0), seed=1)
    for _ in range(10):
        h.step()
    yield h
    h.close()


def check(h: FuzzHarness) -> None:
    assert not h.report.faults, h.report.faults[:3]
    assert not h.report.state_changes, h.report.state_changes[:3]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(KINDS), seed=st.integers(0, 2**32 - 1))
def test_generated_datagrams_never_raise_and_stray_ones_change_nothing(harness, kind, seed):
    harness.feed(DatagramFuzzer(harness.sysid, seed).datagram(kind), kind)
    harness.step()
    check(harness)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=600))
def test_arbitrary_bytes_never_raise_and_change_nothing(harness, data):
    harness.feed(data, "random_bytes")
    check(harness)


def test_the_generator_makes_what_it_says():
    fuzzer = DatagramFuzzer(sysid=1, seed=3)
    for kind in ("foreign", "addressed"):
        messages = [parse_datagram(fuzzer.datagram(kind))[0] for _ in range(200)]
        assert all(m.get_type() != "BAD_DATA" for m in messages)
        targeted = [m for m in messages if hasattr(m, "target_system")]
        assert len({m.get_type() for m in messages}) > 30 and len(targeted) > 50
        ours = [m.target_system in (0, 1) for m in targeted]
        assert all(ours) if kind == "addressed" else not any(ours)
    for kind in ("truncated", "bad_crc", "corrupted"):
        parsed = [m for _ in range(200) for m in parse_datagram(fuzzer.datagram(kind))]
        assert all(m.get_type() == "BAD_DATA" for m in parsed)


def test_a_short_campaign_finds_nothing(lane):
    report = run_campaign(7000, seed=5, instance=lane.instance(1))
    assert report.ok and report.datagrams == 7000 and set(report.by_kind) == set(KINDS)
    assert report.heartbeats > 0


@pytest.mark.campaign
@pytest.mark.parametrize("state", STATES)
def test_structured_fields_in_every_flight_state_find_nothing(state, lane):
    """A bounded sample of the structured campaign: every field alone and two pairs per message, in each of
    the four states (one test each, so that xdist spreads them)."""
    report = run_structured((state,), pairs_limit=2, instance=lane.instance(2), seed=2)
    assert report.ok, (report.faults + report.illegitimate_changes + report.unanswered)[:5]
    handled = {name for name, *_ in COMMAND_BASES} | {b.name for b in bases(1) if "/" not in b.name}
    assert set(report.by_command()) == handled
    assert report.heartbeats > 0 and report.max_heartbeat_gap_s <= 1.5  # of CPU time: the vehicle's own
    # The answers are not all one: takeoff is taken disarmed (it waits for the arming) and in the air, and
    # denied for altitudes out of range.
    takeoff = report.acks["takeoff/long"]
    assert takeoff["DENIED"] > 0 and takeoff["ACCEPTED"] > 0
    singles = sum(len(specials(kind)) for _, kind in bases(1)[0].fields())
    assert report.cases["arm/long"] == 1 + singles + 2


def test_the_structured_campaign_finds_a_planted_conversion_fault(monkeypatch, lane):
    """int() of the interval of SET_MESSAGE_INTERVAL: the class of fault MAVSDK's NaN disarm hit."""
    from sitl.link.scheduler import StreamScheduler

    original = StreamScheduler.set_interval
    monkeypatch.setattr(StreamScheduler, "set_interval",
                        lambda self, message_id, interval_us, t_s: original(self, message_id, int(interval_us), t_s))
    report = run_structured(("disarmed",), pairs_limit=0, instance=lane.instance(3), only={"set_message_interval"})
    assert not report.ok and report.faults
    assert all("set_message_interval" in fault for fault in report.faults)
    assert report.acks["set_message_interval/long"]["FAILED"] > 0  # answered, not left to time out


def test_the_heartbeat_meter_counts_a_gap_the_vehicle_worked_through_and_one_it_waited_through(lane):
    """CPU time for the gaps a busy vehicle makes (a loaded machine's share of the wall is not counted),
    wall time for the silences of one that waits."""
    import socket
    import time

    from sitl.tools.fuzz import HeartbeatMeter

    instance = lane.instance(3)
    meter = HeartbeatMeter(instance)
    heartbeat = bytes([0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0]) + bytes(11)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        def beat():
            vehicle.sendto(heartbeat, ("127.0.0.1", 14540 + instance))
            time.sleep(0.05)  # delivered
            meter.drain()

        beat()
        busy_until = time.process_time() + 0.3
        while time.process_time() < busy_until:
            pass
        beat()
        worked = meter.max_gap_s
        time.sleep(0.5)
        beat()
    meter.close()
    assert meter.heartbeats == 3
    assert 0.3 <= worked < 0.5 and meter.max_gap_s == worked  # the sleep added no CPU time
    assert meter.max_wall_gap_s >= 0.5
