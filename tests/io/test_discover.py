"""One rule for which logs a LOG_OR_DIR names (``mimic_core.io.discover.find_logs``), for every command."""

import json
import shutil

import pytest

from mimic_core.errors import LogError
from mimic_core.io.atomic import temp_path_for
from mimic_core.io.discover import find_logs
from mimic_core.io.synthetic import write_synthetic_log


@pytest.fixture(scope="module")
def one_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("one") / "one.mcap"
    write_synthetic_log(path, 0.5, width=32, height=18)
    return path


@pytest.fixture
def tree(tmp_path, one_log):
    """root/{b, a, .hidden}.mcap, notes.txt, <temporary of c.mcap>, sub/{z.mcap, z.companion.mcap, deeper/y.mcap},
    .cache/x.mcap"""
    root = tmp_path / "root"
    for rel in ("b.mcap", "a.mcap", ".hidden.mcap", "sub/z.mcap", "sub/deeper/y.mcap", ".cache/x.mcap"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(one_log, root / rel)
    shutil.copy(one_log, temp_path_for(root / "c.mcap"))  # an unfinished atomic write
    shutil.copy(one_log, root / "sub" / "z.companion.mcap")  # what mimic export-foxglove writes beside a log
    (root / "notes.txt").write_text("not a log")
    return root


def _rel(paths, root):
    return [p.relative_to(root).as_posix() for p in paths]


def test_recursive_sorted_without_hidden_or_temporary_files(tree):
    assert _rel(find_logs([tree]), tree) == ["a.mcap", "b.mcap", "sub/deeper/y.mcap", "sub/z.mcap"]
    assert _rel(find_logs([tree], recursive=False), tree) == ["a.mcap", "b.mcap"]


def test_files_named_directly_keep_their_place_and_duplicates_go(tree):
    got = find_logs([tree / "sub" / "z.mcap", tree, tree / "notes.txt", str(tree / "a.mcap")])
    assert _rel(got, tree) == ["sub/z.mcap", "a.mcap", "b.mcap", "sub/deeper/y.mcap", "notes.txt"]
    assert _rel(find_logs(tree / "sub"), tree / "sub") == ["deeper/y.mcap", "z.mcap"]  # one path is fine too
    assert _rel(find_logs(tree / "sub" / "z.companion.mcap"), tree) == ["sub/z.companion.mcap"]  # named: taken


def test_missing_paths_and_empty_folders_are_one_line_errors(tmp_path, tree):
    with pytest.raises(LogError, match="no such file or directory"):
        find_logs([tmp_path / "nope"])
    (tmp_path / "empty" / ".git").mkdir(parents=True)
    shutil.copy(tree / "a.mcap", tmp_path / "empty" / ".git" / "x.mcap")
    with pytest.raises(LogError, match=r"empty: no \.mcap logs in this folder or below it"):
        find_logs([tmp_path / "empty"])
    (tmp_path / "nest" / "inner").mkdir(parents=True)
    shutil.copy(tree / "a.mcap", tmp_path / "nest" / "inner" / "l.mcap")
    with pytest.raises(LogError, match=r"nest: no \.mcap logs in this folder$"):
        find_logs([tmp_path / "nest"], recursive=False)
    with pytest.raises(LogError, match="no logs given"):
        find_logs([])


def test_curate_and_view_find_the_same_logs_in_a_nested_folder(tree, tmp_path, capsys):
    from mimic_viz.cli import main

    want = ["a.mcap", "b.mcap", "sub/deeper/y.mcap", "sub/z.mcap"]  # keys: paths under the folder
    rc = main(["curate", str(tree), "--out", str(tmp_path / "cat.parquet"), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    cur = json.loads(out)
    assert cur["processed"] + len(cur["failed"]) == len(want)
    import polars as pl

    curated = sorted(
        set(pl.read_parquet(tmp_path / "cat.parquet")["log"].to_list()) | {f["log"] for f in cur["failed"]}
    )
    rc = main(["view", str(tree), "--save", str(tmp_path / "rrd"), "--layers", "image", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    viewed = sorted(r["log"] for r in json.loads(out))
    assert curated == viewed == want
    saved = sorted(p.relative_to(tmp_path / "rrd").as_posix() for p in (tmp_path / "rrd").rglob("*.rrd"))
    assert saved == [n.replace(".mcap", ".rrd") for n in want]


def test_view_keeps_same_named_logs_apart_and_refuses_two_of_one_key(tree, tmp_path, capsys):
    from mimic_viz.cli import main

    shutil.copy(tree / "a.mcap", tree / "sub" / "a.mcap")
    rc = main(["view", str(tree), "--save", str(tmp_path / "rrd"), "--layers", "image"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert (tmp_path / "rrd" / "a.rrd").is_file() and (tmp_path / "rrd" / "sub" / "a.rrd").is_file()
    # named as files, both are keyed a.mcap: one recording each would collide
    rc = main(["view", str(tree / "a.mcap"), str(tree / "sub" / "a.mcap"), "--save", str(tmp_path / "r2")])
    err = capsys.readouterr().err
    assert rc == 1 and "two logs have the key a.mcap" in err and len(err.strip().splitlines()) == 1


def test_a_linked_log_is_keyed_by_its_name_in_the_folder(tree, tmp_path):
    from mimic_core.io.discover import find_logs_keyed

    linked = tmp_path / "linked"
    linked.mkdir()
    (linked / "robot").mkdir()
    (linked / "robot" / "x.mcap").symlink_to(tree / "a.mcap")
    (linked / "more").symlink_to(tree / "sub", target_is_directory=True)
    found = {f.key: f for f in find_logs_keyed([linked])}
    assert "robot/x.mcap" in found and found["robot/x.mcap"].root == linked.resolve()
