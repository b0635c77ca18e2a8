"""Palette files for the ``color`` detector: JSON and TOML, and every mistake named by file and key."""

from __future__ import annotations

import json

import pytest
from viewil_vision import DEFAULT_PALETTE, check_palette, load_palette

from view_core.errors import ConfigError

GOOD = {
    "format": "viewil-palette",
    "version": 1,
    "objects": {"cup": {"hsv": [[170, 120, 50, 6, 255, 255]]}, "block": {"hsv": [[100, 120, 50, 130, 255, 255]]}},
}


def test_json_and_toml_palettes_read_the_same(tmp_path):
    j = tmp_path / "p.json"
    j.write_text(json.dumps(GOOD))
    t = tmp_path / "p.toml"
    t.write_text(
        'format = "viewil-palette"\nversion = 1\n'
        "[objects.cup]\nhsv = [[170, 120, 50, 6, 255, 255]]\n"
        "[objects.block]\nhsv = [[100, 120, 50, 130, 255, 255]]\n"
    )
    expected = {"cup": ((170, 120, 50, 6, 255, 255),), "block": ((100, 120, 50, 130, 255, 255),)}
    assert load_palette(j) == expected
    assert load_palette(t) == expected
    assert list(load_palette(j)) == ["cup", "block"]  # file order is kept (it breaks score ties)


def test_the_default_palette_is_a_valid_palette():
    data = {"objects": {k: {"hsv": [list(r) for r in v]} for k, v in DEFAULT_PALETTE.items()}}
    assert check_palette(data, source="default") == DEFAULT_PALETTE


@pytest.mark.parametrize(
    ("data", "key", "message"),
    [
        ([], "(top level)", "expected a table/object, got list"),
        ({"objects": {}}, "objects", "expected a non-empty table"),
        ({}, "objects", "expected a non-empty table"),
        ({**GOOD, "colours": 1}, "colours", "unknown key"),
        ({**GOOD, "format": "x"}, "format", "expected 'viewil-palette'"),
        ({**GOOD, "version": 2}, "version", "knows version 1"),
        ({"objects": {"cup": [1]}}, "objects.cup", "expected a table with hsv"),
        ({"objects": {" ": {"hsv": [[0, 0, 0, 1, 1, 1]]}}}, "objects. ", "must not be empty"),
        ({"objects": {"cup": {"hsv": []}}}, "objects.cup.hsv", "non-empty list"),
        ({"objects": {"cup": {"hsv": [[0, 0, 0, 1, 1, 1]], "rgb": 1}}}, "objects.cup.rgb", "unknown key"),
        ({"objects": {"cup": {"hsv": [[0, 0, 0, 180, 1, 1]]}}}, "objects.cup.hsv[0]", "h bounds must lie in 0-179"),
        ({"objects": {"cup": {"hsv": [[0, 0, 0, 1, 1.5, 1]]}}}, "objects.cup.hsv[0]", "expected integers"),
        ({"objects": {"cup": {"hsv": [[0, 0, 0, 1, 1]]}}}, "objects.cup.hsv[0]", "expected six integers"),
        (
            {"objects": {"cup": {"hsv": [[170, 100, 50, 6, 255, 255]]}, "red": {"hsv": [[5, 100, 50, 9, 255, 255]]}}},
            "objects.red",
            "overlap those of 'cup'",
        ),
    ],
)
def test_a_bad_palette_names_the_file_and_key(tmp_path, data, key, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=message) as info:
        load_palette(path)
    assert info.value.source == str(path) and info.value.key == key
    assert str(info.value).startswith(f"{path}: {key}: ")


def test_ranges_that_differ_in_saturation_do_not_overlap():
    data = {"objects": {"a": {"hsv": [[0, 0, 0, 10, 100, 255]]}, "b": {"hsv": [[0, 101, 0, 10, 255, 255]]}}}
    assert set(check_palette(data, source="x")) == {"a", "b"}


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("p.json", '{"objects": {"cup": {"hsv": [[0, 0, 0, 1, 1, 1]]}, "cup": {}}}', "duplicate key 'cup'"),
        ("p.json", "{", "not valid JSON"),
        ("p.toml", "objects = [", "not valid TOML"),
        ("p.yaml", "objects: {}", "a palette file is .json or .toml"),
    ],
)
def test_an_unreadable_palette_file(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_palette(path)
    assert info.value.source == str(path)
