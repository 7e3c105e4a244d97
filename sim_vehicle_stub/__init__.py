"""A MAVLink-speaking kinematic vehicle that behaves like PX4 or ArduPilot Copter (protocol level).

It shares no code with `companion`: tests check the companion against an independent vehicle.
"""
