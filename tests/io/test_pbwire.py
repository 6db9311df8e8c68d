"""Fields sliced from protobuf wire bytes agree with the protobuf decoder; damaged bytes give None."""

from __future__ import annotations

import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from mimic_core.io.pbwire import compressed_image, length_fields


def _image(data: bytes, fmt: str = "jpeg", frame_id: str = "camera") -> bytes:
    msg = CompressedImage(data=data, format=fmt, frame_id=frame_id)
    msg.timestamp.seconds, msg.timestamp.nanos = 1_767_225_600, 50_000_000
    return msg.SerializeToString()


@pytest.mark.parametrize("data", [b"", b"\xff\xd8" + bytes(range(256)) * 40 + b"\xff\xd9"])
def test_compressed_image_matches_the_decoder(data):
    wire = _image(data, "png")
    fmt, view = compressed_image(memoryview(wire))
    decoded = CompressedImage.FromString(wire)
    assert fmt == decoded.format == "png"
    assert bytes(view) == decoded.data == data
    assert isinstance(view, memoryview) and (view.obj is wire or not data)  # a view into the message, no copy


def test_fields_of_every_wire_type_are_skipped():
    # field 1 varint, field 5 fixed64, field 6 fixed32, then field 2 bytes
    wire = b"\x08\x96\x01" + b"\x29" + bytes(8) + b"\x35" + bytes(4) + b"\x12\x03abc"
    assert {k: bytes(v) for k, v in length_fields(memoryview(wire), (2,)).items()} == {2: b"abc"}


@pytest.mark.parametrize("cut", [1, 3, 10])
def test_damaged_wire_bytes_give_none(cut):
    wire = _image(b"x" * 100)
    assert compressed_image(memoryview(wire[:-cut])) is None  # a length past the end
    assert compressed_image(memoryview(b"\x0b" + wire)) is None  # a group (wire type 3)
    assert compressed_image(memoryview(b"\x1a\x02\xff\xfe")) is None  # a format that is not UTF-8
