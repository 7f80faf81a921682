"""Shared test fixtures."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def caudal_cmd() -> list[str]:
    """The installed console script if on PATH next to this python, else the module."""
    exe = Path(sys.executable).with_name("caudal")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "tools.cli"]


@pytest.fixture
def caudal() -> list[str]:
    return caudal_cmd()


@pytest.fixture
def env_no_tty() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONWARNINGS", None)
    return env
