"""Result tables in the paper's layout, as markdown and LaTeX, with the best value of each column in bold.

A table is a list of columns and a list of rows (mappings from column key to value). A column says how to
format its values and which direction is better (``"lower"``, ``"higher"`` or ``None`` for label columns).
Bold is decided on the *formatted* values, as a reader sees them: two rows that print the same number are
both bold, as in the paper's tables.

Rows averaged over seeds (:func:`aggregate_seeds`) carry ``<key>_std`` beside each mean and print as
``mean ± std``; there a cell is bold only where its mean beats every other row's by more than the two rows'
spreads together (``|m_a - m_b| > s_a + s_b``): a difference inside the seed-to-seed spread ranks nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "Column",
    "DEPTH_COLUMNS",
    "aggregate_seeds",
    "best_rows",
    "clear_of_spreads",
    "latex_table",
    "markdown_table",
]


@dataclass(frozen=True)
class Column:
    """One table column: ``key`` into each row, ``header`` for markdown and ``latex`` for LaTeX (defaults
    to ``header``), ``fmt`` for numbers, ``better`` in ``{"lower", "higher", None}``; ``spread``: print
    ``mean ± std`` where a row holds ``<key>_std`` (default: the ranked columns, those with ``better``)."""

    key: str
    header: str
    latex: str | None = None
    fmt: str = "{:.3f}"
    better: str | None = None
    spread: bool | None = None

    def __post_init__(self) -> None:
        if self.better not in ("lower", "higher", None):
            raise ValueError(f"Column {self.key!r}: better must be 'lower', 'higher' or None, got {self.better!r}")

    def format(self, value: Any) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "-"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return self.fmt.format(value)
        return str(value)

    def cell(self, row: Mapping[str, Any], plus_minus: str = "±") -> str:
        """The row's value as printed: ``mean ± std`` where the row holds a spread over seeds."""
        text = self.format(row[self.key])
        spread = row.get(f"{self.key}_std")
        shows_spread = self.better is not None if self.spread is None else self.spread
        if shows_spread and spread is not None and text != "-":
            return f"{text} {plus_minus} {self.format(spread)}"
        return text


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


def clear_of_spreads(difference: float, spread: float) -> bool:
    """Whether two means that differ by ``difference`` are told apart by rows whose standard deviations add up to
    ``spread``: the one rule of the tables (bold cells, the paper's orderings)."""
    return abs(difference) > spread


def _best_beyond_spread(column: Column, rows: Sequence[Mapping[str, Any]]) -> set[int]:
    """The row whose mean is best, if it beats every other row by more than their spreads together."""
    values = {i: (float(r[column.key]), float(r.get(f"{column.key}_std") or 0.0)) for i, r in enumerate(rows)}
    values = {i: v for i, v in values.items() if not math.isnan(v[0])}
    if not values:
        return set()
    pick = min if column.better == "lower" else max
    best = pick(values, key=lambda i: values[i][0])
    mean, spread = values[best]
    clear = all(clear_of_spreads(mean - m, spread + s) for i, (m, s) in values.items() if i != best)
    return {best} if clear else set()


def best_rows(columns: Sequence[Column], rows: Sequence[Mapping[str, Any]]) -> dict[str, set[int]]:
    """For each ranked column, the indices of the rows whose formatted value is the best one (for rows over
    seeds: the best mean, where it is clear of the spread; module docstring)."""
    _check_rows(columns, rows)
    best: dict[str, set[int]] = {}
    for column in columns:
        if column.better is None:
            continue
        if any(row.get(f"{column.key}_std") is not None for row in rows):
            best[column.key] = _best_beyond_spread(column, rows)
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
            text = column.cell(row)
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
            if column.better:
                text = column.cell(row, plus_minus=r"$\pm$")
            else:
                text = _latex_escape(column.format(row[column.key]))
            cells.append(rf"\textbf{{{text}}}" if i in best.get(column.key, ()) else text)
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if caption:
        lines.append(rf"\caption{{{_latex_escape(caption)}}}")
    if label:
        lines.append(rf"\label{{{label}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


# What a seeded row keeps of each of its runs besides seed and run folder: where and how long it trained.
_MEMBER_FIELDS = ("global_step", "wall_time_s", "host", "precision", "code", "finished_at")


def aggregate_seeds(
    runs: Sequence[Mapping[str, Any]], keys: Sequence[str], group: str = "key", seed: str = "seed"
) -> list[dict[str, Any]]:
    """Rows of the same ``group`` (e.g. a variant) over several seeds, as one row each, in first-seen order.

    Each of ``keys`` becomes the mean over the seeds, with ``<key>_std`` the sample standard deviation (ddof 1;
    ``None`` for one seed, which prints no spread) and ``<key>_per_seed`` the values; ``seeds`` lists the seeds.
    Other fields are taken from the group's first row; ``runs`` lists every member's ``seed`` and ``run_dir`` (and
    its ``global_step``, ``wall_time_s``, ``host``, ``precision``, ``code`` and ``finished_at`` where it has
    them). A run without a value for a key (``None``) makes that mean ``None``.
    """
    groups: dict[Any, list[Mapping[str, Any]]] = {}
    for run in runs:
        groups.setdefault(run[group], []).append(run)
    rows = []
    for members in groups.values():
        row = dict(members[0])
        row["seeds"] = [m.get(seed) for m in members]
        row["runs"] = [
            {"seed": m.get(seed), "run_dir": m.get("run_dir"), **{k: m[k] for k in _MEMBER_FIELDS if k in m}}
            for m in members
        ]
        for key in keys:
            values = [m.get(key) for m in members]
            row[f"{key}_per_seed"] = values
            if any(v is None for v in values):
                row[key], row[f"{key}_std"] = None, None
                continue
            mean = math.fsum(values) / len(values)
            if len(values) == 1:
                # One seed has no spread to show: "± 0.000" would claim one; the cell prints the value alone.
                row[key], row[f"{key}_std"] = mean, None
                continue
            variance = math.fsum((v - mean) ** 2 for v in values) / (len(values) - 1)
            row[key], row[f"{key}_std"] = mean, math.sqrt(variance)
        rows.append(row)
    return rows
