"""Reading the policy's anchors file: the heads as arrays, found in a run or checkpoint folder, one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
from safetensors.numpy import save_file

from mimic_core.eval.anchors_file import ANCHORS_FILE, AnchorsFileError, find_anchors, read_anchors
from mimic_core.eval.contract import HEAD_STEPS

META = {"format": "mimic-anchors", "horizons": "[5, 10, 20, 40]", "k": "4"}


def _anchors(k: int = 4) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {h: rng.normal(size=(k, HEAD_STEPS[h], 3)).astype(np.float32) for h in ("I", "S", "M", "L")}


def _write(path, tensors=None, metadata=META):
    tensors = _anchors() if tensors is None else tensors
    counts = {f"{h}.count": np.arange(len(a), dtype=np.int64) for h, a in tensors.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    save_file({**tensors, **counts}, str(path), metadata=metadata)
    return path


def test_reads_every_head_as_written(tmp_path):
    want = _anchors()
    got = read_anchors(_write(tmp_path / ANCHORS_FILE, want))
    assert list(got) == ["I", "S", "M", "L"]
    for h in want:
        assert got[h].dtype == np.float32 and got[h].shape == (4, HEAD_STEPS[h], 3)
        np.testing.assert_array_equal(got[h], want[h])


def test_a_run_or_checkpoint_folder_is_searched(tmp_path):
    run = tmp_path / "run"
    ckpt = _write(run / "checkpoints" / "step_000400" / ANCHORS_FILE)
    assert find_anchors(run) == ckpt  # the only checkpoint
    newer = _write(run / "checkpoints" / "step_000800" / ANCHORS_FILE)
    with pytest.raises(AnchorsFileError, match="2 checkpoints and no checkpoints/latest"):
        find_anchors(run)
    (run / "checkpoints" / "latest").write_text("step_000800\n")
    assert find_anchors(run) == newer
    assert find_anchors(run / "checkpoints" / "step_000400") == ckpt  # a checkpoint folder
    top = _write(run / ANCHORS_FILE)
    assert find_anchors(run) == top  # the run's own anchors first
    assert set(read_anchors(run)) == {"I", "S", "M", "L"}


@pytest.mark.parametrize(
    "problem, make, message",
    [
        ("missing", lambda p: p / "nothing.safetensors", "no such file or directory"),
        ("empty folder", lambda p: p, f"no {ANCHORS_FILE} here"),
        (
            "not safetensors",
            lambda p: (p / "a.safetensors").write_bytes(b"not a file") and p / "a.safetensors",
            "not a safetensors anchors file",
        ),
        (
            "a head missing",
            lambda p: _write(p / "a.safetensors", {h: a for h, a in _anchors().items() if h != "M"}),
            r"lacks head\(s\) M",
        ),
        (
            "wrong steps",
            lambda p: _write(p / "a.safetensors", {**_anchors(), "S": np.zeros((4, 9, 3), np.float32)}),
            r"head S has shape \(4, 9, 3\), expected \(K, 10, 3\)",
        ),
        (
            "NaN",
            lambda p: _write(p / "a.safetensors", {**_anchors(), "L": np.full((4, 40, 3), np.nan, np.float32)}),
            "head L has NaN",
        ),
        (
            "different K",
            lambda p: _write(p / "a.safetensors", {**_anchors(), "I": np.zeros((3, 5, 3), np.float32)}),
            r"different numbers of anchors \[3, 4\]",
        ),
        (
            "another format",
            lambda p: _write(p / "a.safetensors", metadata={"format": "mimic-policy"}),
            "metadata format is 'mimic-policy'",
        ),
    ],
)
def test_a_bad_file_is_one_line_naming_it(tmp_path, problem, make, message):
    path = make(tmp_path)
    with pytest.raises(AnchorsFileError, match=message) as e:
        read_anchors(path)
    text = str(e.value)
    assert text.startswith(f"{path}: ") and "\n" not in text, text
