"""Example domain packages (see each package's README)."""
