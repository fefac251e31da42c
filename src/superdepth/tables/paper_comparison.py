"""A measured table beside a paper's: the numbers side by side, and which of the paper's orderings hold.

Numbers measured on another dataset (the synthetic world) or at another size do not compare with a paper's in
absolute terms; what can be reproduced is the paper's *orderings*: for every pair of rows and every ranked column,
the paper says which row is better. An ordering is **reproduced** where the measured means differ in the same
direction by more than the two rows' seed spreads together (the rule the tables use for bold), **within the
spreads** where the means' difference is smaller than that, and **reversed** where they differ the other way by
more than the spreads. With one seed there is no spread, and only the direction is reported. Pairs the paper gives
the same value are ties and are left out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

from superdepth.tables.formatting import Column, clear_of_spreads

__all__ = ["VERDICTS", "Ordering", "check_paper_numbers", "comparison_markdown", "compare_orderings"]

# What a paper's ordering became in the measured table, in the order the summary lists them.
VERDICTS = (
    "reproduced",
    "same direction, within the spreads",
    "reversed, within the spreads",
    "reversed beyond the spreads",
    "same direction (one seed)",
    "reversed (one seed)",
)


@dataclass(frozen=True)
class Ordering:
    """The paper's row ``better`` beats ``worse`` in ``column``; ``paper`` and ``ours`` are (better, worse) values;
    ``spread`` the two rows' standard deviations added (``None`` for one seed)."""

    better: str
    worse: str
    column: str
    paper: tuple[float, float]
    ours: tuple[float, float]
    spread: float | None
    verdict: str


def check_paper_numbers(
    paper: Mapping[str, Any], variant_keys: Sequence[str], columns: Sequence[Column], where: str = "paper"
) -> dict[str, dict[str, float]]:
    """The ``paper`` mapping (variant key -> {column key: value}) as plain floats, checked as data: every variant
    a known one, every ranked column given once per variant and finite. Raises ``ValueError`` naming the key."""
    ranked = [c.key for c in columns if c.better is not None]
    checked: dict[str, dict[str, float]] = {}
    for key, values in paper.items():
        if key not in variant_keys:
            raise ValueError(f"{where}.{key}: not a variant of the table (variants: {', '.join(variant_keys)})")
        if not isinstance(values, Mapping):
            raise ValueError(f"{where}.{key}: expected a mapping of column -> value, got {type(values).__name__}")
        unknown = sorted(set(values) - set(ranked))
        missing = [c for c in ranked if c not in values]
        problems = ([f"unknown column(s) {unknown}"] if unknown else []) + (
            [f"missing column(s) {missing}"] if missing else []
        )
        if problems:
            raise ValueError(f"{where}.{key}: {'; '.join(problems)} (columns: {', '.join(ranked)})")
        row = {}
        for column in ranked:
            value = values[column]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{where}.{key}.{column}: expected a finite number, got {value!r}")
            row[column] = float(value)
        checked[str(key)] = row
    return checked


def _verdict(same_direction: bool, difference: float, spread: float | None) -> str:
    if spread is None:
        return "same direction (one seed)" if same_direction else "reversed (one seed)"
    if clear_of_spreads(difference, spread):
        return "reproduced" if same_direction else "reversed beyond the spreads"
    return "same direction, within the spreads" if same_direction else "reversed, within the spreads"


def compare_orderings(
    paper: Mapping[str, Mapping[str, float]], rows: Sequence[Mapping[str, Any]], columns: Sequence[Column]
) -> list[Ordering]:
    """Every ordering the paper states between two rows that both tables hold, in every ranked column.

    ``rows``: the measured table's rows, each with ``key`` (the variant), the columns' means and, over seeds,
    ``<column>_std``. A row or value missing from either table is left out."""
    measured = {row["key"]: row for row in rows}
    keys = [k for k in paper if k in measured]
    orderings = []
    for column in (c for c in columns if c.better is not None):
        sign = 1.0 if column.better == "lower" else -1.0  # sign * (a - b) < 0: a is better
        for a, b in combinations(keys, 2):
            pa, pb = paper[a][column.key], paper[b][column.key]
            oa, ob = measured[a].get(column.key), measured[b].get(column.key)
            if pa == pb or oa is None or ob is None:
                continue
            better, worse = (a, b) if sign * (pa - pb) < 0 else (b, a)
            ours_better, ours_worse = float(measured[better][column.key]), float(measured[worse][column.key])
            stds = [measured[k].get(f"{column.key}_std") for k in (better, worse)]
            spread = None if any(s is None for s in stds) else float(stds[0]) + float(stds[1])
            difference = ours_better - ours_worse
            orderings.append(
                Ordering(
                    better=better,
                    worse=worse,
                    column=column.key,
                    paper=(paper[better][column.key], paper[worse][column.key]),
                    ours=(ours_better, ours_worse),
                    spread=spread,
                    verdict=_verdict(sign * difference < 0, difference, spread),
                )
            )
    return orderings


def comparison_markdown(
    paper: Mapping[str, Mapping[str, float]],
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[Column],
    source: str,
) -> str:
    """The side-by-side table (each row's paper and measured values) and the orderings, as markdown."""
    ranked = [c for c in columns if c.better is not None]
    labels = {row["key"]: str(row.get("method", row["key"])) for row in rows}
    lines = [
        "| row | " + " | ".join(c.header for c in ranked) + " |",
        "|---|" + "|".join("---:" for _ in ranked) + "|",
    ]
    for row in rows:
        if row["key"] not in paper:
            continue
        values = paper[row["key"]]
        lines.append(f"| {labels[row['key']]}, paper | " + " | ".join(c.format(values[c.key]) for c in ranked) + " |")
        lines.append(f"| {labels[row['key']]}, measured | " + " | ".join(c.cell(row) for c in ranked) + " |")
    orderings = compare_orderings(paper, rows, columns)
    counts = {verdict: sum(o.verdict == verdict for o in orderings) for verdict in VERDICTS}
    summary = ", ".join(f"{n} {verdict}" for verdict, n in counts.items() if n)
    lines += [
        "",
        f"Paper: {source}. Of the paper's {len(orderings)} orderings between these rows (pairs x columns, its ties "
        f"left out): {summary or 'none'}.",
        "",
        "| paper: better | than | column | paper | measured | difference | spread | verdict |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    by_key = {c.key: c for c in ranked}
    for o in orderings:
        column = by_key[o.column]
        spread = "-" if o.spread is None else column.format(o.spread)
        lines.append(
            f"| {labels[o.better]} | {labels[o.worse]} | {column.header} "
            f"| {column.format(o.paper[0])} vs {column.format(o.paper[1])} "
            f"| {column.format(o.ours[0])} vs {column.format(o.ours[1])} | {o.ours[0] - o.ours[1]:+.3f} | {spread} "
            f"| {o.verdict} |"
        )
    return "\n".join(lines) + "\n"
