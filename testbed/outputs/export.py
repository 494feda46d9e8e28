"""Files the testbed writes: results JSON, TUM trajectories and per-step CSV, each written
atomically.

A file is written to a temporary name beside its target and renamed into place, so a reader
(or a crash) never sees half a file.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from testbed.core.files import file_kind
from testbed.core.geometry import quaternion_from_yaw
from testbed.loop.replay import ReplayResult
from testbed.loop.trace import RunResult
from testbed.models import wrap_angle

TEMPORARY_NAME_EXTRA = 14  # bytes a file's temporary name adds: ".NAME.", 8 random, ".tmp"


@contextlib.contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """A temporary path beside ``target``; renamed onto it when the block ends without error."""
    refuse_special(target)
    tmp = temporary_beside(target)
    try:
        yield tmp
        refuse_special(target)  # it may have become one while the file was written
        try:
            os.replace(tmp, target)
        except OSError as err:
            raise OSError(err.errno, err.strerror, str(target)) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def refuse_special(target: Path) -> None:
    """An OSError if ``target`` is there and is a device, a named pipe or a socket: renaming a
    file onto it would replace it (``/dev/full`` a regular file, as root)."""
    try:
        mode = os.lstat(target).st_mode
    except OSError:
        return
    kind = None if stat.S_ISLNK(mode) else file_kind(mode)
    if kind is not None and not stat.S_ISDIR(mode):
        raise OSError(errno.EEXIST, f"it is {kind}, not a file", str(target))


def temporary_beside(target: Path) -> Path:
    """A new empty file beside ``target`` (its folder made if need be), with the permissions
    an ordinary new file would have, not mkstemp's 0600; renamed onto ``target`` once whole."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                   dir=target.parent)
    except OSError as err:  # say which file could not be written, not the temporary's name
        raise OSError(err.errno, err.strerror, str(target)) from None
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return Path(tmp)


@contextlib.contextmanager
def atomic_text(target: Path) -> Iterator[IO[str]]:
    """A text file handle whose content replaces ``target`` only once fully written."""
    with atomic_path(target) as tmp, tmp.open("w", encoding="utf-8") as handle:
        yield handle
        handle.flush()
        os.fsync(handle.fileno())


def write_json(target: Path, data: dict[str, Any]) -> None:
    """``data`` as JSON, a number that is not finite (an estimator's that failed) as null:
    JSON has no NaN, and a reader takes null for "no value"."""
    with atomic_text(target) as handle:
        json.dump(finite_or_null(data), handle, indent=2, sort_keys=False, allow_nan=False)
        handle.write("\n")


def finite_or_null(value: Any) -> Any:
    """``value`` with every float that is not finite, however deep, replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite_or_null(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_null(item) for item in value]
    return value


def write_tum(target: Path, times: NDArray[np.float64], poses: NDArray[np.float64]) -> None:
    """A planar trajectory (k, 3) in the TUM format: ``t x y z qx qy qz qw`` per line."""
    quaternions = quaternion_from_yaw(np.asarray(poses)[:, 2])
    with atomic_text(target) as handle:
        for t, (x, y, _), (_, _, qz, qw) in zip(times, poses, quaternions, strict=True):
            handle.write(f"{t:.6f} {x:.9f} {y:.9f} 0 0 0 {qz:.9f} {qw:.9f}\n")


def write_steps_csv(target: Path, times: NDArray[np.float64], truth: NDArray[np.float64],
                    estimates: dict[str, NDArray[np.float64]]) -> None:
    """One row per control tick: the truth, then each estimate and its errors (heading errors
    wrapped) [s, m, rad]."""
    names = list(estimates)
    header = ["t", "true_x", "true_y", "true_theta"]
    for name in names:
        header += [f"{name}_{c}" for c in ("x", "y", "theta", "error_x", "error_y",
                                            "error_theta")]
    columns = [times[:, None], truth]
    for name in names:
        error = estimates[name] - truth
        error[:, 2] = wrap_angle(error[:, 2])
        columns += [estimates[name], error]
    table = np.hstack(columns)
    with atomic_text(target) as handle:
        handle.write(",".join(header) + "\n")
        np.savetxt(handle, table, delimiter=",", fmt="%.9g")


def write_trajectories(result: RunResult | ReplayResult, tum_dir: Path | None = None,
                       csv_path: Path | None = None) -> None:
    """A run's (or a replay's) TUM files (``truth.tum``, one ``NAME.tum`` per estimator) and
    per-step CSV."""
    if tum_dir is not None:
        write_tum(tum_dir / "truth.tum", result.times, result.truth)
        for name, estimate in result.estimates.items():
            write_tum(tum_dir / f"{name}.tum", result.times, estimate)
    if csv_path is not None:
        write_steps_csv(csv_path, result.times, result.truth, result.estimates)
