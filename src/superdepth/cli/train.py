"""``superdepth-train`` (and ``python -m superdepth.train``): Hydra's command line around :func:`superdepth.train.run`.

Configs: ``conf/train.yaml`` and its groups. The exit status is 0, 2 (one line naming the key or file) for a bad
configuration, 143 after SIGTERM (``last.ckpt`` written).
"""

from __future__ import annotations

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from superdepth.cli.config_help import answer_help
from superdepth.config import CONF_DIR
from superdepth.errors import SuperDepthError, report_user_errors, user_error_line, user_error_message
from superdepth.extras import require

__all__ = ["SweepJobError", "main"]


class SweepJobError(RuntimeError):
    """A point of a Hydra multirun refused its configuration; the other points still run."""


# conf/hydra/launcher/slurm.yaml and the plugin's own launcher configs.
SUBMITIT_LAUNCHERS = ("slurm", "submitit_slurm", "submitit_local")


@hydra.main(config_path=str(CONF_DIR), config_name="train", version_base="1.3")
@report_user_errors("superdepth-train")
def _hydra_main(cfg: DictConfig) -> float | None:
    # Lightning (and torchmetrics, torch._dynamo with it) takes ~5 s to import: `--help`, the launcher check and
    # Hydra's own override errors answer without it.
    from superdepth.train import run

    try:
        result = run(cfg)
    except SuperDepthError as error:
        if HydraConfig.get().mode != RunMode.MULTIRUN:
            raise  # one line and status 2 (report_user_errors)
        # One bad point of a sweep: Hydra records an Exception as that job's failure, runs the other points and
        # fails the sweep at the end; a SystemExit (report_user_errors' status 2) would end the sweep here.
        print(user_error_line("superdepth-train", error), file=sys.stderr)
        raise SweepJobError(f"job {HydraConfig.get().job.num}: {user_error_message(error)}") from None
    # The return value is what Hydra's sweepers optimise: lower abs_rel is better.
    return result["test"].get("abs_rel")


def main() -> None:
    """Console script ``superdepth-train``."""
    if answer_help(CONF_DIR, "train", "superdepth-train", sys.argv):  # the config's keys, not Hydra's help
        return
    _check_launcher(sys.argv)
    _hydra_main()


@report_user_errors("superdepth-train")
def _check_launcher(argv: list[str]) -> None:
    """The SLURM launcher is a Hydra plugin of the extra ``superdepth[slurm]``; without it Hydra fails on the
    launcher config with a list of its search path instead of saying what to install."""
    if any(arg.startswith("hydra/launcher=") and arg.split("=", 1)[1] in SUBMITIT_LAUNCHERS for arg in argv[1:]):
        require(
            "hydra_plugins.hydra_submitit_launcher", "slurm", "hydra/launcher=slurm", package="hydra-submitit-launcher"
        )


if __name__ == "__main__":
    main()
    sys.exit(0)
