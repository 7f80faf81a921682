"""The link-loss watchdog: no ground-station HEARTBEAT for the configured time -> the configured action."""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mav2

from firmware_py.lifecycle import State
from mavlink_support import Rig


def _fault(r: Rig, name: str) -> dict | None:
    return next((f for f in r.fw.supervisor.as_dicts() if f["name"] == name), None)


def test_default_action_is_a_safe_stop_after_the_timeout() -> None:
    r = Rig(link_loss_timeout_s=1.5)
    try:
        r.step(2000)  # heartbeats at 10 Hz
        assert r.fw.topics.value("link.status").state == "connected" and r.fw.supervisor.stop_request is None
        silent_from = r.fw.scheduler.sim_time_s
        r.until(lambda: r.fw.supervisor.stop_request, max_ticks=3000, heartbeat_every=None)
        f = _fault(r, "link-lost")
        assert f is not None and f["action"] == "safe-stop" and f["source"] == "mavlink"
        # detected one activation (10 ms) after the limit, counted from the last heartbeat (sent at 1.9 s)
        assert 1.5 <= f["detected_at_s"] - (silent_from - 0.1) <= 1.5 + 0.02
        assert r.fw.topics.value("link.status").state == "lost"
        result = r.fw.safe_stop(r.fw.supervisor.stop_request.reason)
        assert result["all_safe"]
        texts = [m.text for m in r.gcs.of("STATUSTEXT")]
        assert any(t.startswith("link-lost") for t in texts)  # sent, for when the link comes back
    finally:
        r.close()


def test_disarm_action_keeps_running_and_the_link_comes_back() -> None:
    r = Rig(link_loss_timeout_s=1.0, link_loss_action="disarm")
    try:
        r.step(1000)
        r.step(1300, heartbeat_every=None)
        assert r.fw.supervisor.stop_request is None and _fault(r, "link-lost")["action"] == "hold"
        r.until(lambda: r.fw.lifecycle.state is State.INACTIVE, heartbeat_every=None)
        t = r.mark()
        r.gcs.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # still no heartbeat: arming is refused
        r.step(20, heartbeat_every=None)
        assert [m.result for m in r.gcs.of("COMMAND_ACK", t)] == [mav2.MAV_RESULT_FAILED]
        r.gcs.heartbeat()
        r.step(20, heartbeat_every=None)
        assert r.fw.topics.value("link.status").state == "connected"
        assert not r.fw.supervisor.active("link-lost")  # cleared by the heartbeat
        assert any(m.text == "ground station link back" for m in r.gcs.of("STATUSTEXT", t))
        t = r.mark()
        r.gcs.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert r.ack(mav2.MAV_CMD_COMPONENT_ARM_DISARM, t).result == mav2.MAV_RESULT_ACCEPTED
        assert r.fw.lifecycle.state is State.ACTIVE and r.link.link_losses == 1
    finally:
        r.close()


def test_no_ground_station_yet_is_not_a_link_loss() -> None:
    r = Rig(link_loss_timeout_s=0.5)
    try:
        r.step(3000, heartbeat_every=None)
        assert r.fw.topics.value("link.status").state == "waiting"
        assert r.fw.supervisor.stop_request is None and _fault(r, "link-lost") is None
    finally:
        r.close()


def test_only_ground_station_heartbeats_count() -> None:
    r = Rig(link_loss_timeout_s=0.5)
    try:
        r.step(300)
        for _ in range(15):  # an onboard computer's heartbeat (not MAV_TYPE_GCS) does not keep the link
            r.gcs.mav.heartbeat_send(mav2.MAV_TYPE_ONBOARD_CONTROLLER, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            r.step(100, heartbeat_every=None)
        assert r.fw.supervisor.stop_request is not None
    finally:
        r.close()
