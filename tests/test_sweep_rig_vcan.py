"""``caudal sweep --hal linux`` on the rig that ``caudal sim`` serves over real ports, in real time.

The sim serves the dolphin in its tank: the motor on SocketCAN vcan0, the two IMUs on
ptys, the servo on its sysfs tree and the F/T box's RDT on loopback UDP; the sweep is
the firmware on its Linux HAL in another process, as on the real rig. Four sweeps
against it:

1. the joint free, rigid fluke, 1 Hz x 20:30:10 deg: every point ok, thrust and |T_x|
   finite and of the lockstep sweep's sign and size (tolerance below), the tail back at
   rest when each point's zero is taken (``zero_theta_deg``) and the rest between points
   in the firmware's own time (each point's ``sim_time_s``). A point the busy host starved
   the firmware on (ticks skipped, a stall: the sweep fails it rather than average it) is
   measured again as a user would, the same command into the same --out (at most TRIES);
2. the same command again: it resumes, runs nothing, stores nothing;
3. the safety chain armed: once a point of a four-point sweep is stored, another node on
   the bus (this test's own socket) turns the motor off, as an operator's ``caudal jog
   motor --stop`` would; the firmware's motor driver takes it as ``motor-stopped-by-other``
   (a safe stop): the sweep ends in a safe stop with every actuator confirmed safe, exit 4
   (fault-stop), the points stored before kept as they were, the rest not run;
4. the rig rebuilt (the sim restarted with its tail's joint locked), --joint locked into the
   same --out: its points join the free ones in one grid (JSON, CSV, a heat map per
   condition), each condition of the lockstep sweep's size.

Against lockstep: the same grid in ``caudal sweep`` (the simulated rig, the same
configuration). Across processes the plant runs on the sim's own clock at SIM_TICK_HZ,
the IMU frames cross 9600-baud ptys and the motor's replies a real bus, and the firmware
skips ticks when the host is busy (the guest has one CPU, the host is shared); so the
means are not bit-identical, and the points are short (two measured cycles). Tolerance:
within THRUST_TOL (50 %) of the lockstep mean plus THRUST_ABS (0.05 N, N m), thrust and
pitch moment alike. Seen under two CPU-bound processes: with no tick skipped the thrust
came within 1 % of lockstep's; with the few skips the sweep accepts (<= 25 %, no stall
over 5 % of a cycle), within 35 %.

Needs vcan0: run it with ``.ci/vcan-vm.sh`` where the kernel has no CAN (CI's stage 3
selects it by its name).
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
from pathlib import Path

import can
import pytest

from drivers.htmotor.codec import Codec
from sim_hal.serve.socketcan import socketcan_up
from procs import READY_S, SIM_READY, STOP_S, Proc, without_fifo

CHANNEL = "vcan0"
SIM_TICK_HZ = 250
GRID = ["--freq-hz", "1", "--amp-deg", "20:30:10", "--dir-deg", "90", "--settle-cycles", "1", "--cycles", "2"]
REST_S = 0.3
THRUST_TOL = 0.5     # relative, of the lockstep mean
THRUST_ABS = 0.05    # N (and N m for the pitch moment)
REST_DEG = 3.0       # the peduncle's bend at each zero, of a 20-30 deg swing
EXIT_FAULT_STOP = 4  # tools/exits.py
TRIES = 10           # sweeps into one --out until no point failed for ticks the busy host made the firmware skip

pytestmark = [pytest.mark.vcan, pytest.mark.live, pytest.mark.timeout(1500), pytest.mark.skipif(
    not socketcan_up(CHANNEL), reason=(
        f"needs SocketCAN {CHANNEL}: sudo ip link add dev {CHANNEL} type vcan && sudo ip link set up {CHANNEL}, "
        "or run under .ci/vcan-vm.sh (a User-Mode Linux guest with vcan)"))]

# On one CPU (the UML guest) the firmware's 1 kHz table needs more than the CPU has: the same tasks on a 100 Hz
# tick, as tests/test_e2e_vcan.py does; the lockstep sweep gets the same table, so the two compare.
SLOW_TABLE = """
[scheduler]
base_tick_hz = 100.0
spin_us = 0
""" + "".join(f"[tasks.{t}]\nperiod_ms = 10\n" for t in ("cpg", "ik", "imu_peduncle", "imu_fluke", "attack", "motor",
                                                        "rig"))


def _robot_config(path: Path, joint: str = "free") -> Path:
    text = f"[rig]\nenabled = true\n\n[plant.ft]\nport = 0\n\n[plant.fluke]\njoint = \"{joint}\"\nmaterial = \"rigid\"\n"
    path.write_text(text + (SLOW_TABLE if (os.cpu_count() or 1) < 2 else ""))
    return path


def _sim(caudal: list[str], robot: Path, where: Path, env: dict[str, str]) -> Proc:
    """``caudal sim`` serving the rig of ``robot``, once it says it is ready."""
    sim = Proc([*caudal, "sim", "--config", str(robot), "--dir", str(where), "--realtime",
                "--tick-hz", str(SIM_TICK_HZ)], env=env)
    try:
        sim.wait_for(SIM_READY, stream="stdout")
    except BaseException:
        sim.kill()
        raise
    return sim


def _sweep(caudal: list[str], config: Path, out: Path, *extra: str) -> tuple[int, dict, str]:
    """A real-rig sweep to its end: (exit code, its JSON summary, its stderr)."""
    r = subprocess.run([*without_fifo(), *caudal, "sweep", "--hal", "linux", "--config", str(config), *GRID,
                        "--rest-s", str(REST_S), "--fluke", "rigid", "--out", str(out), "--json", *extra],
                       capture_output=True, text=True, timeout=READY_S + 600)
    assert r.stdout.strip(), f"exit {r.returncode}, no summary: {r.stderr[-3000:]}"
    return r.returncode, json.loads(r.stdout), r.stderr


def _sweep_ok(caudal: list[str], config: Path, out: Path, *extra: str) -> tuple[list[dict], str]:
    """A real-rig sweep run again while a point failed because the host starved the firmware (its resume measures
    only those again): every summary, and the last stderr. Any other failure ends it."""
    runs = []
    for _ in range(TRIES):
        rc, summary, err = _sweep(caudal, config, out, *extra)
        runs.append(summary)
        if rc == 0 or not all("skipped" in (f["reason"] or "") for f in summary["failed"]):
            break
    assert rc == 0, (runs, err[-3000:])
    for i, r in enumerate(runs[:-1]):
        print(f"sweep {i + 1} of {len(runs)}: failed for the busy host: {r['failed']}")
    return runs, err


def _by_key(summary: dict) -> dict[str, dict]:
    return {p["key"]: p for p in summary["points"]}


def _lines(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def _stored(out: Path) -> dict[str, str]:
    """The points stored in ``out`` and their status, in the order they were stored."""
    path = out / "points.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    return {r["key"]: r["result"].get("status") for ln in lines if ln.endswith("}") and (r := json.loads(ln))}


def _motor_off_from_another_node() -> None:
    frame = Codec().encode_request("motor_off", 1)
    with can.Bus(interface="socketcan", channel=CHANNEL) as bus:
        bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))


def test_real_rig_sweep_against_caudal_sim(run_dir: Path, caudal: list[str]) -> None:
    d = run_dir
    robot = _robot_config(d / "robot.toml")
    # the same points in lockstep, the reference (one worker: the guest has one CPU)
    lock = subprocess.run([*caudal, "sweep", "--config", str(robot), *GRID, "--rest-s", str(REST_S),
                           "--joint", "free,locked", "--fluke", "rigid", "--workers", "1", "--no-plots",
                           "--out", str(d / "lockstep"), "--json"], capture_output=True, text=True, timeout=900)
    assert lock.returncode == 0, lock.stderr[-3000:]
    ref = _by_key(json.loads(lock.stdout))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with _sim(caudal, robot, d / "sim", env) as sim:
        config = d / "sim" / "config.toml"
        out = d / "tank"

        # ---- 1. the joint free: every point ok, the model's numbers, a rest before each zero ------------------
        runs, err = _sweep_ok(caudal, config, out, "--joint", "free", "--no-plots")
        free = runs[-1]
        assert runs[0]["ran"] == 2 and runs[0]["resumed"] == 0, runs[0]
        assert free["engine"] == "rig" and free["ran"] + free["resumed"] == 2, free
        assert free["stop"]["all_safe"] is True and free["stop"]["fault"] is None, free["stop"]
        pts = _by_key(free)
        assert [p["status"] for p in pts.values()] == ["ok", "ok"], pts
        for key, p in pts.items():
            want = ref[key]
            print(f"{key}: thrust {p['thrust_mean_n']:.3f} N (lockstep {want['thrust_mean_n']:.3f}), |T_x| "
                  f"{p['pitch_moment_abs_mean_nm']:.3f} N m (lockstep {want['pitch_moment_abs_mean_nm']:.3f}), "
                  f"bend at the zero {p['zero_theta_deg']} deg, {p['n_samples']} samples, {p['ticks_skipped']} ticks "
                  f"skipped (at most {p['longest_stall_ms']} ms at once), swing {p['amp_achieved_deg']:.2f} deg "
                  f"(lockstep {want['amp_achieved_deg']:.2f})")
            for name in ("thrust_mean_n", "pitch_moment_abs_mean_nm"):
                assert math.isfinite(p[name]), (key, name, p)
                assert abs(p[name] - want[name]) <= THRUST_TOL * abs(want[name]) + THRUST_ABS, (key, name, p, want)
            assert p["thrust_mean_n"] > 0, p  # the joint free: thrust forward, as the model gives
            assert p["zero_theta_deg"] is not None and abs(p["zero_theta_deg"]) <= REST_DEG, p
        # the rest between points, in the firmware's own time, in the first sweep (one session; a point failed
        # there for a busy host has its times too): point 2 ends no sooner than its rest (--rest-s after point 1,
        # then --rest-s of a still tail before the zero), its settle and its measured cycles; and it too was
        # zeroed on a tail at rest
        first = _by_key(runs[0])
        a, b = first["f1_a20_d90_free_rigid"], first["f1_a30_d90_free_rigid"]
        assert b["sim_time_s"] - a["sim_time_s"] >= 2 * REST_S + (1 + 2) / 1.0, (a, b)
        assert abs(b["zero_theta_deg"]) <= REST_DEG, b
        a = pts["f1_a20_d90_free_rigid"]

        # ---- 2. the same command again: it resumes, runs nothing -----------------------------------------------
        stored = _lines(out / "points.jsonl")
        rc, again, err = _sweep(caudal, config, out, "--joint", "free", "--no-plots")
        assert rc == 0, err[-3000:]
        assert again["ran"] == 0 and again["resumed"] == 2, again
        assert _lines(out / "points.jsonl") == stored
        assert _by_key(again)["f1_a20_d90_free_rigid"]["thrust_mean_n"] == a["thrust_mean_n"]

        # ---- 3. the safety chain: another node turns the motor off mid-sweep ---------------------------------
        out2 = d / "fault"
        keys = [f"f1_a{a}_d90_free_rigid" for a in (20, 30, 40, 50)]
        argv = [*without_fifo(), *caudal, "sweep", "--hal", "linux", "--config", str(config), "--freq-hz", "1",
                "--amp-deg", "20:50:10", "--settle-cycles", "1", "--cycles", "2", "--rest-s", str(REST_S),
                "--joint", "free", "--fluke", "rigid", "--no-plots", "--out", str(out2), "--json"]
        with Proc(argv, env=env) as sweep:
            # a point stored (measured, or failed because the busy host starved the firmware); the next under way
            sweep.wait_until(lambda: bool(_stored(out2)), "a point stored")
            _motor_off_from_another_node()
            before = _stored(out2)
            rc, stdout, err = sweep.finish(STOP_S + 300)
        assert rc == EXIT_FAULT_STOP, err[-3000:]
        s = json.loads(stdout)
        assert "motor-stopped-by-other" in s["stop"]["fault"] and s["stop"]["all_safe"] is True, s["stop"]
        kept = _by_key(s)
        for key, status in before.items():  # stored before the fault: kept as they were
            assert kept[key]["status"] == status, (key, kept)
        assert any(status == "ok" for status in before.values()) or all(
            "skipped" in kept[k]["reason"] for k in before), before
        after = keys[len(before):]
        assert after, f"the motor was turned off after the last point: {kept}"
        assert kept.get(after[0], {}).get("status") != "ok", kept  # under way at the fault: failed, or not begun
        assert all(k in s["not_run"] for k in after[1:]), s["not_run"]  # the sweep ended there
        assert sim.poll() is None, "the sim ended under the sweeps"
        rc, _, err = sim.stop(signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM, err[-3000:]

    # the rig rebuilt: the sim's tail with its joint locked (the plant's [plant.fluke] joint: how the rig is built)
    locked = _robot_config(d / "robot-locked.toml", joint="locked")
    with _sim(caudal, locked, d / "sim", env) as sim:
        # ---- 4. the rig rebuilt, joint locked, the same --out: one grid of both conditions ------------------
        runs, err = _sweep_ok(caudal, d / "sim" / "config.toml", out, "--joint", "locked")
        both = runs[-1]
        assert runs[0]["ran"] == 2 and both["grid"]["joint"] == ["free", "locked"], both["grid"]
        assert sorted(_by_key(both)) == sorted(ref), _by_key(both).keys()
        assert all(p["status"] == "ok" for p in both["points"]), both["points"]
        for key in ("f1_a20_d90_locked_rigid", "f1_a30_d90_locked_rigid"):
            p, want = _by_key(both)[key], ref[key]
            print(f"{key}: thrust {p['thrust_mean_n']:.3f} N (lockstep {want['thrust_mean_n']:.3f})")
            assert abs(p["thrust_mean_n"] - want["thrust_mean_n"]) <= THRUST_TOL * abs(want["thrust_mean_n"]) + THRUST_ABS
        assert json.loads((out / "sweep.json").read_text())["grid"]["joint"] == ["free", "locked"]
        csv_rows = (out / "sweep.csv").read_text().splitlines()[1:]
        assert sorted(r.split(",")[3] for r in csv_rows) == ["free", "free", "locked", "locked"], csv_rows
        assert (out / "heatmap_free_rigid.png").is_file() and (out / "heatmap_locked_rigid.png").is_file()

        rc, _, err = sim.stop(signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM, err[-3000:]
