"""One ``log_<layer>(rec, excerpt, opts)`` function per layer of a recording.

Each function writes its entities (see :mod:`.entities`) into the Rerun
recording ``rec`` for the :class:`~mimic_viz.excerpt.LogExcerpt` ``excerpt``
and returns the number of rows it sent (0: nothing to show, e.g. no depth
topic). Static data (calibration, mounting, paths, class tables) is logged
once with ``static=True``; everything over time goes column-wise through
``rec.send_columns`` on both timelines (:mod:`.timeline`). Each layer is
declared, with its needs, entities and views, by one record in
:mod:`.registry`; the expansion's function lives in :mod:`.expansion`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import rerun as rr

from mimic_core.io import adapters
from mimic_core.io.frames import frame_rate_hz
from mimic_core.io.futures import ego_to_world
from mimic_core.io.pbwire import compressed_image
from mimic_viz import style
from mimic_viz.excerpt import (
    FUTURE_MARKS_S,
    FUTURE_STEP_S,
    LogExcerpt,
    project_ego_ground,
    true_runs,
    world_to_ego_xy,
)
from mimic_viz.rerun import entities
from mimic_viz.rerun.timeline import set_time, time_columns
from mimic_viz.rerun.video import H264Encoder, resolve_video
from mimic_viz.style import RERUN, label_color


@dataclass(frozen=True)
class LayerOptions:
    """Knobs of the heavier layers.

    cloud_every: a point cloud every N camera frames; cloud_stride: every Nth
    pixel in each direction; cloud_max_m: points farther than this are dropped;
    aux_every: depth and semantic images every N frames (None: about
    :data:`AUX_HZ`, whatever the camera's rate); depth_stride: depth keeps every
    Nth pixel in each direction; video: the camera as ``"h264"`` (a
    VideoStream, :mod:`.video`) or ``"jpeg"`` (the stored frames passed
    through); None: h264 where PyAV is installed (:func:`~.video.resolve_video`).
    """

    cloud_every: int = 10
    cloud_stride: int = 4
    cloud_max_m: float = 30.0
    aux_every: int | None = None
    depth_stride: int = 2
    video: str | None = None


#: Depth and semantics by default: at the policy's 5 Hz, not the camera's 20. A person scrubbing reads
#: depth as a coloured picture of what is near, in a view a quarter of the camera's; at 20 Hz and full size
#: it was more than half of a recording (28 of 53 MB for 30 s at 480x270), at 5 Hz and half size it is
#: 1.8 MB. Every frame and every pixel: ``--aux-every 1 --depth-stride 1``.
AUX_HZ = 5.0


def aux_step(excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """Frames between depth (and semantic) images: ``opts.aux_every``, or the camera's rate / AUX_HZ."""
    if opts.aux_every is not None:
        return max(1, int(opts.aux_every))
    return max(1, int(round(_camera_fps(excerpt) / AUX_HZ)))


#: Encoded frames per send_columns call: at most IMAGE_BATCH frames and about IMAGE_BATCH_BYTES of payload.
#: Rerun's file writer spends about twice the CPU on chunks of 3 MB as on chunks of 1 MB (measured with 50 kB
#: JPEGs: batches of 64 against 16 to 32), and it is the slowest stage of a recording of the camera.
IMAGE_BATCH = 64
IMAGE_BATCH_BYTES = 1 << 20

#: Radius of the ring on the ground around the robot (m). Rerun's 3-D eye, tracking it, orbits at
#: 1.5 times the ring's bounding sphere (about 2.1 radii), which frames the robot, its path and its future.
EGO_RING_RADIUS_M = 5.0


def blob_column(blobs: list):
    """Encoded payloads (JPEG, PNG; bytes or memoryviews) as one Arrow list<uint8> array of Rerun's Blob type,
    built in one copy.

    Rerun's own conversion of a list of bytes makes an Arrow array per item and concatenates them, which
    costs more than reading the log."""
    import pyarrow as pa

    sizes = np.fromiter(map(len, blobs), np.int64, len(blobs))
    offsets = np.zeros(len(blobs) + 1, np.int32)
    np.cumsum(sizes, out=offsets[1:])
    values = pa.array(np.frombuffer(b"".join(blobs), np.uint8))
    return pa.ListArray.from_arrays(pa.array(offsets), values, type=rr.components.BlobBatch._ARROW_DATATYPE)


def _quat_xyzw_yaw(yaw: np.ndarray) -> np.ndarray:
    h = np.asarray(yaw, np.float64) / 2.0
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=-1)


# -- camera -------------------------------------------------------------------------------


def _camera_payloads(excerpt: LogExcerpt, frames=None, numbers: np.ndarray | None = None):
    """(log time ns, media type, encoded bytes) of every camera frame in the excerpt, in one sequential pass;
    None as the last item when the camera holds raw images (the caller falls back to decoding frames).
    ``frames``, ``numbers``: another camera's frame index and the numbers of its frames in the excerpt."""
    frames = excerpt.frames if frames is None else frames
    numbers = excerpt.frame_numbers if numbers is None else numbers
    ch = frames.channel
    lo, hi = int(numbers[0]), int(numbers[-1]) + 1
    media = None
    # Foxglove protobuf: the JPEG is sliced out of the wire bytes, never decoded into a message (no copies).
    wire = ch.message_encoding == "protobuf" and ch.schema_name == "foxglove.CompressedImage"
    for m in excerpt.log.file.iter_messages([ch.id], int(frames.t_ns[lo]), int(frames.t_ns[hi - 1]) + 1, view=wire):
        fields = compressed_image(m.data) if wire else None
        if fields is None:  # another encoding, or damaged wire bytes: the decoder says what is wrong
            msg = excerpt.log.decode(ch, bytes(m.data))
            if msg is None:
                continue
            kind, *payload = adapters.image_payload(ch.schema_name, msg)
            if kind != "compressed":
                yield None
                return
            fields = payload[0], payload[1]
        if media is None:
            media = "image/png" if "png" in (fields[0] or "").lower() else "image/jpeg"
        yield m.log_time, media, fields[1]


def log_image(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """The camera stream: as H.264 (``opts.video == "h264"``, :func:`log_video`) or passed through as stored
    (JPEG bytes, no decoding or re-encoding).

    One sequential pass over the camera channel; sent in batches of at most
    ``IMAGE_BATCH`` frames and about ``IMAGE_BATCH_BYTES`` so Rerun writes while the log is still being read.
    """
    if not excerpt.has_camera or not len(excerpt.frame_numbers):
        return 0
    if resolve_video(opts.video) == "h264":
        return log_video(rec, excerpt)
    blobs: list[bytes] = []
    times: list[int] = []
    media = None
    n = size = 0

    def flush() -> None:
        rec.send_columns(
            entities.IMAGE,
            indexes=time_columns(excerpt, np.asarray(times, np.int64)),
            columns=rr.EncodedImage.columns(blob=blob_column(blobs), media_type=[media] * len(blobs)),
        )
        blobs.clear()
        times.clear()

    for item in _camera_payloads(excerpt):
        if item is None:
            return _log_raw_images(rec, excerpt)
        t, media, data = item
        blobs.append(data)
        times.append(t)
        n += 1
        size += len(data)
        if len(blobs) >= IMAGE_BATCH or size >= IMAGE_BATCH_BYTES:
            flush()
            size = 0
    if blobs:
        flush()
    return n


def _decoded_frames(excerpt: LogExcerpt):
    """(log time ns, RGB (H, W, 3) uint8) of every camera frame: the stored JPEG/PNG decoded, or raw frames."""
    import cv2

    for item in _camera_payloads(excerpt):
        if item is None:  # raw images: read frame by frame
            for i, k in enumerate(excerpt.frame_numbers):
                yield int(excerpt.frame_t_ns[i]), excerpt.frames.image(int(k))
            return
        t, _media, data = item
        rgb = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)
        if rgb is not None:  # a frame that does not decode is left out of the video (the JPEG path keeps it)
            yield t, rgb


def log_video(rec, excerpt: LogExcerpt) -> int:
    """The camera as an H.264 ``VideoStream`` (:mod:`.video`): each frame decoded and re-encoded, a keyframe
    every 2 s; one sample per frame at the frame's log time, sent in batches of ``IMAGE_BATCH``."""
    rec.log(entities.IMAGE, rr.VideoStream(codec=rr.VideoCodec.H264), static=True)
    fps = _camera_fps(excerpt)
    encoder = None
    samples: list[bytes] = []
    times: list[int] = []
    n = 0

    def flush() -> None:
        rec.send_columns(
            entities.IMAGE,
            indexes=time_columns(excerpt, np.asarray(times, np.int64)),
            columns=rr.VideoStream.columns(sample=blob_column(samples)),  # the viewer finds the keyframes
        )
        samples.clear()
        times.clear()

    for t, rgb in _decoded_frames(excerpt):
        if encoder is None:
            encoder = H264Encoder(rgb.shape[1], rgb.shape[0], fps)
        for packet in encoder.encode(rgb):  # zero latency: this frame's packet
            samples.append(packet.data)
            times.append(t)
            n += 1
        if len(samples) >= IMAGE_BATCH:
            flush()
    if encoder is not None:
        for packet in encoder.flush():  # none with zero latency; stamped with the last frame's time
            samples.append(packet.data)
            times.append(t)
    if samples:
        flush()
    return n


def _camera_fps(excerpt: LogExcerpt) -> float:
    """The camera's frame rate over the excerpt's frames (20 Hz with fewer than two)."""
    return frame_rate_hz(excerpt.frame_t_ns, 20.0)


def _log_raw_images(rec, excerpt: LogExcerpt) -> int:
    """Fallback for logs whose camera topic holds raw images."""
    n = 0
    for i, k in enumerate(excerpt.frame_numbers):
        set_time(rec, excerpt, int(excerpt.frame_t_ns[i]), int(k))
        rec.log(entities.IMAGE, rr.Image(excerpt.frames.image(int(k))))
        n += 1
    return n


#: zlib level of the 16-bit PNG depth frames. On the simulator's 480x270 depth a frame takes 59 kB at level 1,
#: 50 kB at 3 (one raw 16UC1 frame zstd-compressed alone: 120 kB); 3 keeps a recording of the default layers
#: under its log's size (the log's zstd chunks also gain from neighbouring frames).
DEPTH_PNG_LEVEL = 3


def depth_png(depth_m: np.ndarray) -> bytes:
    """Metric depth (H, W) float metres (0 or NaN: unknown) as a 16-bit single-channel PNG of millimetres
    (lossless to the log's 16UC1; depths past 65.535 m saturate)."""
    import cv2

    mm = np.clip(np.nan_to_num(depth_m, nan=0.0) * 1000.0, 0, 65535).astype(np.uint16)
    ok, buf = cv2.imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, DEPTH_PNG_LEVEL])
    if not ok:  # pragma: no cover - cv2 encodes any uint16 image
        raise ValueError("depth frame does not encode as PNG")
    return buf.tobytes()


def log_depth(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """Metric depth every :func:`aux_step` frames at 1 / ``opts.depth_stride`` of the camera's size, as
    16-bit PNG millimetres (rr.EncodedDepthImage; raw depth would make the recording larger than the log).
    Frames are encoded on two threads (cv2 releases the GIL) while the next are read, and sent in batches
    of ``IMAGE_BATCH``."""
    if not excerpt.has_camera or excerpt.log.role_channel("depth") is None:
        return 0

    rec.log(entities.DEPTH, rr.EncodedDepthImage.from_fields(colormap="turbo"), static=True)
    n = 0
    pending: list[tuple[int, object]] = []

    def flush() -> None:
        sel = np.asarray([i for i, _ in pending])
        blobs = [f.result() for _, f in pending]
        rec.send_columns(
            entities.DEPTH,
            indexes=time_columns(excerpt, excerpt.frame_t_ns[sel], excerpt.frame_numbers[sel]),
            columns=rr.EncodedDepthImage.columns(blob=blob_column(blobs), media_type=["image/png"] * len(blobs)),
        )
        pending.clear()

    with ThreadPoolExecutor(max_workers=2) as pool:
        stride = max(1, int(opts.depth_stride))
        for i in range(0, len(excerpt.frame_numbers), aux_step(excerpt, opts)):
            d = excerpt.frames.depth(int(excerpt.frame_numbers[i]))
            if d is None:
                continue
            # every stride-th pixel (nearest, not averaged: no depth between a kerb and the road behind it)
            pending.append((i, pool.submit(depth_png, d[::stride, ::stride])))
            n += 1
            if len(pending) >= IMAGE_BATCH:
                flush()
        if pending:
            flush()
    return n


def log_semantic(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """Coco semantic classes per frame, with the class table (names, colours) logged once."""
    if not excerpt.has_camera or excerpt.log.role_channel("semantic") is None:
        return 0
    rec.log(
        entities.SEMANTIC,
        rr.AnnotationContext([(i, name, rgb) for i, (name, rgb) in entities.SEMANTIC_CLASSES.items()]),
        static=True,
    )
    n = 0
    for i in range(0, len(excerpt.frame_numbers), aux_step(excerpt, opts)):
        s = excerpt.frames.semantic(int(excerpt.frame_numbers[i]))
        if s is None:
            continue
        set_time(rec, excerpt, int(excerpt.frame_t_ns[i]), int(excerpt.frame_numbers[i]))
        rec.log(entities.SEMANTIC, rr.SegmentationImage(np.ascontiguousarray(s.astype(np.uint8))))
        n += 1
    return n


# -- world ---------------------------------------------------------------------------------


def log_pose(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """Robot pose over time, the robot body, a ring around it and the camera frustum (static), the odometry path."""
    tr = excerpt.trajectory
    idx = excerpt.trajectory_rows
    if not len(idx):
        return 0
    rec.log(entities.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        entities.PATH_ODOMETRY,
        rr.LineStrips3D(
            [np.column_stack([tr.x[idx], tr.y[idx], np.zeros(len(idx))])],
            colors=[style.ODOMETRY.rgb],
            radii=[RERUN.odometry_m],
            labels=["odometry"],
        ),
        static=True,
    )
    rec.log(
        entities.EGO_BODY,
        rr.Boxes3D(
            centers=[[0.0, 0.0, 0.3]], half_sizes=[[0.36, 0.28, 0.3]], colors=[style.EGO.rgb], fill_mode="solid"
        ),
        static=True,
    )
    ring = np.linspace(0.0, 2.0 * np.pi, 73)
    rec.log(
        entities.EGO_RING,
        rr.LineStrips3D(
            [
                np.column_stack(
                    [EGO_RING_RADIUS_M * np.cos(ring), EGO_RING_RADIUS_M * np.sin(ring), np.full(len(ring), 0.01)]
                )
            ],
            colors=[style.EGO_RING.rgb],
            radii=[RERUN.ego_ring_m],
            labels=[f"{EGO_RING_RADIUS_M:g} m"],
        ),
        static=True,
    )
    if excerpt.has_camera:
        log_frustum(rec, entities.EGO_CAMERA, excerpt.camera, excerpt.mount, style.EGO.rgb)
    for rows in _batches(idx):
        rec.send_columns(
            entities.EGO,
            indexes=time_columns(excerpt, tr.t_ns[rows]),
            columns=rr.Transform3D.columns(
                translation=np.column_stack([tr.x[rows], tr.y[rows], np.zeros(len(rows))]),
                quaternion=_quat_xyzw_yaw(tr.yaw[rows]),
            ),
        )
    return len(idx)


def log_frustum(rec, path: str, cam, mount, color) -> None:
    """A camera's mount (Transform3D from the robot) and frustum (Pinhole) at ``path``, static."""
    T = mount.T_ego_cam
    q = T.as_quat()  # wxyz
    rec.log(path, rr.Transform3D(translation=T.translation, quaternion=[q[1], q[2], q[3], q[0]]), static=True)
    # A pinhole with the fisheye's horizontal and vertical field of view draws the frustum.
    half_w = np.radians(cam.fov_deg() / 2.0)
    rays = cam.unproject(np.array([[cam.cx, 0.0]]))
    half_h = float(np.arctan2(abs(rays[0, 1]), rays[0, 2]))
    fx = (cam.width / 2.0) / np.tan(min(half_w, np.radians(80)))
    fy = (cam.height / 2.0) / np.tan(min(half_h, np.radians(80)))
    rec.log(
        path,
        rr.Pinhole(
            focal_length=[fx, fy],
            width=cam.width,
            height=cam.height,
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=0.6,
            color=color,
        ),
        static=True,
    )


def log_cameras(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """The log's other cameras: each one's mount and frustum under the robot and its frames in the frustum
    (:data:`~.entities.EGO_CAMERAS`), stamped with the frame shown at their times. JPEG passed through."""
    log = excerpt.log
    n = 0
    for name in log.other_cameras:
        path = entities.camera_entity(name)
        log_frustum(rec, path, log.camera_of(name), log.mount_of(name), style.CAMERAS.rgb)
        frames = log.frames_of(name)
        numbers = frames.indices_between(excerpt.start_ns, excerpt.end_ns)
        if not len(numbers):
            continue
        blobs: list[bytes] = []
        times: list[int] = []
        media = None
        for item in _camera_payloads(excerpt, frames, numbers):
            if item is None:  # raw images: decoded one by one
                for k in numbers:
                    set_time(rec, excerpt, int(frames.t_ns[int(k)]))
                    rec.log(f"{path}/image", rr.Image(frames.image(int(k))))
                    n += 1
                blobs.clear()
                break
            t, media, data = item
            blobs.append(data)
            times.append(t)
            if len(blobs) >= IMAGE_BATCH:
                _send_images(rec, excerpt, f"{path}/image", blobs, times, media)
                n += len(times)
                blobs, times = [], []
        if blobs:
            _send_images(rec, excerpt, f"{path}/image", blobs, times, media)
            n += len(times)
    return n


def _send_images(rec, excerpt: LogExcerpt, path: str, blobs: list, times: list, media) -> None:
    rec.send_columns(
        path,
        indexes=time_columns(excerpt, np.asarray(times, np.int64)),
        columns=rr.EncodedImage.columns(blob=blob_column(blobs), media_type=[media] * len(blobs)),
    )


#: Rows of a time series (pose, GPS, speed) per send_columns call: what Rerun converts at once stays a
#: batch's (an hour at 20 Hz is 72,000 rows), not the log's
SERIES_BATCH = 6000


def _batches(rows: np.ndarray):
    """``rows`` in pieces of at most :data:`SERIES_BATCH`."""
    for lo in range(0, len(rows), SERIES_BATCH):
        yield rows[lo : lo + SERIES_BATCH]


def log_gps(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """GPS (local ENU, as the reader interpolates it onto the pose times) as a path and a moving point,
    and its disagreement with odometry. No extra pass over the log: the trajectory already holds it."""
    tr = excerpt.trajectory
    idx = excerpt.trajectory_rows
    if not len(idx):
        return 0
    ok = idx[tr.gps_valid[idx] & np.isfinite(tr.gps_e[idx])]
    if not len(ok):
        return 0
    rec.log(entities.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    ge, gn = tr.gps_e[ok], tr.gps_n[ok]
    strips = [
        np.column_stack([ge[a:b], gn[a:b], np.full(b - a, 0.02)])
        for a, b in true_runs(np.diff(ok, prepend=ok[0]) <= 1)
        if b - a >= 2
    ]
    rec.log(
        entities.PATH_GPS,
        rr.LineStrips3D(
            strips,
            colors=[style.GPS.rgb] * len(strips),
            radii=[RERUN.gps_path_m] * len(strips),
            labels=["GPS"] * len(strips),
        ),
        static=True,
    )
    rec.log(entities.GPS_ERROR, rr.SeriesLines(colors=[style.GPS.rgb], names=["|GPS - odometry| (m)"]), static=True)
    for rows in _batches(ok):
        idxc = time_columns(excerpt, tr.t_ns[rows])
        e, n = tr.gps_e[rows], tr.gps_n[rows]
        rec.send_columns(
            entities.GPS_FIX,
            indexes=idxc,
            columns=rr.Points3D.columns(
                positions=np.column_stack([e, n, np.full(len(rows), 0.05)]),
                colors=np.tile(style.GPS.rgb, (len(rows), 1)),
                radii=np.full(len(rows), RERUN.gps_fix_m),
            ),
        )
        err = np.hypot(tr.x[rows] - e, tr.y[rows] - n)
        rec.send_columns(entities.GPS_ERROR, indexes=idxc, columns=rr.Scalars.columns(scalars=err))
    return 2 * len(ok)


#: Frames whose futures the future layer makes and sends at once (a minute at 20 Hz, some 3 MB)
FUTURE_BATCH = 1200


def log_future(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """The ground-truth future (8 s) of every frame: a line in 3-D and projected into the fisheye.

    Made and sent :data:`FUTURE_BATCH` frames at a time, so its memory is a batch's, whatever the log's
    length."""
    if not excerpt.has_camera or not len(excerpt.frame_numbers):
        return 0
    F = len(excerpt.frame_numbers)
    sent: set[str] = set()
    for lo in range(0, F, FUTURE_BATCH):
        _log_future_block(rec, excerpt, excerpt.futures_block(lo, min(F, lo + FUTURE_BATCH)), sent)
    return F


def _log_future_block(rec, excerpt: LogExcerpt, block, sent: set[str]) -> None:
    """One block's futures; ``sent``: the image entities sent before (a block with nothing in view sends
    its empty rows to them, so an earlier block's lines do not stay on its frames)."""
    xy, valid, uv, seen = block.xy, block.valid, block.uv, block.seen
    n = len(block)
    rows = slice(block.lo, block.lo + n)
    strips3, strips2, marks, mark_lengths, strip2_lengths = [], [], [], [], []
    mark_idx = np.array([int(round(m / FUTURE_STEP_S)) for m in FUTURE_MARKS_S])
    mark_idx = mark_idx[mark_idx < xy.shape[1]]
    for i in range(n):
        k = int(valid[i].sum())
        strips3.append(np.column_stack([xy[i, :k], np.full(k, 0.03)]))
        pieces = [uv[i, a:b] for a, b in true_runs(seen[i]) if b - a >= 2]
        strips2.extend(pieces)
        strip2_lengths.append(len(pieces))
        ok = seen[i, mark_idx]
        marks.append(uv[i, mark_idx][ok])
        mark_lengths.append(int(ok.sum()))
    idx = time_columns(excerpt, excerpt.frame_t_ns[rows], excerpt.frame_numbers[rows])
    rec.send_columns(
        entities.FUTURE,
        indexes=idx,
        columns=rr.LineStrips3D.columns(
            strips=strips3, colors=np.tile(style.TRUTH.rgb, (n, 1)), radii=np.full(n, RERUN.future_m)
        ),
    )
    if strips2 or entities.IMAGE_FUTURE in sent:
        sent.add(entities.IMAGE_FUTURE)
        cols = rr.LineStrips2D.columns(
            strips=strips2,
            colors=np.tile(style.TRUTH.rgb, (len(strips2), 1)),
            radii=np.full(len(strips2), RERUN.future_px),
        )
        rec.send_columns(entities.IMAGE_FUTURE, indexes=idx, columns=cols.partition(strip2_lengths))
    allm = np.concatenate(marks) if any(mark_lengths) else np.zeros((0, 2))
    if len(allm) or entities.IMAGE_FUTURE_MARKS in sent:
        sent.add(entities.IMAGE_FUTURE_MARKS)
        lbl = [f"{m:g}s" for i in range(n) for m, o in zip(FUTURE_MARKS_S, seen[i, mark_idx]) if o]
        rec.send_columns(
            entities.IMAGE_FUTURE_MARKS,
            indexes=idx,
            columns=rr.Points2D.columns(
                positions=allm,
                colors=np.tile(style.TRUTH.rgb, (len(allm), 1)),
                radii=np.full(len(allm), RERUN.future_mark_px),
                labels=lbl,
            ).partition(mark_lengths),
        )


#: Point clouds per send_columns call: the cloud layer holds at most this many at once, whatever the log's length.
CLOUD_BATCH = 32


def log_cloud(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """The frame's coloured point cloud from metric depth, in the world frame, every few frames; sent
    :data:`CLOUD_BATCH` clouds at a time."""
    if not excerpt.has_camera or excerpt.log.role_channel("depth") is None or not len(excerpt.frame_numbers):
        return 0
    from mimic_core.expansion.cloud import depth_points

    cam, stride = excerpt.camera, max(1, opts.cloud_stride)
    vv, uu = np.mgrid[stride // 2 : cam.height : stride, stride // 2 : cam.width : stride]  # the middle of each block
    pixels = (vv * cam.width + uu).ravel()
    T_ego_cam = excerpt.mount.T_ego_cam
    st = excerpt.frame_states
    pos, col, lengths, sel = [], [], [], []
    n = 0

    def flush() -> None:
        rows = np.asarray(sel)
        radii = np.full(sum(lengths), RERUN.cloud_point_m, np.float32)
        rec.send_columns(
            entities.CLOUD,
            indexes=time_columns(excerpt, excerpt.frame_t_ns[rows], excerpt.frame_numbers[rows]),
            columns=rr.Points3D.columns(
                positions=np.concatenate(pos), colors=np.concatenate(col), radii=radii
            ).partition(lengths),
        )
        for part in (pos, col, lengths, sel):
            part.clear()

    for i in range(0, len(excerpt.frame_numbers), max(1, opts.cloud_every)):
        k = int(excerpt.frame_numbers[i])
        d = excerpt.frames.depth(k)
        if d is None:
            continue
        p_cam, kept = depth_points(d, cam, pixels, max_m=opts.cloud_max_m)
        p_ego = T_ego_cam.apply(p_cam)
        p_w = np.column_stack([ego_to_world(p_ego[:, :2], st["x"][i], st["y"][i], st["yaw"][i]), p_ego[:, 2]])
        try:
            rgb = excerpt.frames.image(k)[kept // cam.width, kept % cam.width]
        except Exception:  # noqa: BLE001 - a frame that does not decode gets a flat colour
            rgb = np.tile(np.array(style.UNDECODED_POINT.rgb, np.uint8), (len(kept), 1))
        pos.append(p_w.astype(np.float32))
        col.append(rgb)
        lengths.append(len(p_w))
        sel.append(i)
        n += 1
        if len(sel) >= CLOUD_BATCH:
            flush()
    if sel:
        flush()
    return n


def log_goal(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """The catalog's goal point of each sample: in the world and projected into the image."""
    cat = excerpt.catalog
    if cat is None or not len(cat):
        return 0
    import polars as pl

    cat = cat.filter(pl.col("goal_x").is_not_null() & pl.col("goal_y").is_not_null())
    if not len(cat):
        return 0
    t = cat["t_ns"].to_numpy().astype(np.int64)
    gx, gy = cat["goal_x"].to_numpy().astype(float), cat["goal_y"].to_numpy().astype(float)
    frame = excerpt.frame_number_at(t)
    rec.send_columns(
        entities.GOAL,
        indexes=time_columns(excerpt, t, frame),
        columns=rr.Points3D.columns(
            positions=np.column_stack([gx, gy, np.full(len(t), 0.1)]),
            colors=np.tile(style.GOAL.rgb, (len(t), 1)),
            radii=np.full(len(t), RERUN.goal_m),
            labels=["goal"] * len(t),
        ),
    )
    if excerpt.has_camera:
        st = excerpt.trajectory.states_at(t)
        ego = world_to_ego_xy(np.column_stack([gx, gy])[:, None, :], st["x"], st["y"], st["yaw"])
        uv, ok = project_ego_ground(excerpt.camera, excerpt.mount, ego)
        lengths = ok[:, 0].astype(int)
        pts = uv[ok[:, 0], 0]
        rec.send_columns(
            entities.IMAGE_GOAL,
            indexes=time_columns(excerpt, t, frame),
            columns=rr.Points2D.columns(
                positions=pts,
                colors=np.tile(style.GOAL.rgb, (len(pts), 1)),
                radii=np.full(len(pts), RERUN.goal_px),
                labels=["goal"] * len(pts),
            ).partition(lengths),
        )
    return len(t)


def log_map(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """The GPS track on a map (WGS84): needs map tiles from the internet in the viewer."""
    tr = excerpt.trajectory
    idx = excerpt.trajectory_rows
    ok = idx[tr.gps_valid[idx] & np.isfinite(tr.lat[idx])]
    if not len(ok):
        return 0
    rec.log(
        entities.MAP_PATH,
        rr.GeoLineStrings(
            lat_lon=[np.column_stack([tr.lat[ok], tr.lon[ok]])],
            colors=[style.GPS.rgb],
            radii=rr.Radius.ui_points(RERUN.map_path_ui),
        ),
        static=True,
    )
    rec.send_columns(
        entities.MAP_EGO,
        indexes=time_columns(excerpt, tr.t_ns[ok]),
        columns=rr.GeoPoints.columns(
            positions=np.column_stack([tr.lat[ok], tr.lon[ok]]), colors=np.tile(style.EGO.rgb, (len(ok), 1))
        ),
    )
    return len(ok)


# -- time series and labels ---------------------------------------------------------------------


def log_series(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """Speed (m/s) and yaw rate (rad/s) of every pose sample."""
    tr = excerpt.trajectory
    idx = excerpt.trajectory_rows
    if not len(idx):
        return 0
    rec.log(entities.SPEED, rr.SeriesLines(colors=[style.ODOMETRY.rgb], names=["speed (m/s)"]), static=True)
    rec.log(entities.YAW_RATE, rr.SeriesLines(colors=[style.YAW_RATE.rgb], names=["yaw rate (rad/s)"]), static=True)
    for rows in _batches(idx):
        idxc = time_columns(excerpt, tr.t_ns[rows])
        rec.send_columns(entities.SPEED, indexes=idxc, columns=rr.Scalars.columns(scalars=tr.v[rows]))
        rec.send_columns(entities.YAW_RATE, indexes=idxc, columns=rr.Scalars.columns(scalars=tr.w[rows]))
    return 2 * len(idx)


def _changes(values: list) -> np.ndarray:
    """Indices where a sequence of labels changes (the first always counts)."""
    keep = [0] if values else []
    keep += [i for i in range(1, len(values)) if values[i] != values[i - 1]]
    return np.asarray(keep, np.int64)


def _state_lane(rec, excerpt: LogExcerpt, path: str, t_ns: np.ndarray, values: list[str], colors: dict) -> int:
    if not len(values):
        return 0
    names = list(dict.fromkeys(list(colors) + sorted(set(values) - set(colors))))
    rec.log(
        path, rr.StateConfiguration(values=names, colors=[label_color(colors, v).rgba() for v in names]), static=True
    )
    ch = _changes(values)
    rec.send_columns(
        path, indexes=time_columns(excerpt, t_ns[ch]), columns=rr.StateChange.columns(state=[values[i] for i in ch])
    )
    return len(ch)


def _label_values(df, col: str, none: str = "normal") -> list[str]:
    return [none if v is None or v == "" else str(v) for v in df[col].to_list()]


def log_labels(rec, excerpt: LogExcerpt, opts: LayerOptions) -> int:
    """Curation labels (behaviour, abnormal kind, kept/dropped) and, on simulated logs, the truth beside them.

    Coloured lanes in a state-timeline view, a text log of every change and of
    every stretch where curation and truth disagree.
    """
    cat = excerpt.catalog
    truth = _truth_lanes(excerpt)
    n = 0
    texts: list[tuple[int, str, str]] = []
    if cat is not None and len(cat):
        t = cat["t_ns"].to_numpy().astype(np.int64)
        beh = _label_values(cat, "behavior", "unknown")
        abn = _abnormal_values(cat)
        keep = ["kept" if k is None or bool(k) else "dropped" for k in cat["keep"].to_list()]
        n += _state_lane(rec, excerpt, entities.CURATED_BEHAVIOR, t, beh, style.BEHAVIOR_COLORS)
        n += _state_lane(rec, excerpt, entities.CURATED_ABNORMAL, t, abn, style.ABNORMAL_COLORS)
        n += _state_lane(rec, excerpt, entities.CURATED_KEEP, t, keep, style.KEEP_COLORS)
        w = cat["weight"].to_list()
        for i in _changes(list(zip(beh, abn, keep))):
            wt = "" if w[i] is None else f", weight {float(w[i]):.2f}"
            texts.append((int(t[i]), "INFO", f"curated: {beh[i]}, {abn[i]}, {keep[i]}{wt}"))
    if truth is not None:
        tt, tb, ta = truth
        n += _state_lane(rec, excerpt, entities.TRUTH_BEHAVIOR, tt, tb, style.BEHAVIOR_COLORS)
        n += _state_lane(rec, excerpt, entities.TRUTH_ABNORMAL, tt, ta, style.ABNORMAL_COLORS)
        if cat is not None and len(cat):
            j = np.clip(np.searchsorted(tt, t), 0, len(tt) - 1)
            jl = np.clip(j - 1, 0, len(tt) - 1)
            j = np.where(np.abs(tt[jl] - t) < np.abs(tt[j] - t), jl, j)
            cb = ["agree" if beh[i] == tb[j[i]] else "disagree" for i in range(len(t))]
            ca = ["agree" if (abn[i] == "normal") == (ta[j[i]] == "normal") else "disagree" for i in range(len(t))]
            n += _state_lane(rec, excerpt, entities.CHECK_BEHAVIOR, t, cb, style.CHECK_COLORS)
            n += _state_lane(rec, excerpt, entities.CHECK_ABNORMAL, t, ca, style.CHECK_COLORS)
            for i in _changes(cb):
                if cb[i] == "disagree":
                    texts.append((int(t[i]), "WARN", f"behaviour: curation says {beh[i]}, truth says {tb[j[i]]}"))
            for i in _changes(ca):
                if ca[i] == "disagree":
                    texts.append((int(t[i]), "WARN", f"abnormal: curation says {abn[i]}, truth says {ta[j[i]]}"))
        else:
            for i in _changes(list(zip(tb, ta))):
                texts.append((int(tt[i]), "INFO", f"truth: {tb[i]}, {ta[i]}"))
    if texts:
        texts.sort(key=lambda x: x[0])
        tx = np.asarray([x[0] for x in texts], np.int64)
        rec.send_columns(
            entities.LABEL_LOG,
            indexes=time_columns(excerpt, tx),
            columns=rr.TextLog.columns(text=[x[2] for x in texts], level=[x[1] for x in texts]),
        )
        n += len(texts)
    return n


def _truth_lanes(excerpt: LogExcerpt) -> tuple[np.ndarray, list[str], list[str]] | None:
    """The truth's times, behaviours and abnormal kinds in range, read a few minutes at a time
    (:meth:`~mimic_viz.excerpt.LogExcerpt.truth_pieces`; an hour's decoded truth is not held whole); None
    without truth. The labels share one string object per value."""
    times: list[np.ndarray] = []
    behavior: list[str] = []
    abnormal: list[str] = []
    names: dict[str, str] = {}
    for df in excerpt.truth_pieces():
        times.append(df["t_ns"].to_numpy().astype(np.int64))
        behavior.extend(names.setdefault(v, v) for v in _label_values(df, "behavior", "unknown"))
        abnormal.extend(names.setdefault(v, v) for v in _abnormal_values(df))
    if not times:
        return None
    return np.concatenate(times), behavior, abnormal


def _abnormal_values(df) -> list[str]:
    kinds = df["abnormal_kind"].to_list()
    flags = df["abnormal"].to_list()
    out = []
    for k, f in zip(kinds, flags):
        if k:
            out.append(str(k))
        elif f:
            out.append("abnormal")
        else:
            out.append("normal")
    return out
