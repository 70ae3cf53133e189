"""The regrasp task family."""
