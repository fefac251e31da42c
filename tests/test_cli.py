"""The console scripts: every one answers --help, and the package imports without running any command."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import REPO_ROOT


def _console_scripts() -> dict[str, str]:
    """``[project.scripts]`` of pyproject.toml (read by hand: tomllib is Python 3.11+, the project runs on 3.10)."""
    text = (REPO_ROOT / "pyproject.toml").read_text()
    section = text.split("[project.scripts]", 1)[1].split("\n[", 1)[0]
    return dict(re.findall(r'^([\w-]+)\s*=\s*"([\w.:]+)"', section, flags=re.M))


SCRIPTS = _console_scripts()


def test_the_scripts_section_was_read():
    assert {"superdepth-train", "superdepth-eval", "superdepth-tables"} <= set(SCRIPTS)


def test_the_package_and_its_cli_import_without_side_effects():
    result = subprocess.run([sys.executable, "-c", "import superdepth, superdepth.cli"], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout == "", result.stderr


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_every_console_script_answers_help(script):
    # The installed script where the venv has it (make install), else its module: the same main.
    path = Path(sys.executable).parent / script
    module = SCRIPTS[script].split(":")[0]
    command = [str(path)] if path.is_file() else [sys.executable, "-m", module]
    if script == "superdepth-tables":
        command.append("ablation")
    result = subprocess.run([*command, "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "usage" in result.stdout.lower() or "== config ==" in result.stdout or "Powered by Hydra" in result.stdout


def _fresh_python(code: str) -> list[str]:
    """The stdout lines of ``code`` run in a new interpreter (what it imports starts from nothing); it must
    succeed."""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout.splitlines()


def test_train_help_answers_without_importing_lightning():
    # Lightning imports for seconds (torchmetrics and torch._dynamo with it): `superdepth-train --help` need not wait.
    code = (
        "import sys; from superdepth.cli.train import main; sys.argv = ['superdepth-train', '--help']; main(); "
        "print('lightning' in sys.modules)"
    )
    assert _fresh_python(code)[-1] == "False"


def test_the_tables_command_names_its_drivers_and_refuses_an_unknown_one():
    from superdepth.cli.tables import main

    assert main(["--help"]) == 0
    assert main(["nonesuch"]) == 2
    assert main([]) == 2


def test_the_tables_command_lists_its_drivers_without_importing_torch():
    # The pose probe imports torch and, through the system, Lightning (~7 s): only the driver that runs needs its own.
    code = (
        "import sys; from superdepth.cli.tables import main; code = main(['--help']); "
        "print(code, 'torch' in sys.modules)"
    )
    lines = _fresh_python(code)
    assert lines[-1] == "0 False"
    assert any("ablation" in line for line in lines) and any("odometry" in line for line in lines)


def test_a_table_drivers_help_answers_without_importing_lightning_or_the_evaluation():
    # A driver trains in subprocesses and evaluates at the end: its flags need neither Lightning nor the evaluation
    # tasks (7 s of imports before, measured 2026-12-22).
    code = (
        "import contextlib, io, sys\n"
        "from superdepth.cli.tables import main\n"
        "for name in ('ablation', 'sweep', 'odometry'):\n"
        "    with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):\n"
        "        main([name, '--help'])\n"
        "    print(name, '--dry-run' in out.getvalue())\n"
        "print('lightning' in sys.modules, 'superdepth.evaluation.depth' in sys.modules)"
    )
    assert _fresh_python(code)[-4:] == ["ablation True", "sweep True", "odometry True", "False False"]


HYDRA_ENTRY_POINTS = {
    "superdepth-train": "train",
    "superdepth-eval": "eval",
    "superdepth-predict": "predict",
    "superdepth-export": "export",
}


@pytest.mark.parametrize("script", sorted(HYDRA_ENTRY_POINTS))
def test_help_lists_every_key_of_the_entry_point_with_its_description(script, tmp_path):
    from omegaconf import OmegaConf

    from superdepth.cli.config_help import _parse
    from superdepth.config import CONF_DIR

    module = SCRIPTS[script].split(":")[0]
    result = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    assert list(tmp_path.iterdir()) == []  # --help writes nothing (no log, no run folder)
    config = OmegaConf.load(CONF_DIR / f"{HYDRA_ENTRY_POINTS[script]}.yaml")
    keys = [k for k in config if k not in ("defaults", "hydra")]
    described = {
        name: description for name, _, description in _parse(CONF_DIR / f"{HYDRA_ENTRY_POINTS[script]}.yaml")[0]
    }
    assert sorted(described) == sorted(keys)
    for key in keys:
        assert re.search(rf"^  {key}=", result.stdout, flags=re.M), key
        assert described[key], f"conf/{HYDRA_ENTRY_POINTS[script]}.yaml: {key} has no comment to describe it"
    # Its own keys only: the predict help does not list the training groups.
    assert ("upsampler=" in result.stdout) == (script == "superdepth-train")
