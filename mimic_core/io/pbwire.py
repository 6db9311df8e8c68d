"""Length-delimited fields read straight from protobuf wire bytes, without decoding the message.

For the camera stream of Foxglove-protobuf logs: a ``foxglove.CompressedImage``
is a timestamp, a frame id, the JPEG bytes and their format, and passing the
JPEG through needs only the last two. Walking the wire format hands them out
as views into the decompressed chunk, where decoding would copy every frame
into a message object first.
"""

from __future__ import annotations

#: foxglove.CompressedImage: field numbers of ``data`` (bytes) and ``format`` (string).
COMPRESSED_IMAGE_DATA, COMPRESSED_IMAGE_FORMAT = 2, 3

#: protobuf wire types
VARINT, I64, LEN, I32 = 0, 1, 2, 5


def read_varint(buf: bytes | memoryview, pos: int, end: int) -> tuple[int, int]:
    """(value, position after it) of the varint at ``pos``; ValueError if it does not end before ``end``."""
    value = shift = 0
    while pos < end:
        b = buf[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, pos
        shift += 7
        if shift > 63:
            break
    raise ValueError("bad varint")


def length_fields(buf: memoryview, wanted: tuple[int, ...]) -> dict[int, memoryview] | None:
    """The last occurrence of each length-delimited field numbered in ``wanted``, as views into ``buf``
    (a 1-D byte memoryview); None when the bytes are not a well-formed protobuf message."""
    out: dict[int, memoryview] = {}
    pos, end = 0, len(buf)
    try:
        while pos < end:
            key = buf[pos]  # a one-byte key (field numbers below 16) without the varint call
            if key < 0x80:
                pos += 1
            else:
                key, pos = read_varint(buf, pos, end)
            number, kind = key >> 3, key & 7
            if kind == LEN:
                n, pos = read_varint(buf, pos, end)
                if pos + n > end:
                    return None
                if number in wanted:
                    out[number] = buf[pos : pos + n]
                pos += n
            elif kind == VARINT:
                _, pos = read_varint(buf, pos, end)
            elif kind == I64:
                pos += 8
            elif kind == I32:
                pos += 4
            else:  # groups (deprecated) or damage
                return None
            if number == 0 or pos > end:
                return None
    except ValueError:
        return None
    return out


def compressed_image(buf: memoryview) -> tuple[str, memoryview] | None:
    """(format, data) of a protobuf ``foxglove.CompressedImage``, data a view into ``buf``; None if malformed."""
    fields = length_fields(buf, (COMPRESSED_IMAGE_DATA, COMPRESSED_IMAGE_FORMAT))
    if fields is None:
        return None
    fmt = fields.get(COMPRESSED_IMAGE_FORMAT)
    try:
        text = bytes(fmt).decode() if fmt is not None else ""
    except UnicodeDecodeError:
        return None
    return text, fields.get(COMPRESSED_IMAGE_DATA, memoryview(b""))
