"""This drone's zenoh topics: its state, its teammates' states, target alerts, plans, commands."""

from companion.comms.drone_comms import DroneComms, PeerEvent, PeerEventKind

__all__ = ["DroneComms", "PeerEvent", "PeerEventKind"]
