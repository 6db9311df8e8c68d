"""The palette: one definition per colour, in every library's format; no colour defined anywhere else."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import matplotlib.colors
import pytest

import mimic_viz
from mimic_viz import style
from mimic_viz.style import PANEL, TRUTH, Color

PACKAGE = Path(mimic_viz.__file__).parent
HEX = re.compile(r"^#[0-9A-Fa-f]{6}([0-9A-Fa-f]{2})?$")
NAMED = set(matplotlib.colors.CSS4_COLORS) | {"k", "w", "r", "g", "b", "c", "m", "y"}
# Colour arguments that are not colours: layout shares like [3, 2, 2] (small numbers, not all zero).
# The semantic class table is the one other place colours are defined (one colour per class).
ALLOWED = {("rerun/entities.py", "SEMANTIC_CLASSES")}


def test_one_colour_in_every_format():
    assert TRUTH.rgb == (255, 196, 0) and TRUTH.bgr == (0, 196, 255) and TRUTH.hex == "#ffc400"
    assert TRUTH.rgba(0.5) == (255, 196, 0, 128)
    assert TRUTH.mpl == matplotlib.colors.to_rgb("#FFC400")  # matplotlib draws the same float channels
    assert style.INSET_BACKGROUND.mpl_rgba(0.82) == (0.07, 0.08, 0.1, 0.82)
    for c in (style.GOAL, style.ODOMETRY, *style.BEHAVIOR_COLORS.values()):
        assert Color.from_hex(c.hex) == Color.from_rgb(*c.rgb) and Color.from_rgb(*c.rgb).rgb == c.rgb
    with pytest.raises(ValueError, match="#RRGGBB"):
        Color.from_hex("#FFF")


def test_label_colours_fall_back_to_one_grey():
    assert style.label_color(style.BEHAVIOR_COLORS, "turn_left") == style.BEHAVIOR_COLORS["turn_left"]
    assert style.label_color(style.ABNORMAL_COLORS, "unheard_of") is style.UNKNOWN_LABEL
    assert style.label_color(style.ABNORMAL_COLORS, None) is style.UNKNOWN_LABEL


def test_line_widths_scale_with_the_image():
    assert PANEL.over_image(160) == PANEL.over_image_min and PANEL.over_image(520) == 2.0
    assert style.CLIP.over_image(1.0) == 2 and style.CLIP.over_image(3.0) == 6


def _colour_literals(source: str, rel: str) -> list[str]:
    """``"file:line literal"`` for every colour written out in ``source`` (``rel``: its path in mimic_viz)."""
    tree = ast.parse(source)
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and (rel, t.id) in ALLOWED for t in node.targets
        ):
            skip.update(id(n) for n in ast.walk(node.value))
    found = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and HEX.match(node.value):
            found.append(f"{rel}:{node.lineno} {node.value!r}")
        if (
            isinstance(node, ast.keyword)
            and node.arg
            and "color" in node.arg
            and isinstance(node.value, ast.Constant)
            and node.value.value in NAMED
        ):
            found.append(f"{rel}:{node.lineno} {node.arg}={node.value.value!r}")
        if (
            isinstance(node, (ast.Tuple, ast.List))
            and len(node.elts) in (3, 4)
            and all(isinstance(e, ast.Constant) and type(e.value) is int and 0 <= e.value <= 255 for e in node.elts)
        ):
            values = [e.value for e in node.elts]
            if max(values) > 8 or not any(values):
                found.append(f"{rel}:{node.lineno} {ast.unparse(node)}")
    return sorted(found, key=lambda hit: int(hit.split(":")[1].split(" ")[0]))


def test_no_colour_is_defined_outside_the_palette():
    found = [
        hit
        for p in sorted(PACKAGE.rglob("*.py"))
        if p.name != "style.py"
        for hit in _colour_literals(p.read_text(), p.relative_to(PACKAGE).as_posix())
    ]
    assert not found, "colours belong in mimic_viz/style.py: " + "; ".join(found)


def test_the_scan_finds_colour_literals():
    source = 'A = "#FFC400"\nB = (0, 0, 0)\nC = [24, 26, 30]\nD = [3, 2, 2]\nf(color="white")\n'
    assert [h.split(" ", 1)[1] for h in _colour_literals(source, "probe.py")] == [
        "'#FFC400'",
        "(0, 0, 0)",
        "[24, 26, 30]",
        "color='white'",
    ]
    table = "SEMANTIC_CLASSES = {1: ('EGO_OCCLUSION', (60, 60, 60))}\n"
    assert _colour_literals(table, "rerun/entities.py") == [] and _colour_literals(table, "other.py")
