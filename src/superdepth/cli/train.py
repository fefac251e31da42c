"""``superdepth-train`` (and ``python -m superdepth.train``): Hydra's command line around :func:`superdepth.train.run`.

Configs: ``conf/train.yaml`` and its groups. The exit status is 0, 2 (one line naming the key or file) for a bad
configuration, 143 after SIGTERM (``last.ckpt`` written).
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from superdepth.config import CONF_DIR
from superdepth.errors import report_user_errors
from superdepth.train import run

__all__ = ["main"]


@hydra.main(config_path=str(CONF_DIR), config_name="train", version_base="1.3")
@report_user_errors("superdepth-train")
def _hydra_main(cfg: DictConfig) -> float | None:
    result = run(cfg)
    # The return value is what Hydra's sweepers optimise: lower abs_rel is better.
    return result["test"].get("abs_rel")


def main() -> None:
    """Console script ``superdepth-train``."""
    _hydra_main()


if __name__ == "__main__":
    main()
    sys.exit(0)
