"""Expanded training samples on disk: one ``.npz`` per (window, variant) plus a parquet index.

Layout of ``OUT``::

    OUT/index.parquet             one row per planned sample (status ok / skipped / failed)
    OUT/samples/<log>/<id>.npz    the sample (see SAMPLE_KEYS)
    OUT/manifests/<log>.jsonl     rows as they are made (what a re-run resumes from)

A variant is one lateral amplitude ``alpha`` (signed metres; 0 = the
recorded window) with one relighting style (``none`` = unlit); a window whose
path cannot take ``alpha`` is shifted by the largest amplitude it can take
(``alpha_used`` in the index and the meta). A sample's arrays, as
:func:`load_sample` gives them (every array in the file is plain numpy, no
pickle):

- ``images`` (T_h, H, W, 3) uint8: the history views (re-rendered, relit);
  in the file as JPEG, ``images_jpeg`` (B,) uint8 (the frames' JPEG files one
  after the other) and ``images_jpeg_offsets`` (T_h + 1,) int64 (frame i is
  bytes offsets[i]:offsets[i + 1]), as the logs store their camera frames
  (``ExpandConfig.jpeg_quality = None`` stores the raw array instead);
- ``hole`` (T_h, H, W) bool: pixels with no source point (filled or not);
  ``unfilled`` (T_h, H, W) bool: still empty after filling (black);
- ``future`` (T, 3) float32: label x, y, yaw in the (shifted) current ego
  frame, 5 Hz; ``future_smoothed`` (T, 3): the same after the curation's
  constant-speed smoothing of the whole shifted window;
- ``history`` (T_h, 3) float32: the shifted history poses in that frame;
- ``goal`` (3,) float32: (d, cos phi, sin phi) of the catalog's goal in that frame;
- ``speed`` (T_h,) float32 m/s; ``frames`` (T_h,) int64 camera frames; ``t_ns`` (M,) int64;
- ``poses`` / ``recorded`` (M, 3) float64: world x, y, yaw, shifted / recorded;
- ``lateral``, ``longitudinal`` (M,) m, ``yaw_offset`` (M,) rad: the perturbation;
- ``camera`` (16,) float32: fx, fy, cx, cy, k1, k2, k3, k4 of the output-size
  camera, then the mount x, y, z, roll, pitch, yaw, and 0, 0;
- ``meta``: a JSON string with every parameter (alpha, profile, style, ...).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import polars as pl

from mimic_core.curation.catalog import catalog_log_roots, scan_catalog
from mimic_core.curation.smoothing import smooth_window
from mimic_core.errors import ConfigError, MimicError
from mimic_core.expansion.errors import WindowSkipped
from mimic_core.expansion.perturb import PROFILES, PerturbConfig, in_frame
from mimic_core.expansion.relight import RelightConfig, Relighting, get_style
from mimic_core.expansion.synth import SynthConfig, WindowSynth
from mimic_core.geometry import Camera, CameraMount
from mimic_core.io import open_log
from mimic_core.io.atomic import atomic_write
from mimic_core.io.discover import key_slug, resolve_log_keys
from mimic_core.parallel import Backend, map_logs

SAMPLE_KEYS = (
    "images",
    "hole",
    "unfilled",
    "future",
    "future_smoothed",
    "history",
    "goal",
    "speed",
    "frames",
    "t_ns",
    "poses",
    "recorded",
    "lateral",
    "longitudinal",
    "yaw_offset",
    "camera",
    "meta",
)
INDEX_COLUMNS = (
    "id",
    "log",
    "t_ns",
    "frame",
    "alpha",
    "alpha_used",
    "profile",
    "longitudinal",
    "style",
    "status",
    "reason",
    "path",
    "hole_fraction",
    "unfilled_fraction",
    "split",
    "behavior",
    "weight",
)
#: skip reasons that say the window itself is unusable (not that the shift does not fit it): coverage
#: is counted over the other windows
UNUSABLE_REASONS = ("incomplete", "parked", "heading_corrupt", "against_travel")


@dataclass(frozen=True)
class ExpandConfig:
    """What ``mimic expand`` makes.

    alphas: lateral amplitudes, metres (+ left; 0 = recorded); styles:
    relighting styles (``none`` = unlit); profile: ``sin`` or
    ``raised_cosine``; every: take every Nth eligible catalog sample;
    split: only this split (None: all); limit_amplitude, min_alpha: see
    :class:`~mimic_core.expansion.perturb.PerturbConfig` (``limit``,
    ``min_alpha``); jpeg_quality: the history views stored as JPEG of this
    quality (None: raw arrays).
    """

    alphas: tuple[float, ...] = (-0.5, 0.5)
    styles: tuple[str, ...] = ("none",)
    profile: str = "sin"
    longitudinal: float = 0.0
    min_speed_mps: float = 0.2
    max_yaw_offset_deg: float = 20.0
    every: int = 1
    split: str | None = None
    limit_amplitude: bool = True
    min_alpha: float = 0.1
    jpeg_quality: int | None = 92
    synth: SynthConfig = field(default_factory=SynthConfig)
    relight: RelightConfig = field(default_factory=RelightConfig)

    def __post_init__(self) -> None:
        if not self.alphas:
            raise ConfigError("ExpandConfig: alphas must not be empty")
        for a in self.alphas:
            PerturbConfig(alpha=float(a))
        if self.profile not in PROFILES:
            raise ConfigError(f"ExpandConfig: profile must be one of {PROFILES}, got {self.profile!r}")
        for s in self.styles:
            get_style(s)
        if not isinstance(self.every, int) or self.every < 1:
            raise ConfigError(f"ExpandConfig: every must be an integer >= 1, got {self.every!r}")
        if self.jpeg_quality is not None and not (isinstance(self.jpeg_quality, int) and 1 <= self.jpeg_quality <= 100):
            raise ConfigError(
                f"ExpandConfig: jpeg_quality must be an integer in [1, 100] or None, got {self.jpeg_quality!r}"
            )
        self.perturb_config(self.alphas[0])  # validates min_alpha and the rest

    def perturb_config(self, alpha: float) -> PerturbConfig:
        return PerturbConfig(
            alpha=float(alpha),
            profile=self.profile,
            longitudinal=self.longitudinal,
            min_speed_mps=self.min_speed_mps,
            max_yaw_offset_deg=self.max_yaw_offset_deg,
            limit=self.limit_amplitude,
            min_alpha=self.min_alpha,
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["synth"]["curation"] = self.synth.curation.to_dict()
        return d


def variant_name(alpha: float, profile: str, style: str) -> str:
    return f"a{alpha:+.2f}_{profile}_{style.replace(':', '')}"


def sample_id(log_name: str, t_ns: int, alpha: float, profile: str, style: str) -> str:
    """The id of one corrective sample of the log keyed ``log_name`` (its :func:`key_slug`, time, variant)."""
    return f"{key_slug(log_name)}_{int(t_ns)}_{variant_name(alpha, profile, style)}"


_VARIANT = re.compile(r"_a([+-]\d+\.\d{2})_(" + "|".join(PROFILES) + r")_([^_]+)$")


def parse_variant(sample_id_: str) -> tuple[float, str, str] | None:
    """(alpha m, profile, style) of a corrective sample's id (:func:`sample_id`), or None for a regular one."""
    m = _VARIANT.search(str(sample_id_))
    return None if m is None else (float(m.group(1)), m.group(2), m.group(3))


def camera_vector(camera: Camera, mount: CameraMount) -> np.ndarray:
    d = [getattr(camera, n, 0.0) for n in ("k1", "k2", "k3", "k4")]
    m = mount.to_dict()
    return np.array(
        [
            camera.fx,
            camera.fy,
            camera.cx,
            camera.cy,
            *d,
            m["x"],
            m["y"],
            m["z"],
            m["roll"],
            m["pitch"],
            m["yaw"],
            0.0,
            0.0,
        ],
        np.float32,
    )


def write_npz_atomic(path: Path, arrays: dict) -> None:
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)


def encode_images(images: np.ndarray, quality: int) -> dict[str, np.ndarray]:
    """(T, H, W, 3) uint8 RGB -> ``images_jpeg`` (B,) uint8 and ``images_jpeg_offsets`` (T + 1,) int64."""
    parts = []
    for im in images:
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(im, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        if not ok:
            raise MimicError(f"cannot encode a {im.shape} view as JPEG")
        parts.append(buf.reshape(-1))
    offsets = np.zeros(len(parts) + 1, np.int64)
    offsets[1:] = np.cumsum([len(p) for p in parts])
    data = np.concatenate(parts) if parts else np.zeros(0, np.uint8)
    return {"images_jpeg": data, "images_jpeg_offsets": offsets}


def decode_images(data: np.ndarray, offsets: np.ndarray, where: object = "sample") -> np.ndarray:
    """The inverse of :func:`encode_images`: (T, H, W, 3) uint8 RGB."""
    out = []
    for a, b in itertools.pairwise(offsets):
        im = cv2.imdecode(data[int(a) : int(b)], cv2.IMREAD_COLOR_RGB)
        if im is None:
            raise MimicError(f"{where}: a history view's JPEG bytes do not decode")
        out.append(im)
    if not out:
        raise MimicError(f"{where}: no history views")
    return np.stack(out)


def write_sample(path: Path, arrays: dict, jpeg_quality: int | None) -> None:
    """One sample's arrays (as :func:`expand_window` gives them) to ``path``, the views as JPEG unless None."""
    if jpeg_quality is not None:
        arrays = {k: v for k, v in arrays.items() if k != "images"} | encode_images(arrays["images"], jpeg_quality)
    write_npz_atomic(path, arrays)


def _goal(row: dict, origin: np.ndarray) -> np.ndarray:
    gx, gy = row.get("goal_x"), row.get("goal_y")
    if gx is None or gy is None or not (math.isfinite(gx) and math.isfinite(gy)):
        return np.array([0.0, 1.0, 0.0], np.float32)
    g = in_frame(np.array([[gx, gy, 0.0]]), origin)[0]
    d = float(math.hypot(g[0], g[1]))
    phi = math.atan2(g[1], g[0])
    return np.array([d, math.cos(phi) if d > 1e-6 else 1.0, math.sin(phi) if d > 1e-6 else 0.0], np.float32)


def expand_window(
    synth: WindowSynth, row: dict, cfg: ExpandConfig, relighting: Relighting | None = None
) -> list[tuple[dict, dict]]:
    """All variants of one catalog row: a list of (index row, arrays) (arrays empty for skipped variants).

    relighting: built from ``cfg.relight`` when not given (pass one to reuse it over windows).
    """
    out: list[tuple[dict, dict]] = []
    t_ns = int(row["t_ns"])
    relighting = relighting or Relighting(cfg.relight)
    cam_vec = camera_vector(synth.target_camera, synth.mount)
    for alpha in cfg.alphas:
        pcfg = cfg.perturb_config(alpha)
        base = {
            "log": row["log"],
            "t_ns": t_ns,
            "frame": int(row.get("frame", -1)),
            "alpha": float(alpha),
            "alpha_used": None,
            "profile": cfg.profile,
            "longitudinal": float(cfg.longitudinal),
            "split": row.get("split"),
            "behavior": row.get("behavior"),
            "weight": float(row.get("weight") or 0.0),
        }
        try:
            p = synth.perturb(t_ns, pcfg)
        except WindowSkipped as e:
            for style in cfg.styles:
                out.append(
                    (
                        {
                            **base,
                            "id": sample_id(row["log"], t_ns, alpha, cfg.profile, style),
                            "style": style,
                            "status": "skipped",
                            "reason": e.reason,
                        },
                        {},
                    )
                )
            continue
        base["alpha_used"] = float(p.alpha)
        sw = synth.render_history(p)
        fut = p.label()
        sm = smooth_window(p.poses[:, 0], p.poses[:, 1], p.poses[:, 2])
        fut_s = in_frame(sm[p.current + 1 :], sm[p.current])
        hole = np.stack([v.hole for v in sw.views])
        unfilled = np.stack([v.unfilled for v in sw.views])
        for style in cfg.styles:
            imgs = np.stack([relighting(v.image, style, semantic=v.semantic, depth=v.depth) for v in sw.views])
            meta = {
                **base,
                "style": style,
                "perturb": pcfg.to_dict(),
                "relight": asdict(cfg.relight),
                "size": list(cfg.synth.size),
                "depth": getattr(synth.provider, "name", "custom"),
                "fuse": list(cfg.synth.fuse),
                "camera": synth.target_camera.to_dict(),
                "mount": synth.mount.to_dict(),
                "longitudinal_used": float(p.longitudinal_amp),
                "start_phase": float(p.start_phase),
            }
            arrays = {
                "images": imgs,
                "hole": hole,
                "unfilled": unfilled,
                "future": fut.astype(np.float32),
                "future_smoothed": fut_s.astype(np.float32),
                "history": p.history().astype(np.float32),
                "goal": _goal(row, p.poses[p.current]),
                "speed": synth.window(t_ns).speed[: p.current + 1].astype(np.float32),
                "frames": sw.frames.astype(np.int64),
                "t_ns": np.asarray(p.t_ns, np.int64),
                "poses": p.poses,
                "recorded": p.recorded,
                "lateral": p.lateral,
                "longitudinal": p.longitudinal,
                "yaw_offset": p.yaw_offset,
                "camera": cam_vec,
                "meta": np.array(json.dumps(meta, default=str)),
            }
            idx = {
                **base,
                "id": sample_id(row["log"], t_ns, alpha, cfg.profile, style),
                "style": style,
                "status": "ok",
                "reason": None,
                "hole_fraction": float(hole.mean()),
                "unfilled_fraction": float(unfilled.mean()),
            }
            out.append((idx, arrays))
    return out


def _read_manifest(path: Path) -> list[dict]:
    rows = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                continue  # a line cut by an interruption
    return rows


def _expand_log(args) -> tuple[str, list[dict], list[tuple[int, str]]]:
    """Worker: every row of one log; returns (log, index rows, failures)."""
    log_path, rows, cfg, out, name = args

    out = Path(out)
    man = out / "manifests" / f"{key_slug(name)}.jsonl"
    done = {r["id"]: r for r in _read_manifest(man)}
    results: list[dict] = []
    failures: list[tuple[int, str]] = []
    try:
        # the camera the log's samples were curated from (the catalog's camera; None: the log's default one)
        log = open_log(log_path, camera=next((r["camera"] for r in rows if r.get("camera")), None))
    except MimicError as e:
        return name, [], [(int(r["t_ns"]), str(e)) for r in rows]
    with log:
        synth = None
        relighting = Relighting(cfg.relight)
        man.parent.mkdir(parents=True, exist_ok=True)
        with open(man, "a") as mf:
            for row in rows:
                ids = [sample_id(name, row["t_ns"], a, cfg.profile, s) for a in cfg.alphas for s in cfg.styles]
                prev = [done.get(i) for i in ids]
                if all(
                    r is not None
                    and (r["status"] == "skipped" or (r["status"] == "ok" and (out / r["path"]).is_file()))
                    for r in prev
                ):
                    results.extend(r for r in prev if r is not None)  # all are
                    continue
                try:
                    if synth is None:
                        synth = WindowSynth(log, cfg.synth)
                    made = expand_window(synth, row, cfg, relighting)
                except Exception as e:  # noqa: BLE001 - one window's failure is reported, the rest go on
                    msg = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                    if not isinstance(e, MimicError):
                        msg += " | " + traceback.format_exc(limit=-1).strip().splitlines()[-1]
                    failures.append((int(row["t_ns"]), msg))
                    for i, a, s in [
                        (sample_id(name, row["t_ns"], a, cfg.profile, s), a, s) for a in cfg.alphas for s in cfg.styles
                    ]:
                        results.append(
                            {
                                "id": i,
                                "log": name,
                                "t_ns": int(row["t_ns"]),
                                "frame": int(row.get("frame", -1)),
                                "alpha": float(a),
                                "alpha_used": None,
                                "profile": cfg.profile,
                                "longitudinal": cfg.longitudinal,
                                "style": s,
                                "status": "failed",
                                "reason": msg,
                                "split": row.get("split"),
                                "behavior": row.get("behavior"),
                                "weight": float(row.get("weight") or 0.0),
                            }
                        )
                    continue
                for idx, arrays in made:
                    if idx["status"] == "ok":
                        rel = Path("samples") / key_slug(name) / f"{idx['id']}.npz"
                        write_sample(out / rel, arrays, cfg.jpeg_quality)
                        idx["path"] = str(rel)
                    mf.write(json.dumps(idx, default=str) + "\n")
                    mf.flush()
                    results.append(idx)
    return name, results, failures


@dataclass
class ExpandResult:
    """index: the index parquet; ok, skipped: samples; failed: (log, t_ns, error); reasons: skip reason -> count.

    coverage: ok samples over the samples whose window is usable (not skipped for one of
    UNUSABLE_REASONS, nor failed), NaN if none; amplitudes: :func:`amplitude_summary`.
    """

    index: Path
    ok: int
    skipped: int
    failed: list[tuple[str, int, str]]
    reasons: dict[str, int]
    coverage: float = math.nan
    amplitudes: dict = field(default_factory=dict)


def coverage(rows: list[dict]) -> float:
    """ok rows over the rows neither failed nor skipped for an unusable window (NaN if there are none)."""
    usable = [
        r for r in rows if r["status"] == "ok" or (r["status"] == "skipped" and r["reason"] not in UNUSABLE_REASONS)
    ]
    return sum(r["status"] == "ok" for r in usable) / len(usable) if usable else math.nan


def amplitude_summary(rows: list[dict]) -> dict:
    """The amplitudes the ok rows used: per asked alpha, ``{"full": n, "limited": n, "min_m", "median_m"}``
    (|alpha_used| over the limited ones; None when none were limited)."""
    out: dict = {}
    for r in rows:
        if r["status"] != "ok":
            continue
        a, used = float(r["alpha"]), r.get("alpha_used")
        used = a if used is None else float(used)
        d = out.setdefault(f"{a:+.2f}", {"full": 0, "limited": 0, "_lim": []})
        if abs(used) < abs(a) - 1e-6:
            d["limited"] += 1
            d["_lim"].append(abs(used))
        else:
            d["full"] += 1
    for d in out.values():
        lim = d.pop("_lim")
        d["min_m"] = round(float(min(lim)), 3) if lim else None
        d["median_m"] = round(float(np.median(lim)), 3) if lim else None
    return out


def eligible_rows(catalog: str | os.PathLike[str] | pl.DataFrame | pl.LazyFrame, cfg: ExpandConfig) -> pl.DataFrame:
    """Catalog rows worth expanding: kept, full window, no abnormal sample in it (and the split asked)."""
    lf = scan_catalog(catalog) if not isinstance(catalog, (pl.DataFrame, pl.LazyFrame)) else catalog.lazy()
    lf = lf.filter(pl.col("keep") & pl.col("full_window") & ~pl.col("window_abnormal"))
    if cfg.split is not None:
        lf = lf.filter(pl.col("split") == cfg.split)
    df = lf.sort(["log", "t_ns"]).collect()
    if cfg.every > 1:
        df = df.with_row_index("_i").filter(pl.col("_i") % cfg.every == 0).drop("_i")
    return df


def find_log_paths(names: Iterable[str], roots: Iterable[str | os.PathLike]) -> dict[str, Path]:
    """Catalog log keys -> paths under ``roots`` (:func:`~mimic_core.io.discover.resolve_log_keys`)."""
    return resolve_log_keys(names, roots)


def expand(
    catalog: str | os.PathLike[str] | pl.DataFrame | pl.LazyFrame,
    out: str | os.PathLike[str],
    cfg: ExpandConfig | None = None,
    *,
    logs: Iterable[str | os.PathLike] | None = None,
    workers: int = 1,
    limit: int | None = None,
    progress: Callable[[str, int], None] | None = None,
    backend: str | Backend | None = None,
) -> ExpandResult:
    """Expand a catalog into ``out`` (resumable; atomic outputs; per-window failures reported and skipped).

    logs: where to find the catalog's logs (default: where they were curated from, then the catalog's folder);
    backend: where the per-log work runs (:func:`~mimic_core.parallel.map_logs`; e.g. ``ray``);
    progress(log name, windows done in it) after each log.
    """
    cfg = cfg or ExpandConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = eligible_rows(catalog, cfg)
    if limit is not None:
        rows = rows.head(int(limit))
    if logs:
        roots: list[str | os.PathLike] = list(logs)
    elif isinstance(catalog, (pl.DataFrame, pl.LazyFrame)):
        raise ConfigError("expand: a catalog given as a table needs logs= (where to find its logs)")
    else:
        roots = list(catalog_log_roots(catalog))
    paths = find_log_paths(rows["log"].unique().to_list(), roots)
    failed: list[tuple[str, int, str]] = []
    tasks = []
    for key, grp in rows.group_by("log", maintain_order=True):
        name = str(key[0]) if isinstance(key, tuple) else str(key)
        if name not in paths:
            failed.append((name, -1, f"log not found under {', '.join(map(str, roots))}"))
            continue
        tasks.append((str(paths[name]), grp.to_dicts(), cfg, str(out), name))
    all_rows: list[dict] = []

    def collect(res):
        name, rws, fails = res
        all_rows.extend(rws)
        failed.extend((name, t, m) for t, m in fails)
        if progress is not None:
            progress(name, len({r["t_ns"] for r in rws}))

    for o in map_logs(_expand_log, tasks, workers, name=lambda task: str(task[0]), backend=backend):
        if o.error is None:
            collect(o.value)
        else:  # the log's worker failed outside any one window
            name = o.item[4]
            failed.append((name, -1, o.error))
            if progress is not None:
                progress(name, 0)
    index = write_index(out, all_rows)
    ok = sum(r["status"] == "ok" for r in all_rows)
    reasons: dict[str, int] = {}
    for r in all_rows:
        if r["status"] == "skipped":
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    return ExpandResult(
        index,
        ok,
        sum(r["status"] == "skipped" for r in all_rows),
        failed,
        reasons,
        coverage(all_rows),
        amplitude_summary(all_rows),
    )


def write_index(out: Path, rows: list[dict]) -> Path:
    """The index parquet (atomically), one row per sample id (the latest).

    Rows of earlier runs that this run did not redo (another ``--limit``,
    ``--split`` or set of logs) are kept: the index always covers every
    sample in ``out``.
    """
    by_id = {r["id"]: r for r in rows}
    cols = {c: [r.get(c) for r in by_id.values()] for c in INDEX_COLUMNS}
    schema = {
        "id": pl.Utf8,
        "log": pl.Utf8,
        "t_ns": pl.Int64,
        "frame": pl.Int64,
        "alpha": pl.Float64,
        "alpha_used": pl.Float64,
        "profile": pl.Utf8,
        "longitudinal": pl.Float64,
        "style": pl.Utf8,
        "status": pl.Utf8,
        "reason": pl.Utf8,
        "path": pl.Utf8,
        "hole_fraction": pl.Float64,
        "unfilled_fraction": pl.Float64,
        "split": pl.Utf8,
        "behavior": pl.Utf8,
        "weight": pl.Float64,
    }
    df = pl.DataFrame(cols, schema=schema)
    path = out / "index.parquet"
    if path.is_file():
        try:
            earlier = pl.read_parquet(path)
            if "alpha_used" not in earlier.columns:  # an index written before amplitudes were limited
                earlier = earlier.with_columns(
                    pl.when(pl.col("status") == "ok").then(pl.col("alpha")).otherwise(None).alias("alpha_used")
                )
            earlier = earlier.select(list(schema)).cast(schema)
        except Exception:  # noqa: BLE001 - an unreadable old index is rebuilt from this run
            earlier = None
        if earlier is not None:
            df = pl.concat([earlier.filter(~pl.col("id").is_in(list(by_id))), df])
    df = df.sort(["log", "t_ns", "alpha", "style"])
    with atomic_write(path) as tmp:
        df.write_parquet(tmp)
    return path


def load_sample(path: str | os.PathLike[str], views: bool = True) -> dict:
    """One sample as a dict of arrays (SAMPLE_KEYS; JPEG views decoded to ``images``, ``meta`` to a dict).

    ``views=False`` reads everything but the views (``n_views`` says how many there are), e.g. when their
    backbone features are cached.
    """
    with np.load(path, allow_pickle=False) as z:  # raw views (older samples) cost no decoding: always read
        d = {k: z[k] for k in z.files if views or k != "images_jpeg"}
    if "images_jpeg_offsets" in d:
        offsets = d.pop("images_jpeg_offsets")
        d["n_views"] = len(offsets) - 1
        if views:
            d["images"] = decode_images(d.pop("images_jpeg"), offsets, where=path)
    else:
        d["n_views"] = int(d["images"].shape[0])
    d["meta"] = json.loads(str(d["meta"]))
    return d


__all__ = [
    "ExpandConfig",
    "ExpandResult",
    "INDEX_COLUMNS",
    "SAMPLE_KEYS",
    "UNUSABLE_REASONS",
    "amplitude_summary",
    "camera_vector",
    "coverage",
    "decode_images",
    "eligible_rows",
    "encode_images",
    "expand",
    "expand_window",
    "find_log_paths",
    "load_sample",
    "parse_variant",
    "sample_id",
    "write_index",
    "write_sample",
]
