"""The paper side by side: orderings with known verdicts, ties left out, the paper's numbers checked as data."""

from __future__ import annotations

import math

import pytest
from omegaconf import OmegaConf

from superdepth.config import CONF_DIR
from superdepth.tables.formatting import DEPTH_COLUMNS
from superdepth.tables.paper_comparison import check_paper_numbers, compare_orderings, comparison_markdown

KEYS = [c.key for c in DEPTH_COLUMNS]


def _paper(**abs_rel_a1):
    """Rows whose columns all tie except abs_rel and a1."""
    return {key: {**{c: 0.5 for c in KEYS}, "abs_rel": abs_rel, "a1": a1} for key, (abs_rel, a1) in abs_rel_a1.items()}


def _row(key, abs_rel, a1, std=None):
    row = {"key": key, "method": key.upper(), **{c: 0.5 for c in KEYS}, "abs_rel": abs_rel, "a1": a1}
    if std is not None:
        row.update({f"{c}_std": std for c in KEYS})
    return row


@pytest.mark.parametrize(
    ("ours_a", "ours_b", "std", "verdict"),
    [
        ((0.20, 0.90), (0.25, 0.80), 0.01, "reproduced"),
        ((0.20, 0.81), (0.22, 0.80), 0.03, "same direction, within the spreads"),
        ((0.22, 0.80), (0.20, 0.81), 0.03, "reversed, within the spreads"),
        ((0.25, 0.70), (0.20, 0.80), 0.01, "reversed beyond the spreads"),
        ((0.20, 0.90), (0.25, 0.80), None, "same direction (one seed)"),
        ((0.25, 0.70), (0.20, 0.80), None, "reversed (one seed)"),
    ],
)
def test_each_verdict_in_a_lower_and_a_higher_is_better_column(ours_a, ours_b, std, verdict):
    # The paper: a beats b in both (lower Abs Rel, higher delta); the other columns tie and are left out.
    paper = _paper(a=(0.10, 0.85), b=(0.12, 0.84))
    rows = [_row("a", *ours_a, std), _row("b", *ours_b, std)]
    orderings = compare_orderings(paper, rows, DEPTH_COLUMNS)
    assert [(o.column, o.better, o.worse, o.verdict) for o in orderings] == [
        ("abs_rel", "a", "b", verdict),
        ("a1", "a", "b", verdict),
    ]
    first = orderings[0]
    assert first.paper == (0.10, 0.12) and first.ours == (ours_a[0], ours_b[0])
    assert first.spread == (None if std is None else pytest.approx(2 * std))


def test_the_better_row_is_the_papers_whichever_comes_first():
    paper = _paper(a=(0.12, 0.84), b=(0.10, 0.85))  # b is the paper's better row
    (abs_rel, a1) = compare_orderings(paper, [_row("a", 0.3, 0.7, 0.0), _row("b", 0.2, 0.8, 0.0)], DEPTH_COLUMNS)
    assert (abs_rel.better, abs_rel.verdict, a1.better, a1.verdict) == ("b", "reproduced", "b", "reproduced")


def test_rows_missing_from_either_table_are_left_out():
    paper = _paper(a=(0.10, 0.85), b=(0.12, 0.84), c=(0.11, 0.86))
    rows = [_row("a", 0.2, 0.9), _row("b", 0.3, 0.8), _row("d", 0.1, 0.99)]
    assert {(o.better, o.worse) for o in compare_orderings(paper, rows, DEPTH_COLUMNS)} == {("a", "b")}


def test_the_markdown_has_both_values_per_row_and_counts_the_verdicts():
    paper = _paper(a=(0.10, 0.85), b=(0.12, 0.84))
    text = comparison_markdown(paper, [_row("a", 0.2, 0.9, 0.01), _row("b", 0.25, 0.7, 0.01)], DEPTH_COLUMNS, "P.")
    assert "| A, paper | 0.100 | 0.500 |" in text and "| A, measured | 0.200 ± 0.010 | 0.500 ± 0.010 |" in text
    assert "Of the paper's 2 orderings between these rows (pairs x columns, its ties left out): 2 reproduced." in text
    assert "| A | B | Abs Rel | 0.100 vs 0.120 | 0.200 vs 0.250 | -0.050 | 0.020 | reproduced |" in text


@pytest.mark.parametrize(
    ("paper", "named"),
    [
        ({"z": {c: 0.1 for c in KEYS}}, r"paper\.z: not a variant"),
        ({"a": {c: 0.1 for c in KEYS if c != "rmse"}}, r"paper\.a: missing column\(s\) \['rmse'\]"),
        ({"a": {**{c: 0.1 for c in KEYS}, "abs_rell": 0.1}}, r"paper\.a: unknown column\(s\) \['abs_rell'\]"),
        ({"a": {**{c: 0.1 for c in KEYS}, "a2": math.nan}}, r"paper\.a\.a2: expected a finite number"),
        ({"a": {**{c: 0.1 for c in KEYS}, "a2": "0.9"}}, r"paper\.a\.a2: expected a finite number, got '0\.9'"),
        ({"a": [0.1]}, r"paper\.a: expected a mapping"),
    ],
)
def test_the_papers_numbers_are_checked_as_data_naming_the_key(paper, named):
    with pytest.raises(ValueError, match=named):
        check_paper_numbers(paper, ["a", "b"], DEPTH_COLUMNS)


def test_the_ablation_config_holds_the_papers_table_1_for_every_variant():
    cfg = OmegaConf.load(CONF_DIR / "tables" / "ablation.yaml")
    keys = [str(v.key) for v in cfg.variants]
    paper = check_paper_numbers(OmegaConf.to_container(cfg.paper.rows), keys, DEPTH_COLUMNS)
    assert sorted(paper) == sorted(keys)
    # The paper's own orderings that the method rests on: SP beats the resize-conv baseline in Abs Rel.
    assert paper["sp"]["abs_rel"] < paper["baseline"]["abs_rel"]
