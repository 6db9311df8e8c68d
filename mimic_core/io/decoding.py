"""Message decoders that plug in by encoding.

A decoder factory follows ``mcap.decoder.DecoderFactory``: ``decoder_for(
message_encoding, schema)`` returns a callable ``bytes -> message`` or None.
The toolkit registers Foxglove/any protobuf (``protobuf``), ROS 2 CDR
(``ros2msg`` schemas) and JSON (``jsonschema`` or schemaless); add others with
:func:`register_decoder_factory`.
"""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Callable
from typing import Any

from mcap.decoder import DecoderFactory
from mcap.records import Schema


class JsonDecoderFactory(DecoderFactory):
    """``json`` messages (any or no schema) decode to dicts."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        if message_encoding != "json":
            return None
        return lambda data: json.loads(bytes(data))


def _protobuf_factory() -> DecoderFactory:
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

    return ProtobufDecoderFactory()


def _ros2_factory() -> DecoderFactory:
    from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

    return Ros2DecoderFactory()


# Factories are created per reader (they cache per schema id, which is per file).
_FACTORY_MAKERS: list[Callable[[], DecoderFactory]] = [_protobuf_factory, _ros2_factory, JsonDecoderFactory]


def register_decoder_factory(maker: Callable[[], DecoderFactory]) -> None:
    """Add a decoder factory maker; it is tried before the built-in ones."""
    _FACTORY_MAKERS.insert(0, maker)


class Decoders:
    """Per-file decoder lookup: one decoder per channel, or the reason there is none."""

    def __init__(self) -> None:
        self._factories = [make() for make in _FACTORY_MAKERS]
        self._by_channel: dict[int, Callable[[bytes], Any] | None] = {}
        self.problems: dict[int, str] = {}

    def get(self, channel_id: int) -> Callable[[bytes], Any] | None:
        """The decoder already built for a channel (None if it has none or was never asked for)."""
        return self._by_channel.get(channel_id)

    def for_channel(
        self, channel_id: int, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        """The decoder for a channel, or None (then ``problems[channel_id]`` says why)."""
        if channel_id in self._by_channel:
            return self._by_channel[channel_id]
        decoder = None
        reason = f"no decoder for message encoding {message_encoding!r}" + (
            f" with schema encoding {schema.encoding!r}" if schema is not None else " without a schema"
        )
        for f in self._factories:
            try:
                # The ROS 2 definition parser prints its own lines on stderr before it raises; the
                # reason below says the same in the one line the toolkit reports.
                with contextlib.redirect_stderr(io.StringIO()):
                    decoder = f.decoder_for(message_encoding, schema)
            except Exception as e:  # a schema that does not parse
                reason = f"schema {schema.name if schema else '?'!r} does not parse ({type(e).__name__}: {e})"
                decoder = None
                break
            if decoder is not None:
                break
        self._by_channel[channel_id] = decoder
        if decoder is None:
            self.problems[channel_id] = reason
        return decoder
