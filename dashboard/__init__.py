"""The web dashboard: static pages served by the API at ``/`` and the Rerun web viewer at ``/viewer/``.

``dashboard.mount.mount_dashboard(app)`` adds both to a FastAPI app; ``python -m dashboard.viewer fetch``
prepares the viewer's files ahead of the first request.
"""
