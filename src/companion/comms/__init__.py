"""This drone's zenoh topics: its state, its teammates' states, target alerts, plans, commands."""
