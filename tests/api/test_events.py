"""The event hub between the job threads and the server-sent-event streams (api.events)."""

from __future__ import annotations

import asyncio

from api.events import BUFFER, EventHub


def test_slow_subscriber_drops_old_progress_but_never_the_end():
    async def scenario():
        hub = EventHub()
        hub.bind(asyncio.get_running_loop())
        with hub.subscribe("j") as sub:
            hub.publish("j", "state", {"state": "running"})
            for i in range(BUFFER * 3):
                hub.publish("j", "progress", {"i": i})
            hub.publish("j", "end", {"state": "succeeded"})
            await asyncio.sleep(0.01)  # let call_soon_threadsafe deliver
            got = []
            while (event := await sub.get(timeout=0.1)) is not None:
                got.append(event)
        assert got[0].kind == "state" and got[-1].kind == "end"
        progress = [e.data["i"] for e in got if e.kind == "progress"]
        assert len(progress) < BUFFER and progress[-1] == BUFFER * 3 - 1
        assert hub.subscribers("j") == 0

    asyncio.run(scenario())
