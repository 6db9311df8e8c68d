"""Many protobuf messages of one fixed layout decoded at once into numpy columns (no message objects).

An hour of 20 Hz odometry is 72,000 messages; decoding each into a message object and reading its
fields costs about 10 us apiece in Python, most of ``mimic info``'s time on such a log. But the
messages one writer makes are laid out alike: the same fields in the same order, only the values
differ. So the first message of a batch is walked once (:func:`layout`), which says where each
wanted double lies and which bytes give the message its shape (every field key and length, the
continuation bits of every varint); every message of the same length whose shape bytes are the
same is laid out the same, and its doubles are read for all of them at once with numpy. A message
of another shape gets a layout of its own (a few at most); what is left, or does not walk (damage,
an unexpected wire type), is for the caller to decode the ordinary way.

A spec names what to read: field number -> a double's column name, a nested message's spec, or
``(name, n)`` for a packed ``repeated double`` (columns ``name0`` .. ``name{n-1}``). A double the
message leaves out reads 0.0 (proto3's default), a packed element it leaves out NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

from mimic_core.io.pbwire import I32, I64, LEN, VARINT, read_varint

Spec = dict[int, Union[str, tuple[str, int], "Spec"]]

#: foxglove.Odometry: pose.position, pose.orientation (x, y, z, w), linear_velocity x, y, angular_velocity z
ODOMETRY: Spec = {
    4: {1: {1: "x", 2: "y", 3: "z"}, 2: {1: "qx", 2: "qy", 3: "qz", 4: "qw"}},
    5: {1: "vx", 2: "vy"},
    6: {3: "wz"},
}
#: foxglove.LocationFix: latitude, longitude, altitude and the 3x3 position covariance
LOCATION_FIX: Spec = {1: "lat", 2: "lon", 3: "alt", 4: ("cov", 9)}
#: the specs of the schemas that :func:`decode_columns` reads, by schema name
SPECS: dict[str, Spec] = {"foxglove.Odometry": ODOMETRY, "foxglove.LocationFix": LOCATION_FIX}
#: layouts tried per batch before the rest is left to the caller
MAX_LAYOUTS = 4


class _Unusual(Exception):
    """The message does not walk as the spec expects (damage, another wire type): decode it the ordinary way."""


@dataclass(frozen=True)
class Layout:
    """Where one message's doubles lie (``leaves``: column -> byte offset) and the bytes that give it its
    shape: ``exact`` positions whose bytes must be the same, ``cont`` positions whose continuation bit must."""

    length: int
    exact: np.ndarray
    exact_values: np.ndarray
    cont: np.ndarray
    cont_values: np.ndarray
    leaves: dict[str, int]

    def matches(self, rows: np.ndarray) -> np.ndarray:
        """(n,) bool: which rows of ``rows`` (n, length) uint8 are laid out as this."""
        ok = (rows[:, self.exact] == self.exact_values).all(axis=1)
        if len(self.cont):
            ok &= ((rows[:, self.cont] & 0x80) == self.cont_values).all(axis=1)
        return ok


def _walk(buf: bytes, pos: int, end: int, spec: Spec, exact: list[int], cont: list[int], leaves: dict) -> None:
    seen_packed: set[int] = set()
    while pos < end:
        start = pos
        key, pos = read_varint(buf, pos, end)
        exact.extend(range(start, pos))
        number, kind = key >> 3, key & 7
        want = spec.get(number)
        if number == 0:
            raise _Unusual("field number 0")
        if kind == VARINT:
            start = pos
            _, pos = read_varint(buf, pos, end)
            cont.extend(range(start, pos))
            if want is not None:
                raise _Unusual(f"field {number} is a varint")
        elif kind == I64:
            if isinstance(want, str):
                leaves[want] = pos
            elif want is not None:
                raise _Unusual(f"field {number} is a double")
            pos += 8
        elif kind == I32:
            if want is not None:
                raise _Unusual(f"field {number} is 32-bit")
            pos += 4
        elif kind == LEN:
            start = pos
            n, pos = read_varint(buf, pos, end)
            exact.extend(range(start, pos))
            if pos + n > end:
                raise _Unusual("a field runs past the message")
            if isinstance(want, dict):
                _walk(buf, pos, pos + n, want, exact, cont, leaves)
            elif isinstance(want, tuple):
                if number in seen_packed or n % 8:
                    raise _Unusual(f"packed field {number} repeated or not of doubles")
                seen_packed.add(number)
                name, count = want
                for i in range(min(count, n // 8)):
                    leaves[f"{name}{i}"] = pos + 8 * i
            elif isinstance(want, str):
                raise _Unusual(f"field {number} is length-delimited")
            pos += n
        else:
            raise _Unusual(f"wire type {kind}")
        if pos > end:
            raise _Unusual("a field runs past the message")


def layout(message: bytes, spec: Spec) -> Layout | None:
    """The layout of one message's bytes under ``spec``; None when it does not walk (see :class:`_Unusual`)."""
    exact: list[int] = []
    cont: list[int] = []
    leaves: dict[str, int] = {}
    try:
        _walk(message, 0, len(message), spec, exact, cont, leaves)
    except (_Unusual, ValueError):  # ValueError: a varint that does not end (read_varint)
        return None
    e = np.asarray(exact, np.intp)
    c = np.asarray(cont, np.intp)
    raw = np.frombuffer(message, np.uint8)
    return Layout(len(message), e, raw[e], c, raw[c] & 0x80, leaves)


def columns(spec: Spec) -> list[str]:
    """The column names a spec reads, in order."""
    out: list[str] = []
    for want in spec.values():
        if isinstance(want, str):
            out.append(want)
        elif isinstance(want, tuple):
            out.extend(f"{want[0]}{i}" for i in range(want[1]))
        else:
            out.extend(columns(want))
    return out


def _packed_names(spec: Spec) -> set[str]:
    out: set[str] = set()
    for want in spec.values():
        if isinstance(want, tuple):
            out.update(f"{want[0]}{i}" for i in range(want[1]))
        elif isinstance(want, dict):
            out |= _packed_names(want)
    return out


def decode_columns(messages: list, spec: Spec) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns (each (N,) float64) of ``messages`` (N bytes-like payloads) under ``spec``, and (N,) bool:
    which rows were decoded (the others are for the caller to decode one by one; their values are NaN)."""
    lengths = np.fromiter(map(len, messages), np.int64, len(messages))
    ends = np.cumsum(lengths)
    return decode_spans(b"".join(messages), ends - lengths, ends, spec)


def decode_spans(
    buf: bytes, starts: np.ndarray, ends: np.ndarray, spec: Spec, layouts: dict[int, list[Layout]] | None = None
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """:func:`decode_columns` of the payloads ``buf[starts[i]:ends[i]]`` (e.g. the messages of a chunk).

    ``layouts``: the layouts found so far, by message length, tried first and added to (pass the same dict
    for every chunk of a channel: one writer's messages take a handful of layouts in all)."""
    layouts = {} if layouts is None else layouts
    starts = np.asarray(starts, np.int64)
    lengths = np.asarray(ends, np.int64) - starts
    n = len(starts)
    names = columns(spec)
    packed = _packed_names(spec)
    out = {k: np.full(n, np.nan) for k in names}
    done = np.zeros(n, bool)
    if not n:
        return out, done
    arr = np.frombuffer(buf, np.uint8)
    for length in np.unique(lengths).tolist():
        if length <= 0:
            continue
        idx = np.flatnonzero(lengths == length)
        rows = arr[starts[idx, None] + np.arange(length)]
        left = np.ones(len(idx), bool)
        known = layouts.setdefault(length, [])
        tries = [*known, *([None] * MAX_LAYOUTS)]
        for lay in tries:
            if not left.any():
                break
            if lay is None:
                first = int(np.flatnonzero(left)[0])
                lay = layout(rows[first].tobytes(), spec)
                if lay is None:
                    left[first] = False  # it does not walk: the caller decodes it
                    continue
                if len(known) < 2 * MAX_LAYOUTS:
                    known.append(lay)
            hit = left & lay.matches(rows)
            if not hit.any():
                continue
            sel = idx[hit]
            for name in names:
                off = lay.leaves.get(name)
                if off is None:
                    out[name][sel] = np.nan if name in packed else 0.0
                else:
                    out[name][sel] = rows[hit, off : off + 8].copy().view("<f8")[:, 0]
            done[sel] = True
            left &= ~hit
    return out, done
