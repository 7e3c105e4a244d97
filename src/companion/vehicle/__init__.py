"""The MAVLink adapter: telemetry in, commands, the setpoint streamer."""
