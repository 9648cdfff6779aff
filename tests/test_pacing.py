"""Client-paced lockstep, the vehicle's side (sitl.link.pacing) without sockets: who paces, when each of
the pacer's messages acts, release and grace."""

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.link.pacing import Pacing, PacingState

PACER, OTHER = (255, 190), (245, 190)


def frame(msg, source):
    """A message as received from ``source`` (system, component)."""
    enc = mavlink.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
    msg.pack(enc)
    return mavlink.MAVLink(None).decode(bytearray(msg.get_msgbuf()))


def grant(until_s, source=PACER, lockstep=True):
    return frame(mavlink.MAVLink_hil_actuator_controls_message(
        round(until_s * 1e6), [0.0] * 16, 0, mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP if lockstep else 0), source)


def command(source=PACER):
    return frame(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), source)


def setpoint(stamp_ms, source=PACER):
    return frame(mavlink.MAVLink_set_position_target_local_ned_message(
        stamp_ms, 1, 1, 1, 0xFF8, 0, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0), source)


def take(pacing, msg, t_s, wall=0.0, armed=False):
    return pacing.take(msg, "link", ("127.0.0.1", 1), t_s, wall, armed)


def test_the_clock_waits_for_a_pacer_and_runs_what_it_grants():
    pacing = Pacing(0.004)
    assert pacing.state is PacingState.WAITING and not pacing.may_run(0.0)
    assert take(pacing, grant(0.0), 0.0)  # the probe: attaches, grants nothing
    assert pacing.state is PacingState.PACED and pacing.pacer == PACER and not pacing.may_run(0.0)
    answer, link, _ = pacing.reached(0.0)
    assert answer.get_type() == "TIMESYNC" and (answer.tc1, answer.ts1) == (0, 0) and link == "link"
    assert pacing.reached(0.0) is None  # once per grant
    take(pacing, grant(0.02), 0.0)
    runs = [k for k in range(10) if pacing.may_run(k * 0.004)]
    assert runs == [0, 1, 2, 3, 4]  # the ticks starting before 20 ms
    answer, _, _ = pacing.reached(0.02)
    assert (answer.tc1, answer.ts1) == (20_000_000, 20_000_000)


def test_only_the_attached_pacer_grants():
    pacing = Pacing(0.004)
    take(pacing, grant(0.0), 0.0)
    take(pacing, grant(5.0, OTHER), 0.0)
    assert pacing.grant_s == 0.0 and pacing.counters.foreign_grants == 1
    assert not take(pacing, command(OTHER), 0.0)  # another client's command acts on arrival


def test_the_pacers_messages_act_at_the_grant_or_at_their_stamp():
    pacing = Pacing(0.004)
    take(pacing, grant(0.0), 0.0)
    assert not take(pacing, command(), 0.0)  # waiting at the grant: acts now
    take(pacing, grant(0.04), 0.0)
    assert take(pacing, command(), 0.012)  # arrives mid-period: held until the grant it followed
    assert take(pacing, setpoint(60), 0.012)  # stamped for 60 ms
    assert pacing.due(0.036) == []
    assert [h.msg.get_type() for h in pacing.due(0.04)] == ["COMMAND_LONG"]
    assert [h.msg.get_type() for h in pacing.due(0.06)] == ["SET_POSITION_TARGET_LOCAL_NED"]
    assert not pacing.holding


def test_a_release_freezes_a_disarmed_vehicle_and_frees_an_armed_one():
    pacing = Pacing(0.004)
    take(pacing, grant(1.0), 0.0)
    take(pacing, grant(1.0, lockstep=False), 1.0)
    assert pacing.state is PacingState.WAITING and pacing.pacer is None
    take(pacing, grant(1.0, OTHER), 1.0)  # the next flight's client attaches
    assert pacing.pacer == OTHER
    take(pacing, grant(1.0, OTHER, lockstep=False), 1.0, armed=True)
    assert pacing.state is PacingState.FREE and pacing.may_run(1.0)
    assert [a.split(":")[0] for a in pacing.announcements] == ["Lockstep"] * 4


def test_a_silent_pacer_is_given_up_after_the_grace():
    pacing = Pacing(0.004, grace_s=2.0)
    take(pacing, grant(0.5), 0.0, wall=10.0)
    assert not pacing.check_grace(11.9, armed=True)
    take(pacing, command(), 0.5, wall=11.9)  # a word from it restarts the grace
    assert not pacing.check_grace(13.8, armed=True)
    assert pacing.check_grace(14.0, armed=True)
    assert pacing.state is PacingState.FREE and pacing.may_run(0.5) and pacing.counters.lost == 1
    assert "silent for 2 s" in pacing.announcements[-1]
    take(pacing, grant(0.0), 0.6)  # a pacer can attach again
    assert pacing.state is PacingState.PACED and not pacing.may_run(0.6)


def test_held_messages_go_when_the_pacer_does():
    pacing = Pacing(0.004)
    take(pacing, grant(0.04), 0.0)
    take(pacing, command(), 0.008)
    take(pacing, grant(0.04, lockstep=False), 0.008)
    assert [h.msg.get_type() for h in pacing.due(0.008)] == ["COMMAND_LONG"]


def test_the_grace_must_be_positive():
    with pytest.raises(ValueError, match="grace"):
        Pacing(0.004, grace_s=0.0)


def test_a_block_of_ticks_ends_at_the_grant_and_before_a_held_setpoints_tick():
    pacing = Pacing(0.004)
    take(pacing, grant(0.0), 0.0)
    take(pacing, grant(0.1), 0.0)
    assert pacing.ticks_allowed(0, 256) == 25  # 0.1 s of 4 ms ticks
    assert pacing.ticks_allowed(0, 10) == 10
    take(pacing, setpoint(40), 0.012)  # held until its tick, 40 ms
    assert pacing.ticks_allowed(3, 256) == 7  # ticks 3..9 run; tick 10 (40 ms) takes the setpoint first
    assert pacing.ticks_allowed(10, 256) == 15  # at its tick it acts before the block: up to the grant


def test_a_reboot_waits_for_a_pacer_again_from_its_new_clock():
    pacing = Pacing(0.004)
    take(pacing, grant(30.0), 29.0)
    take(pacing, command(), 29.5)
    pacing.restart()
    assert pacing.state is PacingState.WAITING and not pacing.may_run(0.0) and not pacing.holding
    take(pacing, grant(0.0), 0.0)
    assert not pacing.may_run(0.0)  # the old boot's grant does not carry over


def test_a_flood_of_stamped_setpoints_is_not_held_without_bound():
    from sitl.link.pacing import MAX_HELD

    pacing = Pacing(0.004)
    take(pacing, grant(0.0), 0.0)
    take(pacing, grant(0.5), 0.0)
    message = setpoint(400)  # 0.4 s ahead: held
    for _ in range(MAX_HELD):
        assert take(pacing, message, 0.1)
    assert not take(pacing, message, 0.1)  # one too many: acts now
    assert pacing.counters.overflow == 1 and len(pacing.due(0.4)) == MAX_HELD
