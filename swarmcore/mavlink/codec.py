"""The one place that imports pymavlink's generated MAVLink 2 codec (the `all` dialect).

`mavlink2` is the dialect module: message classes (`mavlink2.MAVLink_heartbeat_message`), enums
(`mavlink2.MAV_MODE_FLAG_SAFETY_ARMED`) and message ids (`mavlink2.MAVLINK_MSG_ID_HEARTBEAT`).
`new_codec` makes a parser/packer that does no I/O (file=None).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import all as mavlink2

MAVLinkMessage = mavlink2.MAVLink_message


def new_codec(system_id: int, component_id: int) -> mavlink2.MAVLink:
    """A pymavlink codec that only parses and packs; it never raises on bad input bytes."""
    codec = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    codec.robust_parsing = True
    return codec


def encoder(system_id: int = 0, component_id: int = 0) -> mavlink2.MAVLink:
    """A codec used only for its `*_encode` helpers: `encoder().heartbeat_encode(...)`."""
    return new_codec(system_id, component_id)
