"""Occupancy-grid maps in the ROS map_server format: a YAML file and a PGM or PNG image.

They are read as Nav2's ``nav2_map_server`` (``map_io.cpp``) of ROS 2 Humble reads them:

- The YAML's ``image`` (a path relative to the YAML's folder, or absolute), ``resolution``
  [m/cell], ``origin`` [x, y, yaw] (the lower-left cell's corner), ``negate``,
  ``occupied_thresh`` and ``free_thresh`` are required, ``mode`` is ``trinary`` (default),
  ``scale`` or ``raw``; other keys are ignored, as map_io ignores them. A yaw other than 0 is
  an error here: map_io only records it and keeps the pixels unrotated, so a world built from
  the pixels would be turned against the map's frame.
- Each pixel's shade is the mean of its red, green and blue, 0-1 (a grey image's grey; a
  16-bit one at full depth, a PGM of another ``maxval`` scaled to it). In ``trinary`` mode
  an image with alpha has its alpha averaged in as a fourth channel, as Humble's map_io does.
- ``p`` is ``1 - shade`` (``shade`` if ``negate``); ``p > occupied_thresh`` is occupied (100),
  else ``p < free_thresh`` is free (0), else unknown (-1). ``scale`` puts a value between
  them at ``rint(100 (p - free) / (occupied - free))``, and a pixel that is not opaque is
  unknown; ``raw`` takes ``round(255 shade)`` as the value, unknown above 100.
- The image's top row is the map's highest row: row 0 of :attr:`OccupancyMap.cells` is the
  bottom one, at the origin's y.

Nav2 from Jazzy on differs from Humble in three ways that only coloured, translucent or
threshold-straddling pixels see: a Rec. 601 luma instead of the channel mean, comparisons
that include the thresholds, and any pixel that is not opaque unknown in ``trinary`` too.

PGM (P2 and P5, 8 or 16 bits, any ``maxval``) is read by this module's own few lines, so that
its scaling is exactly map_io's whatever the Pillow version; PNG by Pillow. Neither file is
read if it is not a regular file (a named pipe, a device) or is larger than it could be (the
YAML 1 MB, the image :data:`MAX_IMAGE_BYTES`), and an image of more than
:data:`MAX_MAP_CELLS` pixels is refused before its pixels are.
"""

from __future__ import annotations

import io
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.config.fields import Fields
from testbed.core.errors import QUOTE_LIMIT, ConfigError, quoted
from testbed.core.files import UnreadableFile, read_bounded

FREE, OCCUPIED, UNKNOWN = 0, 100, -1
MODES = ("trinary", "scale", "raw")
MAX_MAP_CELLS = 25_000_000  # a 5000 x 5000 image: 50 m at 1 cm, 250 m at 5 cm
MAX_YAML_BYTES = 1_000_000
MAX_IMAGE_BYTES = 256_000_000  # that many cells of 16 bits are 50 MB, written out (P2) 150 MB
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PGM_GAP = re.compile(rb"\s*+(?:#[^\r\n]*+\s*+)*+")  # whitespace and comments to the line's end
PGM_WORD = re.compile(rb"[^\s#]*+")


@dataclass(frozen=True)
class OccupancyMap:
    """A map_server map as map_io reads it."""

    path: Path  # the YAML file
    image: Path
    cells: NDArray[np.int8]  # (rows, cols): -1 unknown, 0 free .. 100 occupied; row 0 at the bottom
    resolution: float  # [m] a cell's side
    origin: tuple[float, float]  # [m] the lower-left corner of cell (0, 0)
    mode: str

    @property
    def bounds_min(self) -> tuple[float, float]:
        return self.origin

    @property
    def bounds_max(self) -> tuple[float, float]:
        rows, cols = self.cells.shape
        return (self.origin[0] + cols * self.resolution, self.origin[1] + rows * self.resolution)


def read_map(path: Path) -> OccupancyMap:
    """Read a map_server YAML file and its image; any problem is a one-line ConfigError
    naming the file and the key."""
    fields = Fields(_yaml_document(path), path)
    image_name = fields.string("image")
    if not image_name:
        raise fields.error("image", "is empty")
    if not image_name.isprintable() or len(image_name) > 4096:
        raise fields.error("image", "must be a file name of printable characters (at most 4096)")
    image = _image_path(path, image_name)
    resolution = fields.number("resolution", positive=True, maximum=1000.0)
    x, y, yaw = fields.vector("origin", 3)
    for i, value in enumerate((x, y)):
        if abs(value) > 1e6:
            raise fields.error(f"origin[{i}]", f"must lie within +/-1e6 m, not {value:g}")
    if yaw != 0.0:
        raise fields.error("origin[2]", f"a rotated map (yaw {yaw:g} rad) is not supported: "
                           "map_io keeps its pixels unrotated, so a world built from them "
                           "would lie turned against the map; rotate the image and set the "
                           "yaw to 0")
    negate = _negate(fields)
    occupied = fields.number("occupied_thresh", minimum=0.0, maximum=1.0)
    free = fields.number("free_thresh", minimum=0.0, maximum=1.0)
    if free >= occupied:
        raise fields.error("free_thresh", f"must be below occupied_thresh ({occupied:g}), "
                           f"not {free:g}")
    mode = fields.string("mode", "trinary").lower()
    if mode not in MODES:
        raise fields.error("mode", f"must be one of {', '.join(MODES)}, not {quoted(mode)}")
    shade, alpha = read_image(image, (path, "image"))
    return OccupancyMap(path, image, classify(shade, alpha, mode, negate, occupied, free),
                        resolution, (x, y), mode)


def classify(shade: NDArray[np.float64], alpha: NDArray[np.float64] | None, mode: str,
             negate: bool, occupied: float, free: float) -> NDArray[np.int8]:
    """Cells from the image's shades (rows, cols) 0-1, top row first, and its alpha (None:
    opaque), as map_io's ``mode`` makes them; returned bottom row first."""
    if mode == "raw":
        value = np.rint(255.0 * shade)
        cells = np.where(value <= 100, value, UNKNOWN)
    else:
        seen = shade
        if mode == "trinary" and alpha is not None:
            seen = (3.0 * shade + alpha) / 4.0  # alpha as a fourth channel in the mean
        p = seen if negate else 1.0 - seen
        cells = np.full(shade.shape, UNKNOWN, dtype=float)
        if mode == "scale":
            between = np.rint(100.0 * (p - free) / (occupied - free))
            cells = np.where((p >= free) & (p <= occupied), between, cells)
        cells = np.where(p < free, FREE, cells)
        cells = np.where(p > occupied, OCCUPIED, cells)
        if mode == "scale" and alpha is not None:
            cells = np.where(alpha < 1.0, UNKNOWN, cells)
    return np.ascontiguousarray(cells[::-1].astype(np.int8))


def _negate(fields: Fields) -> bool:
    value = fields.raw("negate")
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return value != 0
    raise fields.error("negate", f"must be 0, 1, true or false, not {quoted(value)}")


def _shown(path: Path) -> str:
    """A path in an error: whole, or its end if it is long (an image's name in the YAML may
    be 4096 characters)."""
    text = str(path)
    return text if len(text) <= 2 * QUOTE_LIMIT else f"...{text[-QUOTE_LIMIT:]}"


def _yaml_loader() -> Any:
    """PyYAML's safe loader as map_server's yaml-cpp reads a map file: YAML 1.2's numbers
    (``1e-3`` is a number, not the string YAML 1.1 makes of it), and a key given twice is an
    error rather than the last one winning; so are a key that is not a name and a value that
    its tag or form cannot make (``!!int abc``, ``2001-13-45``)."""
    import yaml

    class Loader(yaml.SafeLoader):
        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    hash(key)  # a set passes "in" (as a frozenset) but cannot be added
                    given_twice = key in seen
                except TypeError:  # a list, a mapping or a set as a key
                    raise yaml.constructor.ConstructorError(
                        None, None, "a key that is not a name", key_node.start_mark) from None
                if given_twice:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"the key {quoted(key)} is given twice", key_node.start_mark)
                seen.add(key)
            return super().construct_mapping(node, deep)

        def construct_object(self, node: Any, deep: bool = False) -> Any:
            try:
                return super().construct_object(node, deep)
            except ValueError:  # "!!int abc", "2001-13-45", an integer of 5000 digits
                kind = {"int": "an integer", "float": "a number", "timestamp": "a date"}.get(
                    str(node.tag).rpartition(":")[2], "a value")
                raise yaml.constructor.ConstructorError(
                    None, None, f"{kind} that cannot be read", node.start_mark) from None

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(
        r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"), list("-+0123456789."))
    return Loader


def _yaml_document(path: Path) -> dict[str, Any]:
    import yaml

    try:
        text = read_bounded(path, MAX_YAML_BYTES)
    except FileNotFoundError:
        raise ConfigError(path, "", "no such map file") from None
    except UnreadableFile as err:
        raise ConfigError(path, "", err.problem) from None
    except OSError as err:
        raise ConfigError(path, "", f"cannot read: {err.strerror or err}") from None
    try:
        document = yaml.load(text.decode("utf-8"), Loader=_yaml_loader())
    except UnicodeDecodeError:
        raise ConfigError(path, "", "is not a map_server YAML file: not UTF-8 text") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        problem = str(getattr(err, "problem", ""))
        if problem.endswith(("is given twice", "is not a name", "cannot be read")):
            raise ConfigError(path, "", f"{problem}{where}") from None
        raise ConfigError(path, "", f"is not valid YAML{where}") from None
    except RecursionError:
        raise ConfigError(path, "", "is not a map_server YAML file: nested too deeply") from None
    if document is None:
        raise ConfigError(path, "", "the file is empty")
    if not isinstance(document, dict) or not all(isinstance(k, str) for k in document):
        raise ConfigError(path, "", "is not a map_server YAML file: not a mapping of keys")
    return document


def read_image(image: Path, named_by: tuple[Path, str]) -> tuple[NDArray[np.float64],
                                                                NDArray[np.float64] | None]:
    """The image's shades (rows, cols), 0-1 (the mean of red, green and blue), top row first,
    and its alpha 0-1 (None if it has none). ``named_by``: the file and key that named it, for
    the errors."""
    source, key = named_by
    shown = _shown(image)
    try:
        data = read_bounded(image, MAX_IMAGE_BYTES)
    except FileNotFoundError:
        raise ConfigError(source, key, f"no such image file: {shown}") from None
    except UnreadableFile as err:
        raise ConfigError(source, key, f"{shown} {err.problem}") from None
    except OSError as err:
        raise ConfigError(source, key, f"cannot read {shown}: {err.strerror or err}") from None
    if data[:2] in (b"P2", b"P5"):
        shade, alpha = _read_pgm(data, shown, source, key), None
    elif data[:8] == PNG_SIGNATURE:
        shade, alpha = _read_png(data, shown, source, key)
    else:
        raise ConfigError(source, key, f"{shown} is not a PGM (P2 or P5) or PNG image")
    if shade.size == 0:
        raise ConfigError(source, key, f"{shown} has no pixels")
    return shade, alpha


def _read_pgm(data: bytes, image: str, source: Path, key: str) -> NDArray[np.float64]:
    fields: list[bytes] = []
    at = 0
    while len(fields) < 4:  # magic, width, height, maxval; comments run to the line's end
        at = _match_end(PGM_GAP, data, at)
        end = _match_end(PGM_WORD, data, at)
        if end == at:
            raise ConfigError(source, key, f"{image}: a PGM header that ends early")
        fields.append(data[at:end])
        at = end
    try:
        width, height, maxval = (int(f) for f in fields[1:])
    except ValueError:
        raise ConfigError(source, key, f"{image}: a PGM header that is not numbers") from None
    if not (width > 0 and height > 0 and 0 < maxval <= 65535):
        raise ConfigError(source, key, f"{image}: a PGM of {quoted(width)} x {quoted(height)} "
                          f"pixels with maxval {quoted(maxval)}")
    _check_size(width, height, image, source, key)
    if fields[0] == b"P5":
        at += 1  # the one whitespace character after maxval
        size = 2 if maxval > 255 else 1
        raw = data[at:at + width * height * size]
        if len(raw) < width * height * size:
            raise ConfigError(source, key, f"{image}: the PGM's pixels end early")
        values = np.frombuffer(raw, dtype=">u2" if size == 2 else np.uint8).astype(float)
    else:
        values = _plain_pixels(data[at:], width * height, image, source, key)
    if np.any(values > maxval):
        raise ConfigError(source, key, f"{image}: a pixel above the PGM's maxval {maxval}")
    # GraphicsMagick (map_io's reader) scales every depth to 16 bits, rounding
    return np.rint(values * 65535.0 / maxval).reshape(height, width) / 65535.0


def _match_end(pattern: re.Pattern[bytes], data: bytes, at: int) -> int:
    match = pattern.match(data, at)
    return match.end() if match is not None else at


def _plain_pixels(data: bytes, count: int, image: str, source: Path,
                  key: str) -> NDArray[np.float64]:
    """The first ``count`` pixels of a plain (P2) PGM: decimal numbers apart by whitespace."""
    words = data.split(None, count)[:count]
    if len(words) < count:
        raise ConfigError(source, key, f"{image}: the PGM's pixels end early")
    if not b"".join(words).isdigit():
        word = next(w for w in words if not w.isdigit())
        negative = word.startswith(b"-") and word[1:].isdigit()
        raise ConfigError(source, key, f"{image}: a P2 pixel that is "
                          f"{'negative' if negative else 'not a number'}: "
                          f"{quoted(word.decode('latin-1'))}")
    try:
        return np.array([int(w) for w in words], dtype=float)
    except (ValueError, OverflowError):  # more digits than Python converts, or a float holds
        raise ConfigError(source, key, f"{image}: a P2 pixel of more digits than any "
                          "maxval") from None


def _read_png(data: bytes, image: str, source: Path, key: str) -> tuple[
        NDArray[np.float64], NDArray[np.float64] | None]:
    from PIL import Image

    Image.MAX_IMAGE_PIXELS = MAX_MAP_CELLS
    try:
        with warnings.catch_warnings():  # DecompressionBombWarning: _check_size says it
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data)) as picture:
                _check_size(picture.width, picture.height, image, source, key)
                picture.load()
                return _png_channels(picture)
    except Image.DecompressionBombError:
        raise ConfigError(source, key, f"{image}: more than {MAX_MAP_CELLS} pixels") from None
    except (OSError, SyntaxError, ValueError, EOFError) as err:
        raise ConfigError(source, key, f"{image}: not a PNG image Pillow can read "
                          f"({type(err).__name__})") from None


def _png_channels(picture: Any) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    mode = picture.mode
    if mode in ("I;16", "I;16B", "I;16L", "I"):  # 16-bit grey
        grey = np.asarray(picture, dtype=float)
        return np.clip(grey, 0, 65535) / 65535.0, None
    if mode == "P":
        picture = picture.convert("RGBA" if "transparency" in picture.info else "RGB")
        mode = picture.mode
    if mode == "1":
        picture, mode = picture.convert("L"), "L"
    if mode not in ("L", "LA", "RGB", "RGBA"):
        picture, mode = picture.convert("RGBA"), "RGBA"
    pixels = np.asarray(picture, dtype=float) / 255.0
    if mode == "L":
        return pixels, None
    if mode == "LA":
        return pixels[..., 0], pixels[..., 1]
    shade = pixels[..., :3].mean(axis=2)
    return shade, (pixels[..., 3] if mode == "RGBA" else None)


def _check_size(width: int, height: int, image: str, source: Path, key: str) -> None:
    if width * height > MAX_MAP_CELLS:
        raise ConfigError(source, key, f"{image}: {quoted(width)} x {quoted(height)} pixels is "
                          f"more than {MAX_MAP_CELLS} (a map of {math.isqrt(MAX_MAP_CELLS)} "
                          "pixels square)")


def map_image(path: Path) -> Path | None:
    """The image the map_server YAML file ``path`` names, where :func:`read_map` looks for it;
    None if the YAML cannot be read or names none (:func:`read_map` says why)."""
    try:
        image_name = _yaml_document(path).get("image")
    except ConfigError:
        return None
    if not isinstance(image_name, str) or not image_name:
        return None
    return _image_path(path, image_name)


def _image_path(path: Path, image_name: str) -> Path:
    """Where the image that the map YAML ``path`` names ``image_name`` is: absolute, or
    relative to the YAML's folder, as map_io takes it."""
    return Path(image_name) if image_name.startswith("/") else path.parent / image_name
