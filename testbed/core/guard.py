"""Plug-in code, run so that it cannot end the program or hang it unnoticed.

A plug-in is code the testbed calls but did not write. Three things it may do would otherwise
end or stall a run with no word of why: call ``sys.exit`` (``SystemExit``), raise
``KeyboardInterrupt`` itself, or never return. Inside :func:`plugin_code` each becomes a
:class:`PluginError`, a one-line error that names the plug-in and what it did; the run fails
as any error fails it (``testbed run`` exits 2, a sweep records the seed's error, ``testbed
check`` fails the case).

The time limit is a per-call alarm (``SIGALRM``, armed with ``setitimer``), so it costs two
system calls per call and nothing while the plug-in works. It interrupts Python code only: a
plug-in stuck inside one call of compiled code is stopped when that call returns. Signals go
to the main thread, so in any other thread (a Ray worker's) calls run without a limit.

A ``KeyboardInterrupt`` is the user's when it comes from a Ctrl-C: the command line raises a
:class:`~testbed.core.errors.Signalled` then, which passes through. Under Python's own SIGINT
handler (a script calling the API) the two cannot be told apart, and every
``KeyboardInterrupt`` passes through as an interrupt.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import math
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from testbed.core.errors import ConfigError, Signalled, printable

Where = tuple[Path, str]  # the file and field that chose a plug-in
T = TypeVar("T")


class PluginError(ConfigError):
    """A plug-in exited, raised KeyboardInterrupt itself, or ran past its time limit: named by
    the file and field that chose it (the scenario's ``estimators.mine``)."""

    def __init__(self, where: Where, plugin: str, problem: str) -> None:
        super().__init__(where[0], where[1], f"the plug-in {plugin} {problem}")
        self.where = where
        self.plugin = plugin

    def __reduce__(self) -> tuple[type[ConfigError], tuple[Path, str, str]]:
        return (ConfigError, (self.file, self.field, self.problem))


class _OutOfTime(BaseException):
    """Raised by the alarm inside plug-in code: a BaseException, so that a plug-in's own
    ``except Exception`` does not take it for one of its errors."""


_active = threading.local()  # .depth: guarded calls running in this thread


def _alarm(signum: int, frame: object) -> None:
    raise _OutOfTime


@contextlib.contextmanager
def plugin_code(where: Where, plugin: str, what: str, limit_s: float | None
                ) -> Iterator[None]:
    """The block is plug-in ``plugin``'s code doing ``what`` ("predict()", "its import"),
    chosen by ``where`` (file, field): an exit, a KeyboardInterrupt of its own, or running past
    ``limit_s`` (None: no limit) is a :class:`PluginError`. Guarded blocks nest: the outermost
    one's limit holds."""
    depth = getattr(_active, "depth", 0)
    armed = (depth == 0 and limit_s is not None and math.isfinite(limit_s)
             and threading.current_thread() is threading.main_thread()
             and signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0))
    before: Any = None
    if armed and limit_s is not None:
        before = signal.signal(signal.SIGALRM, _alarm)
        # it fires again each limit_s, should a plug-in swallow the first with a bare except
        signal.setitimer(signal.ITIMER_REAL, limit_s, limit_s)
    _active.depth = depth + 1
    try:
        yield
    except _OutOfTime:
        if depth:  # an inner block: the outermost one names the plug-in and its limit
            raise
        raise PluginError(where, plugin, f"did not return from {what} within {limit_s:g} s (the "
                                  "scenario's plugin_timeout_s)") from None
    except SystemExit as err:
        raise PluginError(where, plugin, f"exited (SystemExit({printable(repr(err.code), 80)})) in "
                                  f"{what}") from None
    except KeyboardInterrupt as err:
        if isinstance(err, Signalled) or signal.getsignal(signal.SIGINT) is \
                signal.default_int_handler:
            raise  # the user's Ctrl-C
        raise PluginError(where, plugin, f"raised KeyboardInterrupt in {what}") from None
    finally:
        _active.depth = depth
        if armed:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, before)


def guarded(where: Where, plugin: str, what: str, call: Callable[..., T],
            limit_s: float | None) -> Callable[..., T]:
    """``call``, each call of it run as plug-in code (:func:`plugin_code`)."""

    @functools.wraps(call)
    def run(*args: Any, **kwargs: Any) -> T:
        with plugin_code(where, plugin, what, limit_s):
            return call(*args, **kwargs)

    return run


def guard_methods(component: Any, where: Where, plugin: str, limit_s: float | None) -> None:
    """Run every public method ``component``'s class defines outside the testbed as plug-in
    code: each is replaced on the instance by its guarded self. A component whose instance
    takes no attributes (``__slots__``) keeps its methods as they are."""
    for name in dir(type(component)):
        if name.startswith("_"):
            continue
        member = inspect.getattr_static(type(component), name, None)
        function = member.__func__ if isinstance(member, staticmethod | classmethod) else member
        if not inspect.isfunction(function) or \
                str(getattr(function, "__module__", "")).startswith("testbed."):
            continue
        with contextlib.suppress(AttributeError, TypeError):
            setattr(component, name, guarded(where, plugin, f"{name}()",
                                             getattr(component, name), limit_s))
