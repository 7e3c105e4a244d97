"""Camera model and detectors (simulated, or a real one behind the same interface)."""
