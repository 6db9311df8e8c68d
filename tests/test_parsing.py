"""The one list / size parser for option values (``mimic_core.parsing``) and the commands that use it."""

import pytest

from mimic_core.errors import ConfigError
from mimic_core.parsing import parse_list, parse_size


def test_lists_of_every_kind():
    assert parse_list("1, 2,3", int) == (1, 2, 3)
    assert parse_list("-0.5,0.5,", float) == (-0.5, 0.5)
    assert parse_list(" image , pose ") == ("image", "pose")
    assert parse_list(["image,pose", "gps"]) == ("image", "pose", "gps")  # a repeated option
    assert parse_list(None) == () and parse_list("") == () and parse_list(" , ") == ()


def test_list_errors_quote_the_value_and_name_the_option():
    with pytest.raises(ConfigError, match=r"^--frames must be comma-separated integers, got '1,x'$"):
        parse_list("1,x", int, what="--frames")
    with pytest.raises(ConfigError, match=r"^--alpha must be comma-separated numbers, got '0.5,abc'$"):
        parse_list("0.5,abc", float, what="--alpha")
    with pytest.raises(ConfigError, match="comma-separated integers"):
        parse_list("1.5", int)


def test_sizes():
    assert parse_size("480x270") == (480, 270) and parse_size("64X36") == (64, 36)
    for bad in ("big", "480", "480x270x3", "x270", "4.5x3"):
        with pytest.raises(ConfigError, match=r"^--size must look like 480x270, got"):
            parse_size(bad, what="--size")
    with pytest.raises(ConfigError, match="at least 1x1"):
        parse_size("0x270")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["figure", "{log}", "--frames", "1,x", "--out", "{tmp}/f.png"], "--frames must be comma-separated integers"),
        (
            ["expand", "{tmp}/c.parquet", "--out", "{tmp}/o", "--alpha", "0.5,abc"],
            "--alpha must be comma-separated numbers",
        ),
        (["expand", "{tmp}/c.parquet", "--out", "{tmp}/o", "--size", "big"], "--size must look like 480x270"),
        (["audit", "{log}", "--size", "256"], "--size must look like 480x270"),
        (["simulate", "{tmp}/sim", "--size", "0x10"], "--size must be at least 1x1"),
        (["view", "{log}", "--save", "{tmp}/x.rrd", "--layers", "image,bogus"], "unknown layer(s) ['bogus']"),
    ],
)
def test_every_command_reads_its_lists_and_sizes_the_same_way(argv, message, tmp_path, capsys):
    from mimic_core.io.synthetic import write_synthetic_log
    from mimic_viz.cli import main

    log = tmp_path / "l.mcap"
    write_synthetic_log(log, 0.5, width=32, height=18)
    rc = main([a.format(log=log, tmp=tmp_path) for a in argv])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1, err
