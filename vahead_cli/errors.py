"""The one error tree of vahead.

Every error a user can cause derives from :class:`VaheadError`. Its message is one line that
names the file or value, what was expected and what exists; the CLI prints it and exits 2.
Library errors are wrapped with ``raise ... from err`` so ``--debug`` still shows the cause.
"""

from __future__ import annotations


def first_line(err: BaseException) -> str:
    """The first line of an exception's text, or its type name when it has none: what a
    one-line message quotes of a library's error."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


class VaheadError(Exception):
    """Base class of every error vahead raises on bad input or configuration."""


class InputFileError(VaheadError):
    """A log or input file is missing, empty, unreadable or of an unknown format."""


class CorruptLogError(InputFileError):
    """A log is truncated, has a bad CRC, or cannot be decoded."""


class SignalMapError(VaheadError):
    """A signal map is malformed or names a topic, field or column that does not exist."""


class MissingSignalError(VaheadError):
    """A required canonical signal is absent or yields no samples."""


class FrameValidationError(VaheadError):
    """A DriveFrame violates the schema: time stamps, units or value ranges."""


class ScenarioError(VaheadError):
    """A simulation scenario name or file is invalid."""


class OutputError(VaheadError):
    """An output cannot be written: unknown format, a foreign folder in the way, an OS error."""


class TruthFileError(VaheadError):
    """A truth file is malformed or does not match the schema ``vahead.truth/1``."""


class ResultsError(VaheadError):
    """A results folder is incomplete or its files do not match their schema."""


class MissingExtraError(VaheadError):
    """An optional dependency is needed; the message names the pip extra that provides it."""

    def __init__(self, extra: str, module: str, purpose: str) -> None:
        super().__init__(
            f"{purpose} needs the optional package {module!r}: pip install 'vahead_cli[{extra}]'"
        )
        self.extra = extra
        self.module = module
