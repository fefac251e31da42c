"""``superdepth-tables {ablation,sweep,odometry,probe} [flags] [KEY=VALUE ...]``: the drivers of the paper's tables.

``ablation`` is Table 1 (``make ablation-table``), ``sweep`` Fig. 3 (``make resolution-sweep``), ``odometry``
Table 2 (``make odometry-table``), ``probe`` the pose probe. Each driver's flags: ``superdepth-tables NAME --help``.
The drivers live in :mod:`superdepth.tables`; ``experiments/*.py`` are the same commands as scripts.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

__all__ = ["DRIVERS", "main"]

# name -> (the driver's module under superdepth.tables, one line of help). The module is imported only when its
# driver runs: the pose probe alone imports torch and Lightning (seconds), which the usage text does not need.
DRIVERS: dict[str, tuple[str, str]] = {
    "ablation": ("ablation", "Table 1: Ours, Ours-SP, Ours-FA, Ours-SP+FA"),
    "sweep": ("resolution_sweep", "Fig. 3: the metrics against the input resolution"),
    "odometry": ("odometry_table", "Table 2: the pose stage and a constant-velocity baseline"),
    "probe": ("pose_probe", "the pose net alone, on the true or a model's depth"),
}


def _usage() -> str:
    lines = ["usage: superdepth-tables {" + ",".join(DRIVERS) + "} [flags] [KEY=VALUE ...]", ""]
    lines += [f"  {name:9s} {text}" for name, (_, text) in DRIVERS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the driver named by the first argument with the rest; its exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in DRIVERS:
        print(f"superdepth-tables: unknown table {name!r}\n{_usage()}", file=sys.stderr)
        return 2
    # A fixed name from DRIVERS above, never one from the command line.
    driver = importlib.import_module(f"superdepth.tables.{DRIVERS[name][0]}")
    return driver.main(rest)


if __name__ == "__main__":
    sys.exit(main())
