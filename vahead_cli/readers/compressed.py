"""The decompressed bytes of a gzip, bzip2, xz or zstd file, and one-line errors for damage.

:func:`open_decompressed` opens the four compressions the same way: a binary stream of the
decompressed bytes that raises :class:`EOFError` when the file ends before the compressed
data does (a truncated file). Python's ``gzip``, ``bz2`` and ``lzma`` do that themselves;
zstandard's stream reader returns the partial data silently, so zstd files are read through
a decompression object that knows whether its frame is complete (:class:`_ZstdStream`).
Whatever reading such a stream raises (:data:`DAMAGE`) becomes one
:class:`~vahead_cli.errors.CorruptLogError` through :func:`damage_error`.
"""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import zlib
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Final

import zstandard

from vahead_cli.errors import CorruptLogError, first_line

if TYPE_CHECKING:
    from vahead_cli.readers.detect import Compression

#: What reading a damaged or truncated compressed file raises: truncation ``EOFError``; bad
#: data ``zlib.error`` (gzip), ``OSError`` (a bad gzip header or CRC, bzip2),
#: ``lzma.LZMAError`` (xz), ``zstandard.ZstdError`` (zstd).
DAMAGE: Final[tuple[type[Exception], ...]] = (
    EOFError,
    OSError,
    zlib.error,
    lzma.LZMAError,
    zstandard.ZstdError,
)
#: Compressed bytes read at a time from a zstd file [B] (zstd's recommended input size).
_ZSTD_READ_BYTES: Final = zstandard.DECOMPRESSION_RECOMMENDED_INPUT_SIZE


def open_decompressed(path: str | Path, compression: Compression) -> io.BufferedIOBase:
    """Open a compressed file for reading its decompressed bytes.

    Parameters
    ----------
    path
        The file.
    compression
        ``"gzip"``, ``"bz2"``, ``"xz"`` or ``"zstd"``.

    Returns
    -------
    io.BufferedIOBase
        The decompressed bytes; reading raises one of :data:`DAMAGE` on damaged data and
        :class:`EOFError` when the file ends inside the compressed data.
    """
    if compression == "gzip":
        return gzip.open(path, "rb")
    if compression == "bz2":
        return bz2.open(path, "rb")
    if compression == "xz":
        return lzma.open(path, "rb")
    return io.BufferedReader(_ZstdStream(Path(path).open("rb")))


def damage_error(path: str | Path, compression: Compression, err: BaseException) -> CorruptLogError:
    """The one-line error for what reading a compressed file raised (one of :data:`DAMAGE`)."""
    if isinstance(err, EOFError):
        return CorruptLogError(
            f"{path}: damaged {compression} file: truncated {compression} stream (the "
            "compressed data ends early)"
        )
    return CorruptLogError(f"{path}: damaged {compression} file: {first_line(err)}")


class _ZstdStream(io.RawIOBase):
    """The decompressed bytes of a zstd file, frame after frame; ``EOFError`` at a cut frame.

    Parameters
    ----------
    raw
        The compressed file, opened for binary reading; closed with the stream.
    """

    def __init__(self, raw: IO[bytes]) -> None:
        self._raw = raw
        self._context = zstandard.ZstdDecompressor()
        self._frame: zstandard.ZstdDecompressionObj = self._context.decompressobj()
        #: Decompressed bytes not yet handed out, from ``_offset`` on.
        self._pending = b""
        self._offset = 0

    def readable(self) -> bool:
        """Always True: the stream is for reading."""
        return True

    def readinto(self, buffer: Any) -> int:
        """Fill ``buffer`` with decompressed bytes; 0 at the end of the last frame."""
        if self._offset == len(self._pending):
            self._pending, self._offset = self._decompress_more(), 0
        view = memoryview(buffer).cast("B")
        n = min(len(view), len(self._pending) - self._offset)
        view[:n] = self._pending[self._offset : self._offset + n]
        self._offset += n
        return n

    def close(self) -> None:
        """Close the compressed file too."""
        self._raw.close()
        super().close()

    def _decompress_more(self) -> bytes:
        while True:
            if self._frame.eof:
                # a frame ended: what follows is the next frame, or the end of the file
                data = self._frame.unused_data or self._raw.read(_ZSTD_READ_BYTES)
                if not data:
                    return b""
                self._frame = self._context.decompressobj()
            else:
                data = self._raw.read(_ZSTD_READ_BYTES)
                if not data:
                    raise EOFError("the file ends inside a zstd frame")
            out = self._frame.decompress(data)
            if out:
                return bytes(out)
