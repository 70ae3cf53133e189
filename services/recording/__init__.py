"""Rerun recordings of a job: the world, the search tree, the metrics, the failures and the plan.

>>> from services.recording import JobRecording
>>> rec = JobRecording("recordings/job42.rrd", "job42")   # doctest: +SKIP
>>> rec.world(scene); rec.skeletons(skels); search(..., observer=rec)  # doctest: +SKIP
>>> rec.plan(plan_file); rec.close()  # doctest: +SKIP

See :class:`JobRecording` for the verbs and :func:`read_recording` to read a recording back.
"""

from services.recording.job import JobRecording
from services.recording.readback import RecordingContent, read_recording

__all__ = ["JobRecording", "RecordingContent", "read_recording"]
