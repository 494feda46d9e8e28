"""Network addresses: whether something answers at one, checked before a long run relies on
it (a Ray cluster for a sweep, a Rerun viewer for a streamed recording), since their clients
would otherwise retry in silence for minutes; and where a Rerun viewer listens."""

from __future__ import annotations

import socket
from urllib.parse import urlsplit

RERUN_VIEWER_PORT = 9876  # a Rerun viewer's own default


def rerun_viewer_url(port: int = RERUN_VIEWER_PORT) -> str:
    """The gRPC URL a recording streams to for a Rerun viewer on this machine at ``port``."""
    return f"rerun+http://127.0.0.1:{port}/proxy"


def host_and_port(address: str) -> tuple[str, int] | None:
    """``host, port`` of ``host:port`` or of a URL with an explicit port (``ray://h:p``,
    ``rerun+http://h:p/proxy``); None for any other form (such as Ray's ``auto``)."""
    if "://" in address:
        parts = urlsplit(address)
        try:
            port = parts.port
        except ValueError:
            return None
        return (parts.hostname, port) if parts.hostname and port else None
    host, _, digits = address.rpartition(":")
    return (host, int(digits)) if host and digits.isdigit() else None


def unreachable(address: str, timeout_s: float = 5.0) -> str | None:
    """Why nothing answers at ``address`` (its host and port take no TCP connection), or None
    if something does or the address names no host and port."""
    target = host_and_port(address)
    if target is None:
        return None
    try:
        socket.create_connection(target, timeout=timeout_s).close()
    except OSError as err:
        return str(err.strerror or err)
    return None
