"""Markdown tables of result rows (for stdout, the demo report and ``docs/results.md``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

__all__ = ["markdown_table"]


def markdown_table(rows: Sequence[Mapping[str, object]], columns: Sequence[str], digits: int = 3) -> str:
    """A GitHub-flavoured Markdown table of ``rows`` restricted to ``columns`` (missing cells left blank).

    Args:
        rows: dict rows (e.g. ``VPRResult.row()``).
        columns: the keys to show, in order.
        digits: decimals for floats.

    Returns:
        The table, ending with a newline.
    """

    def cell(v: object) -> str:
        if isinstance(v, float):
            return f"{v:.{digits}f}"
        return "" if v is None else str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"
