"""A progress bar on stderr for logs that take more than a moment to read.

Uses tqdm. The bar appears only when stderr is a terminal and only after the read has taken
``delay_s``; its total is the number of messages to read when the file says it (MCAP summary
statistics, bag indexes and metadata), else it counts without a total.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Final, TextIO

#: Reads shorter than this [s] show no bar at all: a flash of a bar is noise.
DEFAULT_DELAY_S: Final = 0.5
#: Counts are passed to tqdm in batches: one tqdm call per message would cost more than
#: decoding a small message.
_BATCH: Final = 256


@dataclass(frozen=True, kw_only=True)
class ProgressSettings:
    """When and how the bar is shown."""

    #: Wait [s] before the bar appears (tqdm ``delay``).
    delay_s: float = DEFAULT_DELAY_S
    #: Least time [s] between redraws (tqdm ``mininterval``): 5 redraws per second.
    refresh_s: float = 0.2


class Progress:
    """A message counter that draws a bar when enabled and stderr is a terminal.

    Parameters
    ----------
    description
        Text before the bar (the file name).
    total
        Messages expected, or None when unknown.
    enabled
        False for a silent counter.
    unit
        Unit shown beside the count.
    stream
        Where to draw; default ``sys.stderr``.
    settings
        Delay and refresh.
    """

    def __init__(
        self,
        description: str,
        *,
        total: int | None = None,
        enabled: bool = True,
        unit: str = "msg",
        stream: TextIO | None = None,
        settings: ProgressSettings = ProgressSettings(),
    ) -> None:
        out = stream if stream is not None else sys.stderr
        self.count = 0
        self._pending = 0
        self._bar: Any = None
        if enabled and is_terminal(out):
            from tqdm import tqdm

            self._bar = tqdm(
                desc=description,
                total=total,
                unit=unit,
                unit_scale=True,
                file=out,
                delay=settings.delay_s,
                mininterval=settings.refresh_s,
                leave=False,
                dynamic_ncols=True,
            )

    @property
    def visible(self) -> bool:
        """True when a bar is drawn (enabled and on a terminal)."""
        return self._bar is not None

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items."""
        self.count += n
        if self._bar is not None:
            self._pending += n
            if self._pending >= _BATCH:
                self._bar.update(self._pending)
                self._pending = 0

    def close(self) -> None:
        """Remove the bar."""
        if self._bar is not None:
            self._bar.update(self._pending)
            self._pending = 0
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is an open terminal (False for files, pipes and closed streams)."""
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if isatty is not None else False
    except ValueError:  # closed stream
        return False
