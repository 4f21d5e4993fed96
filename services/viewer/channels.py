"""Foxglove SDK channels for the mapper's topics, created on first use in one ``foxglove.Context``.

The same object serves the live view (the context's sink is the WebSocket server) and the export (its
sink is the SDK's MCAP writer), so both carry the same channels, schemas and encodings: protobuf for
Foxglove's schemas, JSON with a JSON Schema for the plot channels.
"""

from __future__ import annotations

from typing import Any

from activevital.services.viewer.mapping import JSON_SCHEMAS, TOPICS


class FoxgloveChannels:
    """Logs ``(topic, message)`` pairs of :class:`~activevital.services.viewer.mapping.FoxgloveMapper`.

    Parameters
    ----------
    context
        the ``foxglove.Context`` whose sinks (server, MCAP writer) receive the messages.
    """

    def __init__(self, context: Any) -> None:
        self.context = context
        self._channels: dict[str, Any] = {}
        self.logged: dict[str, int] = {}

    def _channel(self, topic: str) -> Any:
        channel = self._channels.get(topic)
        if channel is not None:
            return channel
        import foxglove
        import foxglove.channels as fc

        kind = TOPICS[topic]
        if kind == "json":
            channel = foxglove.Channel(topic, schema=JSON_SCHEMAS[topic], context=self.context)
        else:
            channel = getattr(fc, f"{kind}Channel")(topic, context=self.context)
        self._channels[topic] = channel
        return channel

    def open(self, topics: list[str]) -> None:
        """Create the channels of ``topics`` now (a live view does this before its server starts)."""
        for topic in topics:
            self._channel(topic)

    def log(self, topic: str, message: Any, log_time_ns: int | None = None) -> None:
        """Log one message on ``topic`` (log time [ns, Unix]; None: now)."""
        channel = self._channel(topic)
        if log_time_ns is None:
            channel.log(message)
        else:
            channel.log(message, log_time=log_time_ns)
        self.logged[topic] = self.logged.get(topic, 0) + 1

    def close(self) -> None:
        """Close every channel (the server unadvertises them)."""
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
