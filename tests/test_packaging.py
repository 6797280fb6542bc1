"""famnn installs as one namespace: ``famnn.model``, ``famnn.sim``, ``famnn.hw``, and nothing named ``model``."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"famnn.model": "model", "famnn.sim": "sim", "famnn.hw": "hw"}


def run_outside(tmp_path, code: str) -> subprocess.CompletedProcess:
    """Run ``code`` in this environment's Python from a folder outside the checkout."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)


def test_the_namespace_imports_outside_the_checkout(tmp_path):
    r = run_outside(
        tmp_path,
        "import famnn.model, famnn.sim, famnn.hw, famnn.sim.cli, famnn.hw.cocotb_tests\n"
        "from importlib.resources import files\n"
        "print(files('famnn.sim').joinpath('scenarios', 'static.toml').is_file())\n"
        "print(files('famnn.hw').joinpath('native_driver.cpp').is_file())\n"
        "print(files('famnn.hw').joinpath('rdl', 'famnn_axi.rdl').is_file())",
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True"] * 3  # the scenario files, the native driver and the register map ship as data


@pytest.mark.parametrize("name", ["model", "sim", "hw", "famnn.model.situations", "famnn.hw.sweep"])
def test_no_generic_top_level_names(tmp_path, name):
    r = run_outside(tmp_path, f"import {name}")
    assert r.returncode != 0
    assert "ModuleNotFoundError" in r.stderr


def test_famnn_is_a_namespace_package(tmp_path):
    r = run_outside(tmp_path, "import famnn; print(famnn.__file__)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "None"  # PEP 420: no famnn/__init__.py


def test_the_famnn_command_runs(tmp_path):
    famnn = Path(sys.executable).with_name("famnn")
    r = subprocess.run([str(famnn), "--help"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "famnn: Fuzzy ARTMAP navigation" in r.stdout


def test_every_package_folder_is_listed():
    """A wheel holds only the listed packages: a new folder with an __init__.py must be listed too."""
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert tool["package-dir"] == FOLDERS
    found = set()
    for name, folder in FOLDERS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *rel)))
    data_only = {p for p in tool["packages"] if p not in found}
    assert found <= set(tool["packages"])
    for pkg in data_only:  # a data folder is listed as a package (setuptools warns otherwise) and holds no code
        base = next(n for n in FOLDERS if pkg.startswith(n + "."))
        folder = ROOT / FOLDERS[base] / Path(*pkg[len(base) + 1 :].split("."))
        assert folder.is_dir(), pkg
        assert not list(folder.glob("*.py")), f"{pkg} holds code but has no __init__.py"
        assert tool["package-data"][pkg], f"{pkg} is listed for its data, but no package-data names it"
