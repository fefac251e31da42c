"""Drivers that reproduce the paper's tables and figures from the entry points (``experiments/*.py``,
``make ablation-table``, ``make resolution-sweep``, ``make odometry-table``)."""
