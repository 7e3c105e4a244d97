"""The per-drone agent: NSB control, mission state machine, MAVLink to the autopilot, zenoh.
"""
