"""End to end across processes: ``caudal run --hal linux`` against ``caudal sim`` over a real
SocketCAN vcan0, real ptys and the sim's sysfs tree, in real time.

What it shows, for at least 5 s of real time (the firmware runs ``RUN_S``):

* the tail swings as commanded: the commanded swing (amplitude ``AMP_DEG`` in the
  plane ``DIR_DEG``, at ``FREQ_HZ``) is compared with the swing the *peduncle IMU*
  reports over the pty (the bytes the sim put on the line, timestamped, decoded
  with the JY901 parser): yaw component xi1 = theta cos(phi) and pitch component
  xi2 = theta sin(phi), each fitted with a sinusoid over the last ``WINDOW_S`` before
  the stop. Amplitude within ``AMP_TOL_DEG`` of the command as the plant's true tendon
  offsets turn it (the firmware's nominal b, a differ from the plant's on purpose),
  frequency within ``FREQ_TOL_HZ``. The sim's tendons are ideal (``[plant.tendons]
  ideal = true``: the plant's pose is eq. 7 with its own b, a): what is tested here is the
  chain across processes, not the tendons' compliance and the spine's dynamics, which lower
  the swing by a load-dependent amount and are tested in tests/test_tendons.py. The
  motor carries xi2 (over CAN), the servo xi1 (over sysfs PWM): both paths are tested;
* every reply is accounted for: every request the emulated motor took was answered
  (the sim's count), every reply reached the firmware, and a reply later than the
  firmware's 10 ms reply timeout is detected and counted (lost, then late when it
  comes) and survived: the run goes on, with no fault but the logged one. How many
  are late is a figure of this machine's timing, printed, not a condition: inside
  the one-CPU User-Mode Linux guest some are, on a spare core none;
* clean shutdown of both processes on SIGTERM: exit 143 (128 + SIGTERM), the
  firmware's safe stop done with every actuator safe, the sim's pty links and sysfs
  tree gone;
* motor off on the bus at the end, in an independent capture (a socket of the
  test's own, written to a candump log): the last motion command is followed by a motor-off
  request and its reply, and nothing moves the motor after it.

Needs vcan0: run it with ``.ci/vcan-vm.sh`` where the kernel has no CAN (CI does).
"""
from __future__ import annotations

import json
import math
import os
import signal
import socket
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest

from drivers.jy901.parser import Jy901Parser
from drivers.jy901.samples import Angles
from firmware_py.config.control import KinematicsConfig
from sim_hal.plant.tail import TailPlantConfig
from sim_hal.serve.socketcan import socketcan_up
from sim_hal.serve.tap import read_tap
from procs import READY_S, RUN_READY, SIM_READY, Proc, wait_until, without_fifo

CHANNEL = "vcan0"
RUN_S = 7.0          # firmware real time before SIGTERM (>= 5 s asked)
SWING_S = 6.0        # ... of which at least this long after its first motion command
WINDOW_S = 4.0       # the fit window ends at the SIGTERM: the tail has swung for >= 2 s before it
AMP_DEG = 30.0
DIR_DEG = 45.0       # both actuators: motor (pitch, CAN) and servo (yaw, PWM)
FREQ_HZ = 1.0
AMP_TOL_DEG = 2.5    # per component, of about 21 deg (12 %): seen within 0.2 deg, 1.8 deg with the host loaded
FREQ_TOL_HZ = 0.05
SIM_TICK_HZ = 250    # the plants are slow (servo 10 ms, joint 1.5 Hz), the IMUs send at 200 Hz, CAN wakes the sim
MOTOR_ID = 1
MOTION = {0x51, 0x52, 0x53, 0x54, 0x55, 0x56}
MOTOR_OFF = 0x50




pytestmark = [pytest.mark.vcan, pytest.mark.live, pytest.mark.timeout(900), pytest.mark.skipif(not socketcan_up(CHANNEL), reason=(
    f"needs SocketCAN {CHANNEL}: sudo ip link add dev {CHANNEL} type vcan && sudo ip link set up {CHANNEL}, "
    "or run under .ci/vcan-vm.sh (a User-Mode Linux guest with vcan)"))]


def _firmware_prefix() -> list[str]:
    """On a machine with one CPU (the UML guest), run the firmware without SCHED_FIFO.

    There the firmware needs more CPU than the guest has, and a SCHED_FIFO task that
    never sleeps long enough starves the kernel's softirq thread, which is what
    delivers CAN frames between the two processes: replies then sit in the kernel for
    tens of ms and the firmware counts them lost (measured: 20-70 lost per run at
    FIFO 50, none without it). Dropping CAP_SYS_NICE makes ``--realtime`` fall back
    to normal scheduling (it says so in the run summary); with a spare core nothing
    changes.
    """
    return without_fifo() if _one_cpu() else []


class Capture:
    """An independent capture of the bus: a socket of the test's own, read by a thread into a candump log.

    The test stops it only once the motor's reply to motor off is in it (a capture process cannot be told to
    read what is still queued before it exits). Its receive buffer is large, so a busy machine that holds the
    thread up loses nothing."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.frames: list[can.Message] = []
        self.bus = can.Bus(interface="socketcan", channel=CHANNEL)
        try:  # as root, past the system's limit
            self.bus.socket.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), 16 << 20)
        except OSError:
            self.bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16 << 20)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._done.is_set():
            m = self.bus.recv(timeout=0.1)
            if m is not None:
                self.frames.append(m)

    def has_off_reply(self) -> bool:
        return any(m.arbitration_id == (MOTOR_OFF << 4) | MOTOR_ID and m.dlc == 8 for m in list(self.frames))

    def close(self) -> None:
        self._done.set()
        self._thread.join(30)
        self.bus.shutdown()
        with can.CanutilsLogWriter(str(self.path), channel=CHANNEL) as w:  # kept for a look after a failure
            for m in self.frames:
                w.on_message_received(m)


def _components(samples: list[tuple[float, Angles]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, xi1, xi2) in s and deg from Z-Y-X Euler angles: R x = (cos t, sin t cos p, sin t sin p)."""
    t, x1, x2 = [], [], []
    for ts, a in samples:
        _r, p, y = (math.radians(v) for v in (a.roll_deg, a.pitch_deg, a.yaw_deg))
        r00 = math.cos(y) * math.cos(p)
        r10 = math.sin(y) * math.cos(p)
        r20 = -math.sin(p)
        theta = math.acos(max(-1.0, min(1.0, r00)))
        s = math.hypot(r10, r20)
        c1, c2 = (r10 / s, r20 / s) if s > 1e-12 else (1.0, 0.0)
        t.append(ts)
        x1.append(math.degrees(theta) * c1)
        x2.append(math.degrees(theta) * c2)
    return np.array(t), np.array(x1), np.array(x2)


def _fit(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """(amplitude, frequency) of the best sinusoid + offset, frequency scanned around FREQ_HZ."""
    best = (0.0, 0.0)
    for f in np.arange(0.5 * FREQ_HZ, 1.5 * FREQ_HZ, 0.002):
        w = 2 * math.pi * f * t
        a = np.column_stack([np.sin(w), np.cos(w), np.ones_like(t)])
        coef, *_ = np.linalg.lstsq(a, x, rcond=None)
        amp = float(math.hypot(coef[0], coef[1]))
        if amp > best[0]:
            best = (amp, float(f))
    return best


def _imu_stream(tap: Path) -> list[tuple[float, Angles]]:
    parser = Jy901Parser()
    out = []
    for t_ns, data in read_tap(tap):
        for s in parser.feed(data):
            if isinstance(s, Angles):
                out.append((t_ns / 1e9, s))
    return out


def _bus_reply_latency_ms(frames: list[can.Message]) -> list[float]:
    """Request -> reply times in the capture, sorted. Both carry the same id and the motor answers
    in order, so per id the frames alternate request, reply (the capture cannot tell who sent which)."""
    waiting: dict[int, float] = {}
    out = []
    for m in frames:
        t0 = waiting.pop(m.arbitration_id, None)
        if t0 is None:
            waiting[m.arbitration_id] = m.timestamp
        else:
            out.append((m.timestamp - t0) * 1e3)
    return sorted(out) or [0.0]


# On one CPU (the UML guest: Python 2-3 times slower, system calls ~100 times) the 1 kHz task
# table needs more than the CPU has, the firmware skips most ticks and the swing shrinks with
# the load of the host. There the firmware runs the same tasks on a 100 Hz tick (10 ms periods,
# the servo's and supervisor's own), which leaves it headroom when the host is busy (a 200 Hz
# table lost 2 deg of swing in one of 8 runs on a loaded host). With 2+ CPUs: the defaults (1 kHz).
SLOW_TABLE = """
[scheduler]
base_tick_hz = 100.0
spin_us = 0
""" + "".join(f"[tasks.{t}]\nperiod_ms = 10\n" for t in ("cpg", "ik", "imu_peduncle", "imu_fluke", "attack", "motor"))


def _one_cpu() -> bool:
    return (os.cpu_count() or 1) < 2


def _first_motion_command(timeout_s: float) -> float:
    """When the firmware's first position command to the motor is on the bus (monotonic s)."""
    pos = (0x55 << 4) | MOTOR_ID
    bus = can.Bus(interface="socketcan", channel=CHANNEL, can_filters=[{"can_id": pos, "can_mask": 0x7FF}])
    try:
        msg = bus.recv(timeout=timeout_s)
    finally:
        bus.shutdown()
    assert msg is not None, f"no position command from the firmware within {timeout_s} s"
    return time.monotonic()


def _sim_config(path: Path) -> Path:
    text = f"[cpg]\namp_deg = {AMP_DEG}\ndir_deg = {DIR_DEG}\nfreq_hz = {FREQ_HZ}\n\n[plant.tendons]\nideal = true\n"
    path.write_text(text + (SLOW_TABLE if _one_cpu() else ""))
    return path


def test_firmware_and_sim_processes_over_vcan_and_ptys(run_dir: Path, caudal: list[str]) -> None:
    d = run_dir
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cap_path = d / "bus.log"
    cap = Capture(cap_path)
    sim = fw = None
    try:
        sim = Proc([*caudal, "sim", "--config", str(_sim_config(d / "robot.toml")), "--dir", str(d / "sim"),
                    "--tap", str(d / "tap"), "--realtime", "--tick-hz", str(SIM_TICK_HZ), "--json"], env=env)
        sim.wait_for(SIM_READY)  # the banner goes to stderr with --json
        banner = sim.err.text()
        links = {n: d / "sim" / n for n in ("imu_peduncle", "imu_fluke")}
        assert all(p.is_symlink() and os.path.exists(p) for p in links.values()), banner
        config = d / "sim" / "config.toml"
        fw = Proc([*_firmware_prefix(), *caudal, "run", "--hal", "linux", "--config", str(config), "--realtime",
                   "--duration", "0", "--json", "--no-progress"], env=env)
        fw.wait_for(RUN_READY)  # start-up (imports, IMU set-up) is not run time
        t_start = time.monotonic()
        t_swing = _first_motion_command(timeout_s=READY_S)
        # the experiment's length (>= RUN_S running, >= SWING_S of it swinging), not a wait for anything
        time.sleep(max(0.0, RUN_S - (time.monotonic() - t_start), SWING_S - (time.monotonic() - t_swing)))
        assert fw.poll() is None, f"the firmware stopped by itself: {fw.finish()}"
        t_stop = time.monotonic()
        fw_rc, fw_out, fw_err = fw.stop(signal.SIGTERM)
        fw = None
        wait_until(cap.has_off_reply, "the motor's reply to motor off in the capture")
        sim_rc, sim_out, sim_err = sim.stop(signal.SIGTERM)
        sim = None
    finally:
        for p in (fw, sim):
            if p is not None:
                p.kill()
        cap.close()

    # ---- clean shutdown of both ---------------------------------------------------------
    assert fw_rc == 128 + signal.SIGTERM, fw_err[-3000:]
    summary = json.loads(fw_out)
    assert summary["stop_signal"] == "SIGTERM"
    assert summary["stop"]["all_safe"] is True, summary["stop"]
    assert summary["actuators"]["motor"]["off_confirmed"] is True, summary["actuators"]
    assert sim_rc == 128 + signal.SIGTERM, sim_err[-3000:]
    sim_summary = json.loads(sim_out)
    assert sim_summary["stop"] == "SIGTERM"
    assert not any(p.is_symlink() for p in links.values()), "the sim left its pty links behind"
    assert not (d / "sim" / "sysfs").exists(), "the sim left its sysfs tree behind"

    # ---- every reply accounted for; late ones detected, counted and survived ------------------
    frames = [m for m in cap.frames if not m.is_error_frame and m.arbitration_id & 0xF == MOTOR_ID]
    motor = summary["counters"]["motor"]
    emulated = sim_summary["device_counters"]["motor"]
    on_bus = _bus_reply_latency_ms(frames)
    print(f"firmware ran {t_stop - t_start:.1f} s ({t_stop - t_swing:.1f} s swinging): motor {motor['sent']} requests, {motor['replies']} replies, "
          f"{motor['lost_replies']} lost, latency p99 {motor['latency_us_p99']:.0f} us at the firmware's polls, "
          f"{on_bus[len(on_bus) // 2]:.2f}/{on_bus[-1]:.2f} ms median/max on the bus; "
          f"skipped ticks: firmware {summary['skipped_ticks']}, sim {sim_summary['skipped_ticks']}")
    assert motor["sent"] > 50 * (t_stop - t_start), motor  # commanded all along (a 2 or 5 ms task; it may skip ticks)
    assert emulated["requests"] == emulated["replies"] > 0, emulated  # the motor answered every request it took
    assert emulated["requests"] == motor["sent"], (emulated, motor)  # ... and took every one the firmware sent
    # every reply reached the firmware (the last one or two may be on the wire when it closes its bus)
    assert 0 <= emulated["replies"] - motor["replies"] <= 2, (emulated, motor)
    # a request unanswered within the timeout is counted lost; its reply, when it comes, late: each lost one
    # came (none vanished), give or take those still waiting when the firmware closed its bus
    assert 0 <= motor["lost_replies"] - motor["late_replies"] <= 2, motor
    faults = [f for f in summary["faults"] if f["name"].startswith("motor-")]
    assert all(f["name"] == "motor-lost-replies" and f["action"] == "log" for f in faults), faults  # survived

    # ---- the tail swings as commanded (the peduncle IMU's stream over the pty) ----------
    stream = [(t, a) for t, a in _imu_stream(d / "tap" / "imu_peduncle.bin")
              if t_stop - WINDOW_S <= t <= t_stop - 0.02]
    assert len(stream) > 50 * WINDOW_S, f"only {len(stream)} angle samples in the last {WINDOW_S} s"
    t, xi1, xi2 = _components(stream)
    # the firmware maps the command to drive angles with its nominal b, a; the tail answers with the
    # plant's true ones (they differ on purpose, for identification): xi_true = xi_cmd * nominal / true
    nominal, true = KinematicsConfig(), TailPlantConfig()
    want1 = AMP_DEG * math.cos(math.radians(DIR_DEG)) * nominal.b_mm / true.b_mm
    want2 = AMP_DEG * math.sin(math.radians(DIR_DEG)) * nominal.a_mm / true.a_mm
    (a1, f1), (a2, f2) = _fit(t, xi1), _fit(t, xi2)
    print(f"IMU: yaw component {a1:.2f} deg at {f1:.3f} Hz (expected {want1:.2f}), pitch component {a2:.2f} deg "
          f"at {f2:.3f} Hz (expected {want2:.2f}); {len(stream)} samples")
    assert abs(a1 - want1) <= AMP_TOL_DEG, (a1, want1)
    assert abs(a2 - want2) <= AMP_TOL_DEG, (a2, want2)
    assert abs(f1 - FREQ_HZ) <= FREQ_TOL_HZ and abs(f2 - FREQ_HZ) <= FREQ_TOL_HZ, (f1, f2)
    assert summary["counters"]["imu_peduncle"]["config_verified"] is True

    # ---- motor off on the bus at the end (independent capture) -----------------------------
    cmds = [m.arbitration_id >> 4 for m in frames]
    assert cmds, f"the capture {cap_path} has no frames of motor {MOTOR_ID}"
    last_motion = max((i for i, c in enumerate(cmds) if c in MOTION), default=-1)
    assert last_motion >= 0, "no motion command was ever sent"
    after = cmds[last_motion + 1:]
    assert after.count(MOTOR_OFF) >= 2, f"no motor-off request + reply after the last motion command: {after[:20]}"
    assert not any(c in MOTION for c in after)
