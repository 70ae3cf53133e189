"""Zenoh key expressions of a deployment (DESIGN.md "Key expressions").

Everything lives under ``etamp/<deployment>/`` so two deployments on one network never mix:

- ``etamp/<dep>/workers/<worker-id>``        liveliness token of a live worker
- ``etamp/<dep>/workers/<worker-id>/eval``   that worker's control queryable: hello (its concurrency,
                                             packages, load, wire protocol version)
- ``etamp/<dep>/workers/<worker-id>/in``     that worker's inbox: batches of evaluations (one key per
                                             worker: several subscribers on one key are no work queue)
- ``etamp/<dep>/pools/<pool-id>/out``        a coordinator pool's inbox: results, as each evaluation ends
- ``etamp/<dep>/jobs/<job-id>/scene``        the coordinator's queryable a worker fetches a job's scene
                                             from on a world-cache miss (keeps eval requests small)
"""

from __future__ import annotations

import re

PREFIX = "etamp"
# One key chunk: no '/', no wildcards or Zenoh's reserved characters.
_CHUNK = re.compile(r"^[A-Za-z0-9_.:-]{1,128}$")


def check_name(kind: str, value: str) -> str:
    """Return ``value`` if it can be one key chunk, else raise ValueError saying what is allowed."""
    if not isinstance(value, str) or not _CHUNK.match(value):
        raise ValueError(
            f"invalid {kind} {value!r}: use 1-128 characters from letters, digits, '_', '.', ':' and '-' "
            "(no '/', '*', '$', '#', '?' or spaces)"
        )
    return value


def workers_alive_pattern(deployment: str) -> str:
    return f"{PREFIX}/{check_name('deployment', deployment)}/workers/*"


def worker_token(deployment: str, worker_id: str) -> str:
    return f"{PREFIX}/{check_name('deployment', deployment)}/workers/{check_name('worker id', worker_id)}"


def worker_eval(deployment: str, worker_id: str) -> str:
    return worker_token(deployment, worker_id) + "/eval"


def worker_in(deployment: str, worker_id: str) -> str:
    return worker_token(deployment, worker_id) + "/in"


def pool_out(deployment: str, pool_id: str) -> str:
    return f"{PREFIX}/{check_name('deployment', deployment)}/pools/{check_name('pool id', pool_id)}/out"


def job_scene(deployment: str, job_id: str) -> str:
    return f"{PREFIX}/{check_name('deployment', deployment)}/jobs/{check_name('job id', job_id)}/scene"


def worker_id_of(token_key: str) -> str:
    """The worker id in a liveliness token key ``etamp/<dep>/workers/<id>``."""
    return str(token_key).rsplit("/", 1)[-1]
