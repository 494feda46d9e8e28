"""Reading a file the user named, bounded: never blocking on a named pipe, never reading past
a size limit, never reading a device as if it were a file.

Every file the testbed reads (scenarios, worlds, calibrations, maps and their images, results
files) goes through :func:`read_bounded`. It opens without blocking (``O_NONBLOCK``: a FIFO
with no writer does not hang the open), checks on the open descriptor that it is a regular
file no larger than the limit, and reads at most the limit, so a file that grows while it is
read is refused too.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

MEGABYTE = 1_000_000


class UnreadableFile(OSError):  # noqa: N818 (named as the OSErrors it joins: FileNotFound...)
    """A file that is not read: ``problem`` says why, in words for an error line ("is a named
    pipe, not a file", "is larger than 1 MB")."""

    def __init__(self, path: Path | str, problem: str) -> None:
        super().__init__(problem)
        self.path = Path(path)
        self.problem = problem

    def __str__(self) -> str:
        return self.problem


def file_kind(mode: int) -> str | None:
    """What a file of ``mode`` (``st_mode``) is, in words, if it is not a regular file or a
    folder; else None."""
    for test, words in ((stat.S_ISFIFO, "a named pipe"), (stat.S_ISCHR, "a character device"),
                        (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return words
    if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
        return None
    return "not a regular file"


def read_bounded(path: Path | str, limit: int) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.

    Raises FileNotFoundError if there is none, :class:`UnreadableFile` if it is a folder, a
    FIFO, a device or a socket or is larger than ``limit``, and OSError for what the system
    refuses (permissions, a name too long)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(path, flags)
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise UnreadableFile(path, "is a folder, not a file")
        kind = file_kind(mode)
        if kind is not None:
            raise UnreadableFile(path, f"is {kind}, not a file")
        if os.fstat(fd).st_size > limit:
            raise UnreadableFile(path, f"is larger than {_size(limit)}")
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(limit + 1 - total, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise UnreadableFile(path, f"is larger than {_size(limit)}")
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_text_bounded(path: Path | str, limit: int) -> str:
    """:func:`read_bounded`, decoded as UTF-8 (UnicodeDecodeError if it is not)."""
    return read_bounded(path, limit).decode("utf-8")


def _size(limit: int) -> str:
    if limit >= MEGABYTE and limit % MEGABYTE == 0:
        return f"{limit // MEGABYTE} MB"
    return f"{limit} bytes"
