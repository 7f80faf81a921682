"""``caudal run --mavlink URL``: the contract, in lockstep and in real time, and MAVProxy as a ground station."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav2

from conftest import ROOT, caudal_cmd
from mavlink_support import Gcs, free_udp_port
from procs import READY_S, RUN_READY, Proc
from sim_hal.serial_pipe import PtyPair


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*caudal_cmd(), "run", "--no-progress", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def test_lockstep_run_serves_udpout_and_summarises_the_link() -> None:
    port = free_udp_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}")
    try:
        proc = subprocess.Popen([*caudal_cmd(), "run", "--no-progress", "--duration", "3", "--json", "--mavlink",
                                 f"udpout:127.0.0.1:{port}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, cwd=ROOT)
        got = []
        while proc.poll() is None:  # lockstep runs faster than real time: read as it comes (socket buffer)
            got += gcs.poll()
            time.sleep(0.001)
        out, err = proc.communicate(timeout=60)
        got += gcs.poll()
        assert proc.returncode == 0, err
        s = json.loads(out)
        m = s["mavlink"]
        assert m["url"] == f"udpout:127.0.0.1:{port}" and m["link_bytes_per_s"] == 92160.0
        assert "mavlink" in s["tasks"] and s["tasks"]["mavlink"]["runs"] >= 299
        sent = {t: v["count"] for t, v in m["tx_messages"].items()}
        assert sent["HEARTBEAT"] >= 3
        seen: dict[str, int] = {}
        for msg in got:
            seen[msg.get_type()] = seen.get(msg.get_type(), 0) + 1
        assert seen == sent  # every frame counted was received, and nothing else
        assert s["counters"]["mavlink"]["tx_bytes"] == m["tx_bytes"]
    finally:
        gcs.close()


def test_a_serial_device_url_with_its_baud() -> None:
    pty = PtyPair()
    try:
        p = _run("--duration", "2", "--json", "--mavlink", f"{pty.slave_path},9600")
        assert p.returncode == 0, p.stderr
        m = json.loads(p.stdout)["mavlink"]
        assert m["link_bytes_per_s"] == 960.0 and m["tx_peak_bytes_per_s"] <= 768
        data = b""
        for _ in range(50):
            chunk = pty.read(65536)
            if not chunk:
                break
            data += chunk
        msgs = mav2.MAVLink(None, 255, 190).parse_buffer(data) or []
        assert len(data) == m["tx_bytes"] and any(x.get_type() == "HEARTBEAT" for x in msgs)
    finally:
        pty.close()


@pytest.mark.parametrize("url,msg", [("bogus:1:2", "unknown scheme"), ("udpout:127.0.0.1", "HOST:PORT"),
                                     ("/dev/ttyUSB0,fast", "baud rate")])
def test_bad_urls_say_what_to_write(url: str, msg: str) -> None:
    p = _run("--duration", "0.1", "--mavlink", url)
    assert p.returncode == 2 and msg in p.stderr and "Traceback" not in p.stderr


def test_an_unusable_serial_device_or_key_file_stops_before_running(tmp_path: Path) -> None:
    p = _run("--duration", "0.1", "--mavlink", "/dev/does-not-exist,9600")
    # a device that is not there is the machine, not the file: unreachable (tools/exits.py), with the fix
    assert p.returncode == 3 and "/dev/does-not-exist" in p.stderr and "Traceback" not in p.stderr
    assert "fix:" in p.stderr
    key = tmp_path / "k"
    key.write_text("00" * 32)
    os.chmod(key, 0o644)
    p = _run("--duration", "0.1", "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}", "--mavlink-key", str(key))
    assert p.returncode == 2 and f"chmod 600 {key}" in p.stderr and "00" * 32 not in p.stderr + p.stdout


def test_a_configured_link_and_the_human_summary(tmp_path: Path) -> None:
    port = free_udp_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}")
    cfg = tmp_path / "robot.toml"
    cfg.write_text(f'[robot]\nprofile = "mfc-fish"\n\n[mavlink]\nurl = "udpout:127.0.0.1:{port}"\nlink_baud = 9600\n')
    try:
        p = _run("--duration", "2", "--config", str(cfg))
        assert p.returncode == 0, p.stderr
        assert "mavlink" in p.stdout and "tx_bytes" in p.stdout  # the task row and the link's counters
        assert any(m.get_type() == "DEBUG_VECT" and m.name == "MFC_X" for m in gcs.poll())
    finally:
        gcs.close()


@pytest.mark.live
def test_realtime_run_answers_a_ground_station_on_udpin() -> None:
    """The link listens once the run says it runs; from then on the ground station is answered, however long
    the machine takes to get there (the run is open-ended and stopped by the test)."""
    port = free_udp_port()
    gcs = Gcs(f"udpout:127.0.0.1:{port}")
    acks, hbs = [], []
    with Proc([*caudal_cmd(), "run", "--no-progress", "--json", "--realtime", "--duration", "0",
               "--mavlink", f"udpin:127.0.0.1:{port}"], cwd=ROOT) as proc:
        try:
            proc.wait_for(RUN_READY)
            sent_cmd = False

            def answered() -> bool:
                nonlocal sent_cmd
                gcs.heartbeat()  # udpin: the firmware learns where the ground station is from what it sends
                for m in gcs.poll():
                    if m.get_type() == "HEARTBEAT":
                        hbs.append(m)
                    elif m.get_type() == "COMMAND_ACK":
                        acks.append(m)
                if hbs and not sent_cmd:
                    gcs.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0)
                    sent_cmd = True
                return bool(acks)

            proc.wait_until(answered, "a HEARTBEAT and the COMMAND_ACK of a DISARM", every_s=0.1)
            rc, out, err = proc.stop(signal.SIGTERM)
        finally:
            gcs.close()
    assert rc == 128 + signal.SIGTERM, err
    assert hbs and acks and acks[0].result == mav2.MAV_RESULT_ACCEPTED
    m = json.loads(out)["mavlink"]
    assert m["commands"]["accepted"] == 1 and m["link"]["gcs_system_id"] == 255


def _mavproxy() -> str | None:
    exe = Path(sys.executable).with_name("mavproxy.py")
    return str(exe) if exe.exists() else shutil.which("mavproxy.py")


@pytest.mark.live
@pytest.mark.skipif(_mavproxy() is None, reason="MAVProxy not installed: pip install --no-deps mavproxy "
                    "(with its dependencies it pulls opencv and vtk; headless it needs only pymavlink and pyserial)")
def test_mavproxy_as_the_ground_station(tmp_path: Path) -> None:
    pexpect = pytest.importorskip("pexpect")
    port = free_udp_port()
    with Proc([*caudal_cmd(), "run", "--no-progress", "--json", "--realtime", "--duration", "0",
               "--mavlink", f"udpout:127.0.0.1:{port}"], cwd=ROOT) as proc:
        proc.wait_for(RUN_READY)
        child = pexpect.spawn(_mavproxy(), [f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path}",
                                            "--aircraft=caudal", "--cmd=set param_ftp 0"],
                              encoding="utf-8", timeout=READY_S, cwd=str(tmp_path))
        try:
            child.expect("Detected vehicle 1:1")
            child.expect(r"Received \d+ parameters")
            child.sendline("param show SR_CPG")
            child.expect(r"SR_CPG\s+10\.0")
            child.sendline("param set SR_CPG 500")  # out of range: refused, the operator is told why
            child.expect("SR_CPG: 500 outside 0..50 Hz")
            child.sendline("param set SR_CPG 2")
            # read back from the firmware, not from MAVProxy's cache: 'param show' right after the set printed the
            # cached 10.0 on a busy machine, before the set's PARAM_VALUE came back; the read is answered after the set
            child.sendline("param fetch SR_CPG")
            child.expect(r"SR_CPG = 2\.0")
            child.sendline("disarm")
            child.expect("COMPONENT_ARM_DISARM: ACCEPTED")
            child.expect("DISARMED")
            child.sendline("arm throttle")
            child.expect("COMPONENT_ARM_DISARM: ACCEPTED")
            child.sendline("exit")
        finally:
            child.close(force=True)
        rc, out, _ = proc.stop(signal.SIGTERM)  # the firmware's own safe stop, then the summary
    assert rc == 128 + signal.SIGTERM
    m = json.loads(out)["mavlink"]
    assert m["params"]["sets_accepted"] == 1 and m["params"]["sets_refused"] >= 1
    assert m["commands"]["accepted"] == 2
