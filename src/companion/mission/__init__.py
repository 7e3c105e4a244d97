"""The mission state machine and its behaviours."""
