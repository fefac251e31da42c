"""Result tables in the paper's layout, as markdown and LaTeX, with the best value of each column in bold.

A table is a list of columns and a list of rows (mappings from column key to value). A column says how to
format its values and which direction is better (``"lower"``, ``"higher"`` or ``None`` for label columns).
Bold is decided on the *formatted* values, as a reader sees them: two rows that print the same number are
both bold, as in the paper's tables.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Column", "DEPTH_COLUMNS", "best_rows", "latex_table", "markdown_table"]


@dataclass(frozen=True)
class Column:
    """One table column: ``key`` into each row, ``header`` for markdown and ``latex`` for LaTeX (defaults
    to ``header``), ``fmt`` for numbers, ``better`` in ``{"lower", "higher", None}``."""

    key: str
    header: str
    latex: str | None = None
    fmt: str = "{:.3f}"
    better: str | None = None

    def __post_init__(self) -> None:
        if self.better not in ("lower", "higher", None):
            raise ValueError(f"Column {self.key!r}: better must be 'lower', 'higher' or None, got {self.better!r}")

    def format(self, value: Any) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "-"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return self.fmt.format(value)
        return str(value)


# The depth columns of the paper's Table 1 (and of Fig. 3, which drops RMSE).
DEPTH_COLUMNS = (
    Column("abs_rel", "Abs Rel", better="lower"),
    Column("sq_rel", "Sq Rel", better="lower"),
    Column("rmse", "RMSE", better="lower"),
    Column("rmse_log", "RMSE log", better="lower"),
    Column("a1", "δ<1.25", r"$\delta < 1.25$", better="higher"),
    Column("a2", "δ<1.25²", r"$\delta < 1.25^2$", better="higher"),
    Column("a3", "δ<1.25³", r"$\delta < 1.25^3$", better="higher"),
)


def _check_rows(columns: Sequence[Column], rows: Sequence[Mapping[str, Any]]) -> None:
    for i, row in enumerate(rows):
        missing = [c.key for c in columns if c.key not in row]
        if missing:
            raise KeyError(f"table row {i} has no value for column(s) {missing}; it has {sorted(row)}")


def best_rows(columns: Sequence[Column], rows: Sequence[Mapping[str, Any]]) -> dict[str, set[int]]:
    """For each ranked column, the indices of the rows whose formatted value is the best one."""
    _check_rows(columns, rows)
    best: dict[str, set[int]] = {}
    for column in columns:
        if column.better is None:
            continue
        shown = {}
        for i, row in enumerate(rows):
            text = column.format(row[column.key])
            if text != "-":
                shown[i] = float(text)
        if not shown:
            best[column.key] = set()
            continue
        target = (min if column.better == "lower" else max)(shown.values())
        best[column.key] = {i for i, v in shown.items() if v == target}
    return best


def markdown_table(columns: Sequence[Column], rows: Sequence[Mapping[str, Any]]) -> str:
    """A GitHub markdown table; ranked columns right-aligned, their best values in ``**bold**``."""
    best = best_rows(columns, rows)
    lines = [
        "| " + " | ".join(c.header for c in columns) + " |",
        "|" + "|".join("---:" if c.better else "---" for c in columns) + "|",
    ]
    for i, row in enumerate(rows):
        cells = []
        for column in columns:
            text = column.format(row[column.key])
            cells.append(f"**{text}**" if i in best.get(column.key, ()) else text)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _latex_escape(text: str) -> str:
    for char, escaped in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#")):
        text = text.replace(char, escaped)
    return text


def latex_table(
    columns: Sequence[Column], rows: Sequence[Mapping[str, Any]], caption: str | None = None, label: str | None = None
) -> str:
    """A booktabs ``table`` environment; the first column left-aligned, the others centred, best in bold."""
    best = best_rows(columns, rows)
    spec = "l" + "c" * (len(columns) - 1)
    lines = [r"\begin{table}[t]", r"\centering", rf"\begin{{tabular}}{{{spec}}}", r"\toprule"]
    lines.append(" & ".join(c.latex or _latex_escape(c.header) for c in columns) + r" \\")
    lines.append(r"\midrule")
    for i, row in enumerate(rows):
        cells = []
        for column in columns:
            text = column.format(row[column.key])
            text = text if column.better else _latex_escape(text)
            cells.append(rf"\textbf{{{text}}}" if i in best.get(column.key, ()) else text)
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if caption:
        lines.append(rf"\caption{{{_latex_escape(caption)}}}")
    if label:
        lines.append(rf"\label{{{label}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"
