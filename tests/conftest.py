"""Shared test fixtures."""
from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def vcan0_reason(how_to_get_it: str) -> str | None:
    """Why the SocketCAN ``vcan0`` cannot be used here (``how_to_get_it`` says what to do), or None."""
    import can
    if not os.path.exists("/sys/class/net/vcan0"):
        return f"no SocketCAN vcan0 here{how_to_get_it}"
    try:
        can.Bus(interface="socketcan", channel="vcan0").shutdown()
    except (OSError, can.CanError) as exc:
        return f"vcan0 exists but cannot be opened: {exc}"
    return None


def caudal_cmd() -> list[str]:
    """The installed console script if on PATH next to this python, else the module."""
    exe = Path(sys.executable).with_name("caudal")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "tools.cli"]


@pytest.fixture
def caudal() -> list[str]:
    return caudal_cmd()


#: the margin the jog tests assume, with the machine at load 4 and more: a jog's real-time loop may be held up for a
#: second before its motor driver's watchdog turns the motor off (50 ms on the robot, right for a tool), and the
#: motor's answer (from an emulator that may share the test's process) may take 2 s before the jog calls it silent
JOG_MARGIN_TOML = "[motor]\nwatchdog_ms = 1000.0\nsilent_after_ms = 2000.0\n"


@pytest.fixture
def margin(tmp_path: Path) -> list[str]:
    """``--config FILE`` with :data:`JOG_MARGIN_TOML`, for a jog under test."""
    cfg = tmp_path / "margin.toml"
    cfg.write_text(JOG_MARGIN_TOML)
    return ["--config", str(cfg)]


@pytest.fixture
def env_no_tty() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONWARNINGS", None)
    return env


@pytest.fixture
def run_dir(tmp_path: Path) -> Iterator[Path]:
    """A directory for a test's processes: tmpfs when there is one (/dev/shm): in a UML guest /tmp is the host's, through hostfs."""
    shm = Path("/dev/shm")
    if not (shm.is_dir() and os.access(shm, os.W_OK)):
        yield tmp_path
        return
    d = shm / f"caudal-test-{os.getpid()}"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _scheduling() -> tuple[int, int] | None:
    try:
        return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    except (OSError, AttributeError):  # not Linux
        return None


@pytest.fixture(autouse=True)
def _scheduling_left_as_it_was() -> Iterator[None]:
    """A test that leaves the test process at SCHED_FIFO (a real-time session not closed, enable_realtime without
    restore_scheduling) makes every later test's threads and helper processes real-time: a CPU-bound helper then
    starves the test that started it. Such a test fails here, and the process is put back."""
    before = _scheduling()
    yield
    after = _scheduling()
    if before is not None and after != before:
        try:
            os.sched_setscheduler(0, before[0], os.sched_param(before[1]))
        except OSError:
            pass
        pytest.fail(f"the test left this process's scheduling at {after}, not {before}: close its real-time session "
                    "or call hal.clock.restore_scheduling", pytrace=False)
