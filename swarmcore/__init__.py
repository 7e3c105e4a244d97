"""Shared core of the SAR swarm stack.

Wire messages, frames and geodesy, the MAVLink transport, the zenoh bus façade and the clock.
`companion`, `groundstation` and `sim_vehicle_stub` import this package; it imports none of them.
"""
