"""Atomic outputs: the one helper (``mimic_core.io.atomic``) and the writers built on it."""

import numpy as np
import polars as pl
import pytest

from mimic_core.io.atomic import TEMP_PREFIX, AtomicPath, atomic_write, is_temp_path, temp_path_for


def _leftovers(folder):
    return [p.name for p in folder.rglob("*") if is_temp_path(p)]


def test_complete_write_appears_under_the_target_name(tmp_path):
    out = tmp_path / "new" / "sub" / "data.bin"
    with atomic_write(out) as tmp:
        assert tmp.parent == out.parent and not tmp.exists() and not out.exists()
        tmp.write_bytes(b"hello")
        assert not out.exists()  # nothing under the final name until the block ends
    assert out.read_bytes() == b"hello" and not _leftovers(tmp_path)


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    out = tmp_path / "data.bin"
    out.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="boom"), atomic_write(out) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("boom")
    assert out.read_bytes() == b"old" and not _leftovers(tmp_path)


def test_temporary_name_is_hidden_unique_and_keeps_the_suffix(tmp_path):
    a, b = temp_path_for(tmp_path / "catalog.parquet"), temp_path_for(tmp_path / "catalog.parquet")
    assert a != b
    for t in (a, b):
        assert t.name.startswith(TEMP_PREFIX) and t.name.endswith("-catalog.parquet") and t.suffix == ".parquet"
        assert is_temp_path(t)
    assert not is_temp_path(tmp_path / "catalog.parquet")


def test_commit_and_discard_by_hand(tmp_path):
    ap = AtomicPath(tmp_path / "x.txt")
    ap.tmp.write_text("a")
    assert ap.commit() == tmp_path / "x.txt" and (tmp_path / "x.txt").read_text() == "a"
    ap2 = AtomicPath(tmp_path / "y.txt")
    ap2.tmp.write_text("b")
    ap2.discard()
    assert not (tmp_path / "y.txt").exists() and not _leftovers(tmp_path)


def test_parquet_and_npz_writers_pick_nothing_up_from_the_temporary_name(tmp_path):
    with atomic_write(tmp_path / "t.parquet") as tmp:
        pl.DataFrame({"a": [1, 2]}).write_parquet(tmp)
    assert pl.read_parquet(tmp_path / "t.parquet")["a"].to_list() == [1, 2]
    from mimic_core.expansion.dataset import write_npz_atomic

    write_npz_atomic(tmp_path / "s" / "x.npz", {"a": np.arange(3)})
    with np.load(tmp_path / "s" / "x.npz") as z:
        assert z["a"].tolist() == [0, 1, 2]
    assert not _leftovers(tmp_path)


def test_log_writer_is_atomic(tmp_path):
    from mimic_core.io.writer import LogWriter

    path = tmp_path / "log.mcap"
    with pytest.raises(ValueError), LogWriter(path) as w:
        w.write_odometry(1, 0.0, 0.0, 0.0, 0.0, 0.0)
        assert not path.exists() and len(_leftovers(tmp_path)) == 1
        raise ValueError("stop")
    assert not path.exists() and not _leftovers(tmp_path)
    with LogWriter(path) as w:
        w.write_odometry(1, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert path.read_bytes().startswith(b"\x89MCAP0\r\n") and not _leftovers(tmp_path)


def test_figures_are_written_in_the_format_of_their_suffix(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mimic_viz.figures import save_figure

    for suffix, magic in ((".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")):
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        save_figure(fig, tmp_path / f"f{suffix}")
        assert (tmp_path / f"f{suffix}").read_bytes().startswith(magic)
    assert not _leftovers(tmp_path)


def test_conventions_doc_says_what_the_writers_do(tmp_path, monkeypatch):
    """docs/conventions.md names the temporary files this module makes, and lists no output as written directly
    (the audit pictures of `mimic audit --dump` go through atomic_write too)."""
    from pathlib import Path
    from types import SimpleNamespace

    from mimic_core.expansion import audit

    root = Path(__file__).resolve().parents[2]
    doc = (root / "docs" / "conventions.md").read_text()
    section = " ".join(doc.split("## Outputs: atomic writes and re-runs", 1)[1].split("\n## ", 1)[0].split())
    assert f"`{TEMP_PREFIX}<random>-<name>`" in section
    assert "written directly" not in section and "| audit pictures (`mimic audit --dump`) |" in section
    written = []

    def recording_atomic_write(path, *a, **k):
        written.append(Path(path).name)
        return atomic_write(path, *a, **k)

    monkeypatch.setattr(audit, "atomic_write", recording_atomic_write)
    img = np.zeros((4, 6, 3), np.uint8)
    view = SimpleNamespace(image=img, hole=np.zeros((4, 6), bool), unfilled=np.zeros((4, 6), bool))
    audit._dump_frame(tmp_path / "log_w00_f00001", img, view, img)
    assert sorted(written) == sorted(p.name for p in tmp_path.iterdir()) and len(written) == 6
