"""Write the companion's streams as one MCAP file, atomically, messages in time order.

Schemas are the Foxglove protobuf ones (``foxglove_schemas_protobuf``, as
FileDescriptorSets) and one JSON schema for the curation rows; the file has a
full summary (chunk and message indexes, statistics), zstd chunks, and a
``mimic.companion`` metadata record naming the log it belongs to.
"""

from __future__ import annotations

import heapq
import json
import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from mimic_core.foxglove.messages import MESSAGE_CLASSES
from mimic_core.foxglove.topics import CURATION_SCHEMA, TOPICS, schema_of
from mimic_core.io.atomic import atomic_write

METADATA_NAME = "mimic.companion"


def write_companion(
    out: str | os.PathLike, streams: dict[str, list[tuple[int, bytes]]], metadata: dict[str, str]
) -> Path:
    """``streams``: {topic of :data:`~mimic_core.foxglove.topics.TOPICS` or an other camera's
    (:func:`~mimic_core.foxglove.topics.camera_topic`): [(log time ns, message bytes)], each sorted by time};
    every topic given gets a channel, even an empty one (the other cameras' after the rest). Returns ``out``."""
    from mcap_protobuf.schema import build_file_descriptor_set

    order = [t for t in TOPICS if t in streams] + [t for t in streams if t not in TOPICS]
    with atomic_write(out) as tmp, open(tmp, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=1024 * 1024)
        w.start(profile="", library="mimic-toolkit")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic in order:
            name = schema_of(topic)
            if name not in schemas:
                if name in MESSAGE_CLASSES:
                    data = build_file_descriptor_set(MESSAGE_CLASSES[name]).SerializeToString()
                    schemas[name] = w.register_schema(name=name, encoding="protobuf", data=data)
                else:
                    schemas[name] = w.register_schema(
                        name=name, encoding="jsonschema", data=json.dumps(CURATION_SCHEMA).encode()
                    )
            encoding = "protobuf" if name in MESSAGE_CLASSES else "json"
            channels[topic] = w.register_channel(topic=topic, message_encoding=encoding, schema_id=schemas[name])
        w.add_metadata(METADATA_NAME, {str(k): str(v) for k, v in metadata.items()})
        # ties in time: the channel order (transforms before what is drawn in their frames)
        merged = heapq.merge(
            *[[(t, rank, data) for t, data in streams[topic]] for rank, topic in enumerate(order)],
            key=lambda m: (m[0], m[1]),
        )
        seq: dict[int, int] = {}
        for t, rank, data in merged:
            cid = channels[order[rank]]
            seq[cid] = seq.get(cid, -1) + 1
            w.add_message(channel_id=cid, log_time=t, publish_time=t, sequence=seq[cid], data=data)
        w.finish()
    return Path(out)
