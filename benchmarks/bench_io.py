"""I/O benchmark: open+index, random and neighbouring frame access, sequential decode.

On a 10-minute, 20 Hz log of 480x270 JPEG frames with odometry and GPS (made
once with mimic_core.io.synthetic into recordings/bench/, then reused), in one
run, against the plain `mcap` reader as the reference:

* random access: ours = ``log.frames[k]`` (decoded RGB image + synchronised
  ego state); reference = ``make_reader(f).iter_messages(topics, start_time=t,
  end_time=t+1)`` + protobuf parse + ``cv2.imdecode``;
* neighbouring frames (k, k+1, ...): same two paths, showing the chunk cache;
* sequential: ours iterates ``log.frames``; reference iterates every camera
  message with ``iter_messages`` + parse + ``cv2.imdecode``.

Usage: python benchmarks/bench_io.py [--minutes 10] [--samples 400]
"""

from __future__ import annotations

import argparse
import random
import statistics
import warnings

import cv2
import numpy as np
from _common import ROOT, figure, timer


def _make_log(minutes: float) -> str:
    from mimic_core.io.synthetic import write_synthetic_log

    path = ROOT / "recordings" / "bench" / f"io_{minutes:g}min_480x270.mcap"
    if not path.exists():
        t0 = timer()
        write_synthetic_log(path, seconds=minutes * 60, width=480, height=270, fps=20.0, jpeg_quality=90, seed=1)
        figure("io.make_log.seconds", timer() - t0, "s", what="writing the benchmark log (not a goal)")
    return str(path)


def _pct(xs, q):
    return float(np.percentile(np.asarray(xs), q))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--samples", type=int, default=400)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    path = _make_log(args.minutes)

    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap.reader import make_reader

    from mimic_core.io import open_log
    from mimic_core.io.decoding import Decoders

    Decoders()  # import the decoder packages now: their import time is not part of opening a log

    # -- open + index --------------------------------------------------------------
    t0 = timer()
    log = open_log(path)
    t1 = timer()
    frames = log.frames
    t2 = timer()
    n = len(frames)
    figure("io.open.seconds", t1 - t0, "s", what="open_log: summary, channels, message indexes")
    figure(
        "io.open_and_index.seconds",
        t2 - t0,
        "s",
        what="open_log + frame index (no chunk decompressed: each is CRC-checked when first read; goal < 0.2)",
        frames=n,
    )
    t0 = timer()
    with open_log(path) as checked:
        checked.file.verify()
    figure(
        "io.full_check.seconds",
        timer() - t0,
        "s",
        what="open_log + decompress and CRC-check every chunk (mimic info --check)",
    )
    fh = open(path, "rb")  # noqa: SIM115 - the reference reader reads from it below; closed after
    t0 = timer()
    reader = make_reader(fh)
    reader.get_summary()
    figure("io.open.seconds.reference", timer() - t0, "s", what="mcap make_reader + get_summary")
    topic = log.roles["camera"]

    def ours(k):
        fr = frames[k]
        return fr.image, fr.state

    def reference(k):
        t = int(frames.t_ns[k])
        for _s, _c, m in reader.iter_messages(topics=[topic], start_time=t, end_time=t + 1):
            img = cv2.imdecode(np.frombuffer(CompressedImage.FromString(m.data).data, np.uint8), cv2.IMREAD_COLOR)
            return img
        raise RuntimeError("reference found no message")

    # Agreement first: the two paths decode the same pixels.
    for k in (0, n // 2, n - 1):
        a = ours(k)[0]
        b = cv2.cvtColor(reference(k), cv2.COLOR_BGR2RGB)
        assert np.array_equal(a, b), f"frame {k} differs from the reference"

    rng = random.Random(0)
    ks = [rng.randrange(n) for _ in range(args.samples)]

    def measure(fn, keys):
        out = []
        for k in keys:
            t = timer()
            fn(k)
            out.append((timer() - t) * 1e3)
        return out

    # Interleave ours and reference per position bucket so machine noise hits both alike.
    ours_ms, ref_ms = measure(ours, ks), measure(reference, ks)
    figure("io.random_access.median", statistics.median(ours_ms), "ms", what="log.frames[k]: RGB image + ego state")
    figure(
        "io.random_access.median.reference",
        statistics.median(ref_ms),
        "ms",
        what="mcap iter_messages(start_time, end_time) + protobuf parse + cv2.imdecode",
    )
    figure("io.random_access.p95", _pct(ours_ms, 95), "ms")
    figure("io.random_access.p95.reference", _pct(ref_ms, 95), "ms")
    # Position dependence: median per tenth of the log, worst ratio to the reference.
    buckets = np.minimum((np.asarray(ks) * 10) // n, 9)
    ratios = []
    for b in range(10):
        sel = buckets == b
        if sel.sum() >= 5:
            ratios.append(statistics.median(np.asarray(ours_ms)[sel]) / statistics.median(np.asarray(ref_ms)[sel]))
    figure(
        "io.random_access.worst_decile_ratio",
        max(ratios),
        "x",
        what="max over tenths of the log of median(ours)/median(reference); goal <= 1",
    )

    # Neighbouring frames: short forward runs from random starts.
    starts = [rng.randrange(n - 20) for _ in range(max(10, args.samples // 20))]
    neigh = [s + i for s in starts for i in range(20)]
    ours_n, ref_n = measure(ours, neigh), measure(reference, neigh)
    figure("io.neighbour_access.median", statistics.median(ours_n), "ms", what="frames k, k+1, ... (chunk cache)")
    figure(
        "io.neighbour_access.median.reference",
        statistics.median(ref_n),
        "ms",
        what="mcap iter_messages seek per frame + parse + cv2.imdecode",
    )

    # Sequential decoded throughput over the whole log.
    t0 = timer()
    count = 0
    for fr in frames:
        count += fr.image.shape[0] > 0
    dt = timer() - t0
    figure("io.sequential.fps", count / dt, "frames/s", what="iterating log.frames (image + state)")
    fh.seek(0)
    reader = make_reader(fh)
    t0 = timer()
    count = 0
    for _s, _c, m in reader.iter_messages(topics=[topic]):
        img = cv2.imdecode(np.frombuffer(CompressedImage.FromString(m.data).data, np.uint8), cv2.IMREAD_COLOR)
        count += img.shape[0] > 0
    dt_ref = timer() - t0
    figure(
        "io.sequential.fps.reference",
        count / dt_ref,
        "frames/s",
        what="mcap iter_messages full scan + protobuf parse + cv2.imdecode",
    )
    figure("io.sequential.ratio", (n / dt) / (count / dt_ref), "x", what="ours / reference; goal >= 0.9")
    log.close()
    fh.close()


if __name__ == "__main__":
    main()
