"""ROS map_server maps: read as Nav2's map_io (Humble) reads them, and made into worlds that
load, plan and drive (``testbed worlds import``)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from testbed.cli.main import main
from testbed.core.errors import ConfigError
from testbed.worlds.from_map import (
    blocked_cells,
    clearance_map,
    grid_world,
    place_landmarks,
    rectangles,
)
from testbed.worlds.occupancy import OCCUPIED, UNKNOWN, classify, read_map

from .conftest import recording_entities

YAML = ("image: {image}\nmode: {mode}\nresolution: 0.05\norigin: [{x}, {y}, {yaw}]\n"
        "negate: {negate}\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")


def write_pgm(path: Path, pixels: np.ndarray, maxval: int = 255, plain: bool = False) -> Path:
    """A PGM of ``pixels`` (rows top first), binary (P5) or plain (P2)."""
    height, width = pixels.shape
    if plain:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in pixels)
        path.write_bytes(f"P2\n# a comment\n{width} {height}\n{maxval}\n{body}\n".encode())
    else:
        dtype = ">u2" if maxval > 255 else np.uint8
        path.write_bytes(f"P5\n{width} {height}\n# between\n{maxval}\n".encode()
                         + pixels.astype(dtype).tobytes())
    return path


def write_map(folder: Path, pixels: np.ndarray, name: str = "map", mode: str = "trinary",
              negate: int = 0, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Path:
    write_pgm(folder / f"{name}.pgm", pixels)
    yaml = folder / f"{name}.yaml"
    yaml.write_text(YAML.format(image=f"{name}.pgm", mode=mode, x=origin[0], y=origin[1],
                                yaw=origin[2], negate=negate))
    return yaml


def test_trinary_thresholds_are_strict_and_occupied_is_dark():
    # p = 1 - shade: shade 0 -> p 1 occupied; shade 1 -> p 0 free; in between unknown
    shades = np.array([[0.0, 0.34, 0.36, 0.5, 0.8, 0.81, 1.0]])
    cells = classify(shades, None, "trinary", False, 0.65, 0.196)
    assert cells.tolist() == [[OCCUPIED, OCCUPIED, UNKNOWN, UNKNOWN, UNKNOWN, 0, 0]]
    # exactly at a threshold is unknown (Humble compares strictly)
    at = classify(np.array([[0.5, 0.75]]), None, "trinary", False, 0.5, 0.25)
    assert at.tolist() == [[UNKNOWN, UNKNOWN]]
    assert classify(shades, None, "trinary", True, 0.65, 0.196)[0, 0] == 0  # negated


def test_scale_interpolates_and_raw_takes_the_value():
    shades = np.array([[1.0 - 0.4, 0.0, 1.0]])  # p = 0.4, 1, 0
    scaled = classify(shades, None, "scale", False, 0.6, 0.2)
    assert scaled.tolist() == [[50, OCCUPIED, 0]]
    raw = classify(np.array([[0.0, 50 / 255, 100 / 255, 101 / 255, 1.0]]), None, "raw", False,
                   0.65, 0.196)
    assert raw.tolist() == [[0, 50, 100, UNKNOWN, UNKNOWN]]


def test_alpha_is_a_fourth_channel_in_trinary_and_unknown_in_scale():
    white, alpha = np.array([[1.0, 1.0]]), np.array([[1.0, 0.0]])
    # transparent white: shade (3 + 0) / 4 = 0.75, p = 0.25: neither free nor occupied
    assert classify(white, alpha, "trinary", False, 0.65, 0.196).tolist() == [[0, UNKNOWN]]
    assert classify(white, alpha, "scale", False, 0.65, 0.196).tolist() == [[0, UNKNOWN]]


def test_the_image_s_top_row_is_the_map_s_highest(tmp_path):
    pixels = np.full((4, 6), 254)
    pixels[0, 0] = 0  # top left of the image
    loaded = read_map(write_map(tmp_path, pixels, origin=(1.0, -2.0, 0.0)))
    assert loaded.cells.shape == (4, 6)
    assert loaded.cells[3, 0] == OCCUPIED and np.count_nonzero(loaded.cells) == 1
    assert loaded.bounds_min == (1.0, -2.0)
    assert loaded.bounds_max == pytest.approx((1.3, -1.8))


@pytest.mark.parametrize("maxval, plain", [(255, False), (255, True), (65535, False),
                                           (100, True)])
def test_pgm_depths_and_encodings_read_alike(tmp_path, maxval, plain):
    grey = np.array([[0, maxval // 2, maxval]])
    write_pgm(tmp_path / "m.pgm", grey, maxval, plain)
    (tmp_path / "m.yaml").write_text(YAML.format(image="m.pgm", mode="raw", x=0, y=0, yaw=0,
                                                 negate=0))
    cells = read_map(tmp_path / "m.yaml").cells
    # raw: round(255 shade), unknown above 100; half of maxval is about 127
    assert cells[0, 0] == 0 and cells[0, 1] == UNKNOWN and cells[0, 2] == UNKNOWN


def test_png_reads_grey_colour_and_sixteen_bits(tmp_path):
    from PIL import Image

    rgb = np.zeros((2, 3, 3), np.uint8)
    rgb[0, 0] = (255, 255, 255)  # white: free
    rgb[0, 1] = (255, 0, 0)  # red: the mean is 85, p = 0.67: occupied (luma would be 76)
    rgb[1, :] = 254
    Image.fromarray(rgb, "RGB").save(tmp_path / "c.png")
    (tmp_path / "c.yaml").write_text(YAML.format(image="c.png", mode="trinary", x=0, y=0,
                                                 yaw=0, negate=0))
    cells = read_map(tmp_path / "c.yaml").cells
    assert cells[1].tolist() == [0, OCCUPIED, OCCUPIED] and cells[0].tolist() == [0, 0, 0]
    deep = np.array([[0, 65535]], np.uint16)
    Image.fromarray(deep).save(tmp_path / "d.png")  # mode I;16
    (tmp_path / "d.yaml").write_text(YAML.format(image="d.png", mode="trinary", x=0, y=0,
                                                 yaw=0, negate=0))
    assert read_map(tmp_path / "d.yaml").cells.tolist() == [[OCCUPIED, 0]]


BAD_MAPS = {
    "missing image": (lambda t: t.replace("image: map.pgm", "image: nowhere.pgm"), "image",
                      "no such image file"),
    "threshold above one": (lambda t: t.replace("occupied_thresh: 0.65", "occupied_thresh: 1.5"),
                            "occupied_thresh", "at most 1"),
    "thresholds crossed": (lambda t: t.replace("free_thresh: 0.196", "free_thresh: 0.7"),
                           "free_thresh", "must be below occupied_thresh"),
    "a rotated map": (lambda t: t.replace("0.0, 0.0, 0.0]", "0.0, 0.0, 0.3]"), "origin[2]",
                      "a rotated map (yaw 0.3 rad) is not supported"),
    "missing key": (lambda t: t.replace("resolution: 0.05\n", ""), "resolution",
                    "is required but missing"),
    "negative resolution": (lambda t: t.replace("resolution: 0.05", "resolution: -1"),
                            "resolution", "must be positive"),
    "NaN origin": (lambda t: t.replace("[0.0, 0.0, 0.0]", "[.nan, 0.0, 0.0]"), "origin[0]",
                   "must be finite"),
    "unknown mode": (lambda t: t.replace("mode: trinary", "mode: fancy"), "mode",
                     "must be one of trinary, scale, raw"),
    "negate as text": (lambda t: t.replace("negate: 0", "negate: maybe"), "negate",
                       "must be 0, 1, true or false, not 'maybe'"),
    "not YAML": (lambda t: "image: [unclosed\n", "", "is not valid YAML (line 2)"),
    "a key given twice": (lambda t: t + "resolution: 0.1\n", "",
                          "the key 'resolution' is given twice (line "),
    "a resolution in YAML 1.2's exponent form, negative": (
        lambda t: t.replace("resolution: 0.05", "resolution: -5e-2"), "resolution",
        "must be positive, not -0.05"),
    "not a mapping": (lambda t: "- a\n- b\n", "", "not a mapping of keys"),
    "empty": (lambda t: "", "", "the file is empty"),
    "a control character in the image's name": (
        lambda t: t.replace("image: map.pgm", 'image: "map\\n.pgm"'), "image",
        "must be a file name of printable characters"),
}


@pytest.mark.parametrize("case", sorted(BAD_MAPS))
def test_a_bad_map_is_one_line_naming_the_key(tmp_path, capsys, case):
    edit, field, problem = BAD_MAPS[case]
    yaml = write_map(tmp_path, np.full((10, 10), 254))
    yaml.write_text(edit(yaml.read_text()))
    out = tmp_path / "w.toml"
    assert main(["worlds", "import", str(yaml), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    where = f"{yaml}: {field}: " if field else f"{yaml}: "
    assert lines[0].startswith(f"testbed: error: {where}") and problem in lines[0], lines[0]
    assert not out.exists() and not list(tmp_path.glob(".*.tmp*"))


@pytest.mark.parametrize("image, problem", [
    (b"GIF89a....", "is not a PGM (P2 or P5) or PNG image"),
    (b"P5\n10 10\n255\n" + bytes(50), "the PGM's pixels end early"),
    (b"P5\n10", "a PGM header that ends early"),
    (b"P5\n99999 99999\n255\n", "is more than 25000000"),
    (b"P2\n2 1\n255\n3 300\n", "a pixel above the PGM's maxval 255"),
    (b"\x89PNG\r\n\x1a\n" + bytes(20), "not a PNG image Pillow can read"),
    (b"P2\n2 1\n255\n-5 -9\n", "a P2 pixel that is negative: '-5'"),
    (b"P2\n2 1\n255\n+5 9\n", "a P2 pixel that is not a number: '+5'"),
    (b"P2\n2 1\n255\n" + b"9" * 400 + b" 3\n", "a P2 pixel of more digits than any maxval"),
    (b"P5\n" + b"9" * 400 + b" 1\n255\n", "99999 x 1 pixels is more than 25000000"),
    (b"P5\n10 10\n" + b"#\n" * 500_000, "a PGM header that ends early"),
])
def test_a_bad_image_is_one_line(tmp_path, capsys, image, problem):
    yaml = write_map(tmp_path, np.full((10, 10), 254))
    (tmp_path / "map.pgm").write_bytes(image)
    assert main(["worlds", "import", str(yaml), "--out", str(tmp_path / "w.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"testbed: error: {yaml}: image: ")
    assert problem in err[0], err[0]
    assert len(err[0]) < 2 * len(str(tmp_path)) + 200, len(err[0])


# -- hostile input: refused at once, in one line that quotes little ------------------------

BASE = YAML.format(image="map.pgm", mode="trinary", x=0.0, y=0.0, yaw=0.0, negate=0)


def _alias_bomb(levels: int) -> str:
    """YAML anchors each naming nine of the one before, ``levels`` deep: a few hundred bytes
    that stand for 9 ** levels strings (nine levels: a billion laughs)."""
    lines = ["b1: &b1 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lines += [f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 9)}]" for i in range(2, levels + 1)]
    return "\n".join(lines) + "\n"


def _sparse(path: Path) -> None:
    with path.open("wb") as handle:
        handle.truncate(3 * 10**9)  # 3 GB that take no disk


def _dev_zero(path: Path) -> None:
    path.symlink_to("/dev/zero")


def _billion_laughs(path: Path) -> None:
    path.write_text(BASE.replace("origin: [0.0, 0.0, 0.0]\n", "") + _alias_bomb(9)
                    + "origin: *b9\n")


# (the case, the file it makes, how, the error's words): each would hang or exhaust the memory
# if read as it was, so they run in a process of their own, with a time limit
UNREADABLE_MAP_FILES = [
    ("the YAML is a named pipe", "map.yaml", os.mkfifo, "map.yaml: is a named pipe, not a file"),
    ("the image is a named pipe", "map.pgm", os.mkfifo,
     "map.yaml: image: {folder}/map.pgm is a named pipe, not a file"),
    ("the YAML is /dev/zero", "map.yaml", _dev_zero,
     "map.yaml: is a character device, not a file"),
    ("the image is /dev/zero", "map.pgm", _dev_zero,
     "map.yaml: image: {folder}/map.pgm is a character device, not a file"),
    ("the YAML is 3 GB", "map.yaml", _sparse, "map.yaml: is larger than 1 MB"),
    ("the image is 3 GB", "map.pgm", _sparse,
     "map.yaml: image: {folder}/map.pgm is larger than 256 MB"),
    ("a billion laughs in origin", "map.yaml", _billion_laughs,
     "map.yaml: origin: must be an array of 3 numbers, not [[[["),
]
IMPORT_EACH = ("import sys\nfrom testbed.cli.main import main\n"
               "for yaml in sys.argv[1:]:\n"
               "    main(['worlds', 'import', yaml, '--out', yaml + '.out/new/w.toml'])\n")


def test_a_map_or_image_that_is_no_file_is_refused_at_once(tmp_path):
    import subprocess
    import sys

    yamls = []
    for i, (_, name, make, _) in enumerate(UNREADABLE_MAP_FILES):
        folder = tmp_path / f"case{i}"
        folder.mkdir()
        yamls.append(write_map(folder, np.full((10, 10), 254)))
        (folder / name).unlink()
        make(folder / name)
    try:
        done = subprocess.run([sys.executable, "-c", IMPORT_EACH, *map(str, yamls)],
                              capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f"an import hung; it said before: {err.stderr!r}")
    lines = done.stderr.strip().splitlines()
    assert len(lines) == len(yamls), done.stderr[-3000:]  # one line each, no traceback
    for (case, _, _, words), yaml, line in zip(UNREADABLE_MAP_FILES, yamls, lines, strict=True):
        expected = f"testbed: error: {yaml.parent}/{words.format(folder=yaml.parent)}"
        assert line.startswith(expected), (case, line)
        assert len(line) < len(expected) + 100, (case, len(line))
        assert not (yaml.parent / "map.yaml.out").exists(), case


HOSTILE_MAP_YAML = {  # what the YAML holds -> (how it is written, the error's words)
    "a string of 900 kB as the origin": (
        lambda t: t.replace("[0.0, 0.0, 0.0]", "x" * 900_000),
        ["origin: must be an array of 3 numbers, not 'xxxxxxxx"]),
    "a mode of 900 kB": (lambda t: t.replace("mode: trinary", "mode: " + "x" * 900_000),
                         ["mode: must be one of trinary, scale, raw, not 'xxxxxxxx"]),
    "a set as a key": (lambda t: t + "? !!set {a, b}\n: 1\n", ["a key that is not a name"]),
    "a key of 400 kB given twice": (
        lambda t: t + f"? {'k' * 400_000}\n: 1\n? {'k' * 400_000}\n: 2\n",
        ["the key 'kkkkkkk", "is given twice (line 10)"]),
    "an alias bomb as negate": (
        lambda t: t.replace("negate: 0\n", "") + _alias_bomb(6) + "negate: *b6\n",
        ["negate: must be 0, 1, true or false, not [[["]),
    "an alias bomb as the mode": (
        lambda t: t.replace("mode: trinary\n", "") + _alias_bomb(6) + "mode: *b6\n",
        ["mode: must be a string, not an array"]),
    "an alias bomb as the resolution": (
        lambda t: t.replace("resolution: 0.05\n", "") + _alias_bomb(6) + "resolution: *b6\n",
        ["resolution: must be a number, not an array"]),
    "an alias bomb as a key": (lambda t: t + _alias_bomb(6) + "? *b6\n: 1\n",
                               ["a key that is not a name (line 13)"]),
    "a resolution of 401 digits": (lambda t: t.replace("0.05", "1" + "0" * 400),
                                   ["resolution: must be a finite number", "digits"]),
    "a resolution of 5000 digits": (lambda t: t.replace("0.05", "9" * 5000),
                                    ["an integer that cannot be read (line 3)"]),
    "a negative resolution of 300 digits": (lambda t: t.replace("0.05", "-" + "9" * 300),
                                            ["resolution: must be positive, not -99999"]),
    "a resolution of 1e400": (lambda t: t.replace("0.05", "1e400"),
                              ["resolution: must be finite, not inf"]),
    "a NaN resolution": (lambda t: t.replace("0.05", ".nan"),
                         ["resolution: must be finite, not nan"]),
    "an infinite origin": (lambda t: t.replace("[0.0, 0.0", "[-.inf, 0.0"),
                           ["origin[0]: must be finite, not -inf"]),
    "nested lists in the origin": (lambda t: t.replace("[0.0, 0.0", "[[[[0.0]]], 0.0"),
                                   ["origin[0]: must be a number, not an array"]),
    "lists nested 5000 deep": (lambda t: t.replace("[0.0, 0.0, 0.0]", "[" * 5000 + "]" * 5000),
                               ["is not a map_server YAML file: nested too deeply"]),
    "a date of month 13": (lambda t: t + "saved: 2001-13-45\n",
                           ["a date that cannot be read (line 8)"]),
    "an integer tag on a word": (lambda t: t.replace("0.05", "!!int abc"),
                                 ["an integer that cannot be read (line 3)"]),
    "cells of a nanometre": (lambda t: t.replace("0.05", "1e-9"),
                             ["resolution: cells of 1e-09 m are too small for a world, whose "
                              "metres have 6 decimals: a map for one needs cells of 1e-06 m "
                              "or more"]),
    "a map beyond a world's reach": (
        lambda t: t.replace("[0.0, 0.0", "[9999.8, 0.0"),
        ["the map reaches 10000.3 m from the origin: a world lies within +/-10000 m of it"]),
}


@pytest.mark.parametrize("case", sorted(HOSTILE_MAP_YAML))
def test_a_hostile_map_is_one_short_line_and_leaves_nothing(tmp_path, capsys, case):
    edit, words = HOSTILE_MAP_YAML[case]
    yaml = write_map(tmp_path, np.full((10, 10), 254))
    yaml.write_text(edit(BASE))
    before = sorted(tmp_path.rglob("*"))
    assert main(["worlds", "import", str(yaml), "--out", str(tmp_path / "new" / "w.toml")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines[:3]
    assert lines[0].startswith(f"testbed: error: {yaml}: "), lines[0][:300]
    assert all(word in lines[0] for word in words), lines[0][:300]
    assert len(lines[0]) < len(str(yaml)) + 250, len(lines[0])
    assert sorted(tmp_path.rglob("*")) == before  # no world, no temporary, no folder


@pytest.mark.parametrize("size, problem", [
    (6000, "6000 x 6000 pixels is more than 25000000"),  # Pillow warns of a bomb
    (8000, "more than 25000000 pixels"),  # Pillow refuses it
])
def test_a_png_too_large_is_one_line_and_no_warning(tmp_path, capsys, size, problem):
    import warnings

    from PIL import Image

    yaml = write_map(tmp_path, np.full((10, 10), 254))
    yaml.write_text(BASE.replace("map.pgm", "big.png"))
    Image.new("1", (size, size), 1).save(tmp_path / "big.png")
    with warnings.catch_warnings(record=True) as warned:
        warnings.simplefilter("always")
        assert main(["worlds", "import", str(yaml), "--out", str(tmp_path / "w.toml")]) == 2
    assert [str(w.message) for w in warned] == []
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"testbed: error: {yaml}: image: "), lines
    assert problem in lines[0], lines[0]


def _refuse(path: Path) -> None:
    raise ConfigError(path, "landmarks[2].position", "landmark 3 overlaps landmark 2")


@pytest.mark.parametrize("out, existing", [
    ("new/deeper/w.toml", []),
    ("kept/new/w.toml", ["kept"]),
    ("gone/../kept/w.toml", ["kept"]),
    ("kept/w.toml", ["kept"]),
])
@pytest.mark.parametrize("when, problem", [
    ("before writing", "map.yaml: resolution: cells of 1e-09 m are too small for a world"),
    ("once written", "map.yaml: makes a world that does not load (landmarks[2].position: "
                     "landmark 3 overlaps landmark 2)"),
])
def test_a_map_that_makes_no_world_leaves_no_folder(tmp_path, capsys, monkeypatch, out,
                                                     existing, when, problem):
    monkeypatch.chdir(tmp_path)
    yaml = write_map(tmp_path, np.full((10, 10), 254))
    if when == "before writing":
        yaml.write_text(BASE.replace("0.05", "1e-9"))
    else:  # the loader refuses what grid_world made, after the folders for it are made
        monkeypatch.setattr("testbed.cli.jobs.load_world", _refuse)
    for folder in existing:
        (tmp_path / folder).mkdir()
    before = sorted(tmp_path.rglob("*"))
    assert main(["worlds", "import", "map.yaml", "--out", out]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"testbed: error: {problem}"), lines
    assert sorted(tmp_path.rglob("*")) == before  # the folders it needed are gone, no others


def test_the_boxes_take_time_with_the_runs_not_the_rows():
    import time

    tall = np.zeros((2_000_000, 1), bool)
    tall[::1000] = True  # a cell every 1000 rows: 2000 boxes of one cell
    for blocked in (tall, tall.T.copy()):
        started = time.perf_counter()
        found = rectangles(blocked)
        assert time.perf_counter() - started < 5.0  # a loop over the rows took half a minute
        assert len(found) == 2000
        assert found[1] == ((1000, 0, 1, 1) if blocked.shape[1] == 1 else (0, 1000, 1, 1))


def test_an_import_may_neither_replace_its_map_nor_grid_it_by_the_nanometre(tmp_path, capsys):
    yaml = write_map(tmp_path, np.full((10, 10), 254))
    before = yaml.read_bytes(), (tmp_path / "map.pgm").read_bytes()
    for out, problem in ((yaml, f"--out {yaml}: is the map; each output needs a file of its own"),
                         (tmp_path / "map.pgm", "is the map's image")):
        assert main(["worlds", "import", str(yaml), "--out", str(out)]) == 2
        assert problem in capsys.readouterr().err
    assert (yaml.read_bytes(), (tmp_path / "map.pgm").read_bytes()) == before
    assert main(["worlds", "import", str(yaml), "--out", str(tmp_path / "w.toml"), "--landmarks",
                 "grid", "--spacing", "1e-9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "points at that spacing, more than 1000000: choose a larger " \
        "--spacing" in err[0], err


def test_numbers_in_yaml_1_2_s_exponent_form_are_numbers(tmp_path):
    yaml = write_map(tmp_path, np.full((10, 10), 254))
    yaml.write_text(yaml.read_text().replace("resolution: 0.05", "resolution: 5e-2"))
    assert read_map(yaml).resolution == 0.05


def test_a_map_without_free_space_makes_no_world(tmp_path, capsys):
    yaml = write_map(tmp_path, np.full((10, 10), 205))  # all unknown
    assert main(["worlds", "import", str(yaml), "--out", str(tmp_path / "w.toml")]) == 2
    assert "the map has no free cell (unknown cells count as occupied: --unknown free)" in \
        capsys.readouterr().err


def test_rectangles_cover_the_blocked_cells_exactly_and_few():
    rng = np.random.default_rng(3)
    for _ in range(50):
        blocked = rng.random((int(rng.integers(1, 30)), int(rng.integers(1, 30)))) < 0.4
        blocked[:, :3] = True  # a wall
        cover = np.zeros(blocked.shape, int)
        found = rectangles(blocked)
        for r, c, h, w in found:
            cover[r:r + h, c:c + w] += 1
        assert np.array_equal(cover, blocked.astype(int))  # all of them, each once
        runs = sum(int(np.sum(np.diff(np.concatenate([[0], row, [0]])) == 1))
                   for row in blocked.astype(int))
        assert len(found) <= runs
    walls = np.zeros((40, 60), bool)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    assert len(rectangles(walls)) == 4


def test_poles_keep_their_clearance_and_spacing():
    cells = np.zeros((80, 120), np.int8)
    cells[:2, :] = cells[-2:, :] = cells[:, :2] = cells[:, -2:] = OCCUPIED
    cells[:, 59:61] = OCCUPIED
    cells[30:46, 59:61] = 0
    blocked = blocked_cells(cells)
    clearance = clearance_map(blocked, 0.05)
    for rule in ("skeleton", "grid"):
        poles = place_landmarks(blocked, 0.05, rule, 0.5, 0.3)
        assert len(poles) > 10
        spots = np.array(poles)
        assert np.all(clearance[spots[:, 0], spots[:, 1]] >= 0.3)
        gaps = np.hypot(*(spots[:, None, :] - spots[None, :, :]).transpose(2, 0, 1)) * 0.05
        assert np.min(gaps + np.eye(len(spots)) * 9) >= 0.5 - 1e-9
    assert place_landmarks(blocked, 0.05, "none", 0.5, 0.3) == []
    world = grid_world(cells, 0.05, (0.0, 0.0))
    assert len(world.boxes) <= 6 and world.bounds_max == (6.0, 4.0)


def _rooms_and_doors() -> np.ndarray:
    """A 6 x 4 m map at 5 cm, top row first: three rooms off a corridor, with doors, an
    unknown margin outside the walls and furniture."""
    free, wall, unknown = 254, 0, 205
    img = np.full((84, 124), unknown, np.uint8)
    img[2:82, 2:122] = wall
    img[4:80, 4:120] = free
    img[40:44, 4:120] = wall  # the corridor's upper wall (y 2.5-2.7 m) ...
    img[54:58, 4:120] = wall  # ... and its lower one (y 1.8-2.0 m)
    img[4:40, 62:64] = wall  # two rooms above it
    img[58:80, 40:42] = wall  # and two below
    for door in (14, 90):  # 0.6 m doors: into each room above ...
        img[40:44, door:door + 12] = free
    for door in (20, 90):  # ... and each room below
        img[54:58, door:door + 12] = free
    img[70:76, 70:86] = wall  # a table in the lower right room
    return img


def test_the_example_map_is_the_drawing(tmp_path):
    # the ROS-map guide's walkthrough (docs/guides/ros-maps.md) imports worlds/maps/rooms.yaml:
    # the map this module draws
    write_map(tmp_path, _rooms_and_doors(), name="rooms", origin=(-1.0, 0.5, 0.0))
    shipped = Path(__file__).resolve().parents[1] / "worlds" / "maps"
    for name in ("rooms.pgm", "rooms.yaml"):
        assert (shipped / name).read_bytes() == (tmp_path / name).read_bytes(), name


def test_a_drawn_map_imports_plans_and_drives_to_the_goal(tmp_path, capsys):
    import json

    yaml = write_map(tmp_path, _rooms_and_doors(), name="floor", origin=(-1.0, 0.5, 0.0))
    world = tmp_path / "floor.toml"
    assert main(["worlds", "import", str(yaml), "--out", str(world)]) == 0
    said = capsys.readouterr().out
    assert said.startswith(f"wrote {world}: 6.2 x 4.2 m, ") and "landmarks" in said
    assert main(["worlds", "validate", str(world)]) == 0
    rrd = tmp_path / "floor.rrd"  # its recording shows the map under the geometry
    assert main(["worlds", "show", str(world), "--record", str(rrd)]) == 0
    rows = recording_entities(rrd)
    assert rows.get("/world/map/occupancy") == 1 and rows.get("/world/map/boxes") == 1
    text = world.read_text()
    assert 'yaml = "floor.yaml"' in text and "[[landmarks]]" in text
    scenario = tmp_path / "across.toml"  # from the room above to the lower right room
    scenario.write_text('name = "across"\nworld = "floor.toml"\nduration_s = 60.0\n'
                        "start = [0.3, 3.6, -90.0]\ngoal = [4.5, 1.0]\n")
    out = tmp_path / "r.json"
    code = main(["run", str(scenario), "--quiet", "--json", str(out)])
    results = json.loads(out.read_text())
    assert code == 0 and results["goal_reached"] and results["collisions"] == 0
    assert results["lidar"]["observations"] > 5  # no pole fits the 0.5 m corridor
    assert math.isclose(results["estimators"]["faukf"]["rmse_pos"], 0.0, abs_tol=0.03)


# -- symlinks: the world names its map as its loader will find it ---------------------------

LINKED = {  # the layout -> (the map as imported, --out, the map the world must name, [map] yaml)
    # the loader takes the map relative to the real folder the link leads to: as the user sees
    # it from worlds/linked, ../../maps/floor.yaml would be the decoy beside elsewhere/
    "a symlinked output folder": ("maps/floor.yaml", "worlds/linked/floor.toml",
                                  "maps/floor.yaml", "../../proj/maps/floor.yaml"),
    "an output file that is a symlink": ("maps/floor.yaml", "worlds/floor.toml",
                                         "maps/floor.yaml", "../maps/floor.yaml"),
    "a map in a symlinked folder": ("mapslink/floor.yaml", "worlds/floor.toml",
                                    "mapslink/floor.yaml", "../mapslink/floor.yaml"),
    # its image is the one beside the link, as map_io finds it, not the one beside its target
    "a map YAML that is a symlink": ("other/floor.yaml", "worlds/floor.toml",
                                     "other/floor.yaml", "../other/floor.yaml"),
}


@pytest.mark.parametrize("case", sorted(LINKED))
def test_an_imported_world_names_its_map_through_symlinks(tmp_path, capsys, monkeypatch, case):
    from testbed.worlds.loading import load_world

    imported, out, named, recorded = LINKED[case]
    proj = tmp_path / "proj"
    for folder in ("maps", "worlds", "other", "../elsewhere/deep", "../maps"):
        (proj / folder).mkdir(parents=True)
    walls = np.full((10, 10), 254)
    walls[0, :] = 0
    write_map(proj / "maps", walls, name="floor")
    write_map(tmp_path / "maps", np.full((10, 10), 254), name="floor")  # a decoy
    write_pgm(proj / "other" / "floor.pgm", np.full((10, 10), 254))  # beside the link only
    (proj / "other" / "floor.yaml").symlink_to("../maps/floor.yaml")
    (proj / "mapslink").symlink_to("maps")
    (proj / "worlds" / "linked").symlink_to("../../elsewhere/deep")
    (proj / "worlds" / "floor.toml").symlink_to("../../elsewhere/floor.toml")
    monkeypatch.chdir(proj)
    assert main(["worlds", "import", imported, "--out", out]) == 0, capsys.readouterr().err
    world_file = proj / out
    assert f'yaml = "{recorded}"' in world_file.read_text()
    for path in (world_file, Path(os.path.realpath(world_file))):  # however it is reached
        world = load_world(path)
        assert world.source_map is not None
        where = (os.path.realpath(world.source_map.parent), world.source_map.name)
        assert where == (os.path.realpath((proj / named).parent), "floor.yaml")
        source = read_map(world.source_map)
        assert source.image.samefile(read_map(proj / imported).image)
        assert np.array_equal(source.cells, read_map(proj / imported).cells)
