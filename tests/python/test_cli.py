"""The command line entry points exist and exit cleanly."""

from __future__ import annotations

import subprocess
import sys

import pytest

import skillplan
from skillplan.cli import main


def test_main_prints_help(capsys):
    assert main([]) == 0
    assert "usage: skillplan" in capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"skillplan {skillplan.__version__}"


def test_python_dash_m():
    out = subprocess.run(
        [sys.executable, "-m", "skillplan"], capture_output=True, text=True, check=True
    )
    assert "usage: skillplan" in out.stdout


def test_public_names():
    expected = {"GaussianMixture", "InfeasibleError", "NotFittedError", "SkillLibrary",
                "SkillModel", "Standardizer", "__version__", "cem", "needle"}
    assert expected <= set(skillplan.__all__)
    for name in skillplan.__all__:
        assert getattr(skillplan, name) is not None
