"""The transport task family."""
