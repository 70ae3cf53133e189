"""The job service below the HTTP API: the job store (a SQLite file or a shared PostgreSQL database, its
schema versions, progress history and cross-process signals), the job lifecycle and the queue that carries
it out with its leases, and the ``etamp coordinator`` and ``etamp db`` processes.

It imports no web framework (an import-linter contract): ``api`` serves it over HTTP, and the coordinator's
pipeline runner (``services.coordinator``) meets the runner protocol it defines."""
