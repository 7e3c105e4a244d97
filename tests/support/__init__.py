"""Helpers and factories shared by the tests (plans, vehicle states, waits): one copy each."""
