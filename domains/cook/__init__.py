"""The cook task family."""
