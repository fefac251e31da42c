"""Only the one known-harmless warning is silenced (Lightning 2.6's use of torch's deprecated LeafSpec)."""

from __future__ import annotations

import warnings

from superdepth.config import quiet_known_warnings


def test_only_the_leafspec_future_warning_is_filtered():
    with warnings.catch_warnings(record=True) as caught:
        warnings.resetwarnings()
        warnings.simplefilter("always")
        quiet_known_warnings()
        warnings.warn("`isinstance(treespec, LeafSpec)` is deprecated", FutureWarning, stacklevel=1)
        warnings.warn("`isinstance(treespec, LeafSpec)` is deprecated", DeprecationWarning, stacklevel=1)
        warnings.warn("something else is deprecated", FutureWarning, stacklevel=1)
    assert [(w.category, str(w.message)) for w in caught] == [
        (DeprecationWarning, "`isinstance(treespec, LeafSpec)` is deprecated"),
        (FutureWarning, "something else is deprecated"),
    ]
