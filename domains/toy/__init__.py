"""The toy task family."""
