"""Keep third-party libraries' own log lines and unraisable tracebacks off stderr.

vahead promises one line on stderr for bad input. asammdf attaches its own stream handler
and logs ``ERROR`` lines with tracebacks when a data block is damaged; python-can and
rosbags log warnings that Python's last-resort handler prints; asammdf's ``MDF4.__del__``
fails on an object whose ``__init__`` raised and Python prints "Exception ignored in ...";
asammdf also prints tracebacks of damaged blocks on stdout (``print(format_exc())``), where
they would break ``inspect --json``.
While vahead reads a file these are silenced; the reader turns the library's exception into
vahead's own error or warning instead.
"""

from __future__ import annotations

import io
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager, redirect_stdout
from typing import Any, Final

#: Loggers of the libraries the readers call.
LIBRARY_LOGGERS: Final = ("asammdf", "can", "canmatrix", "cantools", "rosbags", "mcap")


@contextmanager
def quiet_libraries(*, stdout: bool = False) -> Iterator[None]:
    """Disable the libraries' loggers and drop their unraisable errors, then restore both.

    Parameters
    ----------
    stdout
        Also discard what is printed on stdout meanwhile (only around a library's own
        calls, never around vahead's output).
    """
    loggers = [logging.getLogger(name) for name in LIBRARY_LOGGERS]
    disabled = [logger.disabled for logger in loggers]
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        module = str(getattr(unraisable.object, "__module__", "") or "")
        if module.split(".")[0] not in LIBRARY_LOGGERS:
            previous(unraisable)

    for logger in loggers:
        logger.disabled = True
    sys.unraisablehook = hook
    try:
        if stdout:
            with redirect_stdout(io.StringIO()):
                yield
        else:
            yield
    finally:
        sys.unraisablehook = previous
        for logger, was in zip(loggers, disabled, strict=True):
            logger.disabled = was
