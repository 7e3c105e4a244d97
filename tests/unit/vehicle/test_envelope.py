"""One velocity envelope from the controller to the bytes: the controller saturates against it with
its priorities, and the streamer's clamp never alters a command that lies inside it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.control import Controller, Neighbour, Objective, OwnState, Reference, Snapshot
from companion.motion import VelocityEnu, VelocityEnvelope
from companion.vehicle.setpoints import SetpointStreamer, sanitize
from swarmcore.clock import ManualClock
from swarmcore.frames import command_ned_to_enu
from swarmcore.mavlink import MAVLinkMessage, encoder, mavlink2

ENVELOPE = VelocityEnvelope()


def _wire_command(command: VelocityEnu) -> VelocityEnu:
    """Stream `command` once and decode the SET_POSITION_TARGET_LOCAL_NED bytes that leave."""
    sent: list[bytes] = []
    clock = ManualClock(10.0)

    def send(msg: MAVLinkMessage) -> None:
        sent.append(bytes(msg.pack(encoder(1, 191))))

    streamer = SetpointStreamer(send, clock, ENVELOPE, target_system=1)
    assert streamer.submit(command) == command  # inside the envelope: passed as it is
    assert streamer.tick()
    assert streamer.stats.clamped == 0
    decoder = mavlink2.MAVLink(None)
    (msg,) = decoder.parse_buffer(sent[0])
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    return VelocityEnu(*command_ned_to_enu(msg.vx, msg.vy, msg.vz, msg.yaw_rate))


def test_collision_component_survives_to_the_bytes_at_the_envelope_edge() -> None:
    """A teammate 8.5 m east pushes west (collision avoidance, the top task, with its sideways
    yield); the patrol reference 40 m above asks for far more climb than the envelope allows. The
    command sits on the envelope's edge (climb), the collision component is whole in it, and the
    bytes carry it."""
    own = OwnState(0.0, 0.0, 20.0, math.pi / 2)
    mate = Neighbour(2, 8.5, 0.0, 20.0)
    reference = Reference(0.0, 0.0, 60.0, 0.0, 0.0, 1.0, yaw_rad=math.pi / 2)
    out = Controller().step(
        Snapshot(0.0, 1, own, Objective.track(reference), (mate,), None, ENVELOPE)
    )
    command = out.command
    reports = {t.name: t for t in out.diagnostics.tasks}
    collision = next(t for name, t in reports.items() if name.startswith("collision"))
    tracking = reports["position"]
    assert out.diagnostics.tasks[0] is collision, "collision avoidance is the top task here"
    assert collision.scale == 1.0 and tracking.scale < 1.0
    assert command.vz_m_s == pytest.approx(ENVELOPE.max_up_m_s)
    # The collision task's own rate, along r = (own - mate) / |own - mate| = -x.
    (error_m,) = collision.error
    want_m_s = collision.activation * Controller().params.k_ca_1_s * error_m
    assert want_m_s > 1.0
    assert -command.vx_m_s == pytest.approx(want_m_s)

    wire = _wire_command(command)
    assert np.allclose(wire.as_tuple(), command.as_tuple(), rtol=1e-6, atol=1e-6)  # float32
    assert -wire.vx_m_s == pytest.approx(want_m_s, rel=1e-6)


inside = st.builds(
    lambda r, a, vz, om: VelocityEnu(r * math.cos(a), r * math.sin(a), vz, om),
    st.floats(0.0, ENVELOPE.max_horizontal_m_s),
    st.floats(-math.pi, math.pi),
    st.floats(-ENVELOPE.max_down_m_s, ENVELOPE.max_up_m_s),
    st.floats(-ENVELOPE.max_yaw_rate_rad_s, ENVELOPE.max_yaw_rate_rad_s),
)


@given(inside)
def test_the_streamer_never_alters_a_command_inside_the_envelope(command: VelocityEnu) -> None:
    result = sanitize(command, ENVELOPE)
    assert result.command == command and not result.clamped and not result.rejected
    wire = _wire_command(command)
    assert np.allclose(wire.as_tuple(), command.as_tuple(), rtol=1e-6, atol=1e-6)


@given(st.tuples(*[st.floats(-50.0, 50.0)] * 4))
def test_outside_the_envelope_only_the_last_guard_acts(values: tuple[float, ...]) -> None:
    command = VelocityEnu(*values)
    result = sanitize(command, ENVELOPE)
    assert ENVELOPE.contains(result.command)
    assert result.clamped is not ENVELOPE.contains(command)
