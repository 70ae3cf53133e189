"""Fixtures of the job service's tests. Those that run a whole service beside the coordinators take the API
tests' fixtures (tests/api/conftest.py: ``make_service``, ``service``, the scripted ``runner``)."""

from tests.api.conftest import data_dir, make_service, runner, service  # noqa: F401 (pytest fixtures)
