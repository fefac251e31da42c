"""``superdepth-eval`` (and ``python -m superdepth.evaluate``): Hydra's command line around the two evaluation tasks,
:func:`superdepth.evaluation.depth.evaluate_depth` and :func:`superdepth.evaluation.odometry.evaluate_odometry`.

Configs: ``conf/eval.yaml``. Prints the metrics and where they were written; ``<output_dir>/evaluate.log``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from superdepth.cli.config_help import answer_help
from superdepth.config import CONF_DIR, quiet_known_warnings
from superdepth.errors import ConfigError, report_user_errors
from superdepth.evaluation import evaluate_depth, evaluate_odometry
from superdepth.evaluation.common import LOG_FILE
from superdepth.evaluation.odometry_scores import ODOMETRY_METRIC_KEYS
from superdepth.output_folder import check_output_dir, log_file
from superdepth.report import METRIC_KEYS

__all__ = ["main"]


@hydra.main(config_path=str(CONF_DIR), config_name="eval", version_base="1.3")
@report_user_errors("superdepth-eval")
def _hydra_main(cfg: DictConfig) -> None:
    quiet_known_warnings()
    # Checked before anything runs; created by the evaluation once it writes its results, the log held until then.
    with log_file(check_output_dir(cfg.output_dir) / LOG_FILE, wait_for_folder=True):
        _run_task(cfg)


def _run_task(cfg: DictConfig) -> None:
    if cfg.task == "odometry":
        result = evaluate_odometry(cfg)
        for key, average in result["averages"].items():
            if average["sequences"]:
                values = " ".join(
                    f"{k} {'-' if average[k] is None else format(average[k], '.4f')}" for k in ODOMETRY_METRIC_KEYS
                )
                print(f"{key}: {values}  (sequences {', '.join(average['sequences'])})")
        print(f"written: {Path(cfg.output_dir) / 'odometry_metrics.json'}")
        return
    if cfg.task != "depth":
        raise ConfigError(f"task={cfg.task}: unknown task; tasks: depth, odometry")
    result = evaluate_depth(cfg)
    metrics = result["metrics"]
    print(" ".join(f"{k} {metrics[k]:.4f}" for k in METRIC_KEYS) + f"  ({int(metrics['num_images'])} images)")
    print(f"written: {Path(cfg.output_dir) / 'depth_metrics.json'}")


def main() -> None:
    """Console script ``superdepth-eval``."""
    if answer_help(CONF_DIR, "eval", "superdepth-eval", sys.argv):  # the config's keys, not Hydra's help
        return
    _hydra_main()


if __name__ == "__main__":
    main()
    sys.exit(0)
