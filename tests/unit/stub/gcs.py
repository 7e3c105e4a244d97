"""A ground station's side of VehicleCore in simulated time: messages packed by a GCS (255/190)
and parsed again, as they arrive over a link; commands answered by their COMMAND_ACK."""

from __future__ import annotations

from sim_vehicle_stub.vehicle import VehicleCore
from swarmcore.mavlink import MAVLinkMessage, mavlink2, new_codec

M = mavlink2
_GCS = new_codec(255, 190)
_PARSER = new_codec(0, 0)


def wire(msg: MAVLinkMessage) -> MAVLinkMessage:
    """The message as it arrives: packed by a GCS (255/190) and parsed again."""
    (parsed,) = _PARSER.parse_buffer(msg.pack(_GCS))
    return parsed


def command(c: VehicleCore, now_s: float, cmd: int, *p: float, confirmation: int = 0) -> int:
    """COMMAND_LONG to the vehicle; its ACK's result."""
    args = [*p, *[0.0] * (7 - len(p))]
    replies = c.handle(wire(M.MAVLink_command_long_message(1, 1, cmd, confirmation, *args)),
                       now_s)
    (ack,) = [r for r in replies if r.get_type() == "COMMAND_ACK"]
    return int(ack.result)
