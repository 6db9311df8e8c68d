"""The one semantic class table: ids, names, colours, groups, and the sets the expansion selects by."""

import numpy as np
import pytest

from mimic_core import semantics as sem
from mimic_core.semantics import CLASSES, DYNAMIC_IDS, FOREGROUND_IDS, CocoClass


def test_table_covers_every_coco_id_once_with_its_enum_name():
    assert [c.id for c in CLASSES] == sorted(int(c) for c in CocoClass)
    for c in CLASSES:
        assert type(c.id) is int and CocoClass(c.id).name == c.name
        assert len(c.color) == 3 and all(0 <= v <= 255 for v in c.color)
    assert sem.CLASS_NAMES[20] == "SKY" and sem.CLASS_COLORS[20] == sem.CLASS_BY_ID[20].color


def test_groups_follow_the_name_prefixes():
    assert sem.ids_in("actor") == (2, 3, 4)
    assert sem.ids_in("ground") == (6, 7, 8, 9, 10, 11, 12)
    assert sem.ids_in("sky") == (20,)
    assert sorted(i for g in sem.GROUPS for i in sem.ids_in(g)) == [c.id for c in CLASSES]
    with pytest.raises(ValueError, match="groups are"):
        sem.ids_in("people")


def test_derived_sets_are_what_relighting_and_fusion_used():
    # people, riders, vehicles move on their own; obstacles and foreign objects are also foreground
    assert DYNAMIC_IDS == (2, 3, 4)
    assert sem.GROUND_IDS == (6, 7, 8, 9, 10, 11, 12)
    assert FOREGROUND_IDS == (2, 3, 4, 15, 16)
    assert CocoClass.OBJECT_TRAFFIC_LIGHT not in FOREGROUND_IDS


def test_relighting_and_fusion_select_by_the_table():
    from mimic_core.expansion.cloud import PointCloud, fuse_neighbours
    from mimic_core.expansion.relight import foreground_mask
    from mimic_core.geometry import SE3

    labels = np.array([c.id for c in CLASSES], np.uint8)
    fg = foreground_mask((1, len(labels)), labels[None], feather_px=0)[0] > 0.5
    assert tuple(labels[fg]) == FOREGROUND_IDS
    n = len(labels)
    cloud = PointCloud(np.ones((n, 3), np.float32), np.zeros((n, 3), np.uint8), np.zeros(n, bool), labels)
    fused = fuse_neighbours(SE3.identity(), [(cloud, SE3.identity())])
    assert set(fused.labels.tolist()) == set(labels.tolist()) - set(DYNAMIC_IDS)


def test_viewer_colours_come_from_the_table():
    from mimic_viz.rerun.entities import SEMANTIC_CLASSES

    assert {c.id: (c.name, c.color) for c in CLASSES} == SEMANTIC_CLASSES


def test_bad_group_is_refused():
    with pytest.raises(ValueError, match="unknown group"):
        sem.SemanticClass(99, "X", (0, 0, 0), "people")
