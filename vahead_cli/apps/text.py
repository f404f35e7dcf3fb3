"""Plain text for the terminal and reports: tables (validate, sensitivity, regress), metrics."""

from __future__ import annotations

from collections.abc import Sequence


def text_table(
    heads: Sequence[str], rows: Sequence[Sequence[str]], *, left: frozenset[int] = frozenset({0})
) -> str:
    """``heads`` over a dashed rule over ``rows``, columns two spaces apart.

    Columns whose index is in ``left`` are left-aligned (labels), the others right-aligned
    (numbers); trailing spaces are dropped.
    """
    widths = [max(len(r[i]) for r in [heads, *rows]) for i in range(len(heads))]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(
            c.ljust(w) if i in left else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    return "\n".join([line(heads), "  ".join("-" * w for w in widths), *map(line, rows)])


def metric_text(value: float | None, *, signed: bool = False) -> str:
    """A metric value to three decimals (``+`` sign with ``signed``), ``null`` when unknown."""
    if value is None:
        return "null"
    return f"{value:+.3f}" if signed else f"{value:.3f}"
