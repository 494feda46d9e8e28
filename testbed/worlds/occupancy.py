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
its scaling is exactly map_io's whatever the Pillow version; PNG by Pillow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.config.fields import Fields
from testbed.core.errors import ConfigError

FREE, OCCUPIED, UNKNOWN = 0, 100, -1
MODES = ("trinary", "scale", "raw")
MAX_MAP_CELLS = 25_000_000  # a 5000 x 5000 image: 50 m at 1 cm, 250 m at 5 cm
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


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
    image = Path(image_name) if image_name.startswith("/") else path.parent / image_name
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
        raise fields.error("mode", f"must be one of {', '.join(MODES)}, not {mode!r}")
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
    raise fields.error("negate", f"must be 0, 1, true or false, not {_shown(value)}")


def _shown(value: Any) -> str:
    """A YAML value in an error, never more than a short number or word."""
    if isinstance(value, bool | int | float) and len(repr(value)) <= 24:
        return repr(value)
    return f"a {type(value).__name__}"


def _yaml_loader() -> Any:
    """PyYAML's safe loader as map_server's yaml-cpp reads a map file: YAML 1.2's numbers
    (``1e-3`` is a number, not the string YAML 1.1 makes of it), and a key given twice is an
    error rather than the last one winning."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} is "
                                                            "given twice", key_node.start_mark)
                seen.add(key)
            return super().construct_mapping(node, deep)

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(
        r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"), list("-+0123456789."))
    return Loader


def _yaml_document(path: Path) -> dict[str, Any]:
    import yaml

    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(path, "", "no such map file") from None
    except OSError as err:
        raise ConfigError(path, "", f"cannot read: {err.strerror or err}") from None
    if len(text) > 1_000_000:
        raise ConfigError(path, "", "is not a map_server YAML file: larger than 1 MB")
    try:
        document = yaml.load(text.decode("utf-8"), Loader=_yaml_loader())
    except UnicodeDecodeError:
        raise ConfigError(path, "", "is not a map_server YAML file: not UTF-8 text") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        problem = str(getattr(err, "problem", ""))
        if problem.endswith("is given twice"):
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
    try:
        with image.open("rb") as handle:
            head = handle.read(8)
    except FileNotFoundError:
        raise ConfigError(source, key, f"no such image file: {image}") from None
    except OSError as err:
        raise ConfigError(source, key, f"cannot read {image}: {err.strerror or err}") from None
    if head[:2] in (b"P2", b"P5"):
        shade, alpha = _read_pgm(image, source, key), None
    elif head == PNG_SIGNATURE:
        shade, alpha = _read_png(image, source, key)
    else:
        raise ConfigError(source, key, f"{image} is not a PGM (P2 or P5) or PNG image")
    if shade.size == 0:
        raise ConfigError(source, key, f"{image} has no pixels")
    return shade, alpha


def _read_pgm(image: Path, source: Path, key: str) -> NDArray[np.float64]:
    data = image.read_bytes()
    fields: list[bytes] = []
    at = 0
    while len(fields) < 4:  # magic, width, height, maxval; comments run to the line's end
        while at < len(data) and data[at:at + 1].isspace():
            at += 1
        if at < len(data) and data[at:at + 1] == b"#":
            while at < len(data) and data[at:at + 1] not in (b"\n", b"\r"):
                at += 1
            continue
        start = at
        while at < len(data) and not data[at:at + 1].isspace() and data[at:at + 1] != b"#":
            at += 1
        if start == at:
            raise ConfigError(source, key, f"{image}: a PGM header that ends early")
        fields.append(data[start:at])
    try:
        width, height, maxval = (int(f) for f in fields[1:])
    except ValueError:
        raise ConfigError(source, key, f"{image}: a PGM header that is not numbers") from None
    if not (width > 0 and height > 0 and 0 < maxval <= 65535):
        raise ConfigError(source, key, f"{image}: a PGM of {width} x {height} pixels with "
                          f"maxval {maxval}")
    _check_size(width, height, image, source, key)
    if fields[0] == b"P5":
        at += 1  # the one whitespace character after maxval
        size = 2 if maxval > 255 else 1
        raw = data[at:at + width * height * size]
        if len(raw) < width * height * size:
            raise ConfigError(source, key, f"{image}: the PGM's pixels end early")
        values = np.frombuffer(raw, dtype=">u2" if size == 2 else np.uint8).astype(float)
    else:
        words = data[at:].split()
        if len(words) < width * height:
            raise ConfigError(source, key, f"{image}: the PGM's pixels end early")
        try:
            values = np.array([int(w) for w in words[:width * height]], dtype=float)
        except ValueError:
            raise ConfigError(source, key, f"{image}: a P2 pixel that is not a number") from None
    if np.any(values > maxval):
        raise ConfigError(source, key, f"{image}: a pixel above the PGM's maxval {maxval}")
    # GraphicsMagick (map_io's reader) scales every depth to 16 bits, rounding
    return np.rint(values * 65535.0 / maxval).reshape(height, width) / 65535.0


def _read_png(image: Path, source: Path, key: str) -> tuple[NDArray[np.float64],
                                                            NDArray[np.float64] | None]:
    from PIL import Image

    Image.MAX_IMAGE_PIXELS = MAX_MAP_CELLS
    try:
        with Image.open(image) as picture:
            _check_size(picture.width, picture.height, image, source, key)
            picture.load()
            return _png_channels(picture)
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise ConfigError(source, key, f"{image}: more than {MAX_MAP_CELLS} pixels") from None
    except (OSError, SyntaxError, ValueError) as err:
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


def _check_size(width: int, height: int, image: Path, source: Path, key: str) -> None:
    if width * height > MAX_MAP_CELLS:
        raise ConfigError(source, key, f"{image}: {width} x {height} pixels is more than "
                          f"{MAX_MAP_CELLS} (a map of {math.isqrt(MAX_MAP_CELLS)} pixels "
                          "square)")
