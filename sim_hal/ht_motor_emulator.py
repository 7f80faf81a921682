"""An HT-S-6025 on a python-can bus: decodes requests, moves the plant, replies as the device.

In lockstep the world steps its devices before the firmware's tasks each tick,
so frames the driver sends in tick k are read here in tick k+1. They are taken
as received at the previous step's time (when they were sent); the command
acts from then, and its reply is due ``latency_us`` (plus any injected delay)
later and goes out at the first step at or after that. With a latency below
one tick the driver reads the reply in tick k+1. Nothing here reads the wall
clock in lockstep, so runs repeat bit for bit.

Fault hooks: :meth:`stop_answering` (dead, or replies lost), :meth:`inject_fault`
(a fault code; the motor turns off and refuses motion until cleared),
:meth:`set_reply_delay_ms` (late replies).

When its CAN interface goes down (``ip link set vcan0 down``: python-can raises
``CanOperationError``) the emulator does not stop: it logs once what happened
and how to bring the interface back, counts ``bus_errors``, keeps its plant
running and takes frames again as soon as the interface is up (the firmware
sees a motor that went silent and came back, as on a cut bus).

Run on its own against SocketCAN (another process drives it)::

    python -m sim_hal.ht_motor_emulator --interface socketcan --channel vcan0
"""
from __future__ import annotations

import argparse
import heapq
import logging
import time
from collections.abc import Callable
from typing import Any

import can

from drivers.htmotor.codec import HT_CODEC, Codec, CodecError
from sim_hal.ht_motor_plant import MotorPlant, MotorPlantConfig

log = logging.getLogger(__name__)

_RUN_STATE = {"off": 0, "power": 1, "speed": 2, "position": 3}
_MOTION = {"open_loop_power": "power", "speed": "speed", "absolute_position": "position",
           "relative_position": "position", "origin_multi_turn": "position", "origin_shortest": "position"}


class HtMotorEmulator:
    name = "motor"

    def __init__(self, bus: can.BusABC, params: MotorPlantConfig | None = None, codec: Codec = HT_CODEC,
                 output: Callable[[float], None] | None = None) -> None:
        self.bus = bus
        self.params = params or MotorPlantConfig()
        self.codec = codec
        self.plant = MotorPlant(self.params)
        self.output = output  # called with the true output angle (deg) after each step
        self._world: Any = None
        self._push_angle: Callable[[float], None] | None = None  # world.tail.set_gamma2_deg, once the world has a tail
        self._last_ns: int | None = None
        self._replies: list[tuple[int, int, str, dict[str, Any] | None]] = []
        self._seq = 0
        self.answering = True
        self.acting = True
        self.extra_delay_ns = 0
        self._latency_ns = round(self.params.latency_us * 1e3)
        self.counts = {"requests": 0, "replies": 0, "ignored": 0, "bad_frames": 0, "refused": 0, "bus_errors": 0}
        self.bus_down_since_ns: int | None = None  # the interface failed then and has not worked since
        # commands answered with the status layout (voltage first), the others with their own
        self._status_replies = frozenset(c.name for c in codec.protocol.commands
                                         if c.reply and c.reply[0].name == "voltage_v")

    @classmethod
    def for_world(cls, world: Any) -> HtMotorEmulator:
        """The motor of a :class:`~sim_hal.world.SimWorld`: its own bus end, ``[plant.motor]``, and the
        output angle pushed to ``world.tail.set_gamma2_deg`` when the world has a tail plant."""
        emu = cls(world.open_can(), world.plant.motor)
        emu._world = world
        return emu

    # ---- fault hooks -----------------------------------------------------------
    def stop_answering(self, still_acts: bool = False) -> None:
        """No more replies; with ``still_acts`` the motor still obeys (a broken TX line), else it is dead."""
        self.answering = False
        self.acting = still_acts

    def resume_answering(self) -> None:
        self.answering = True
        self.acting = True

    def inject_fault(self, code: int) -> None:
        """Latch fault ``code`` (0 clears it at once): the motor turns off and refuses motion until cleared."""
        if code:
            self.plant.trip(code)
        else:
            self.plant.fault_code = 0

    def set_reply_delay_ms(self, ms: float) -> None:
        """Extra delay on every reply from now on (0 = only the configured latency)."""
        if ms < 0:
            raise ValueError(f"reply delay must be >= 0 ms, got {ms}")
        self.extra_delay_ns = round(ms * 1e6)

    # ---- stepping ------------------------------------------------------------------
    def step(self, now_ns: int) -> None:
        """Lockstep: take what arrived since the last step, then advance to ``now_ns``."""
        rx_ns = now_ns if self._last_ns is None else self._last_ns
        if self._last_ns is None:
            self._last_ns = now_ns
        while (msg := self._recv(0.0)) is not None:
            self.handle(msg, rx_ns)
        self.advance(now_ns)

    # ---- the bus going down and up ---------------------------------------------------
    def _recv(self, timeout_s: float) -> can.Message | None:
        try:
            msg = self.bus.recv(timeout=timeout_s)
        except can.CanOperationError as exc:
            self._bus_failed(exc)
            return None
        if msg is not None and self.bus_down_since_ns is not None:
            self._bus_back()
        return msg

    def _bus_failed(self, exc: BaseException) -> None:
        self.counts["bus_errors"] += 1
        if self.bus_down_since_ns is None:
            self.bus_down_since_ns = self._last_ns or 0  # the emulator's own time: no wall clock in lockstep
            ch = next((c for c in (getattr(self.bus, "channel", None), getattr(self.bus, "channel_id", None))
                       if isinstance(c, str)), self.bus.channel_info)  # socketcan's "vcan0", virtual's name
            log.error("emulated motor: its CAN interface %s failed (%s): the interface is down or gone. Frames are "
                      "lost until it is up again: sudo ip link set %s up (for vcan: sudo modprobe vcan && sudo ip "
                      "link add dev %s type vcan first if it was deleted). Still serving, retrying.", ch, exc, ch, ch)

    def _bus_back(self) -> None:
        down_s = ((self._last_ns or 0) - (self.bus_down_since_ns or 0)) / 1e9
        self.bus_down_since_ns = None
        log.warning("emulated motor: CAN interface works again after %.1f s down", down_s)

    def advance(self, now_ns: int) -> None:
        """Move the plant to ``now_ns`` and send the replies that are due."""
        if self._last_ns is not None and now_ns > self._last_ns:
            self.plant.advance((now_ns - self._last_ns) / 1e9)
        self._last_ns = now_ns if self._last_ns is None else max(self._last_ns, now_ns)
        while self._replies and self._replies[0][0] <= now_ns:
            _, _, command, values = heapq.heappop(self._replies)
            self._send(command, values)
        sink = self.output or self._push_angle
        if sink is None and self._world is not None:
            tail = getattr(self._world, "tail", None)  # built after the motor: looked up until it is there
            sink = self._push_angle = getattr(tail, "set_gamma2_deg", None)
        if sink is not None:
            sink(self.plant.output_deg)

    def handle(self, msg: can.Message, rx_ns: int) -> None:
        """Act on one received frame (the plant is at ``rx_ns``) and schedule its reply."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        found = self.codec.command_of(msg.arbitration_id)
        if found is None or found[1] != self.params.motor_id:
            self.counts["ignored"] += 1
            return
        try:
            d = self.codec.decode_request(msg.arbitration_id, msg.data)
        except CodecError as exc:
            self.counts["bad_frames"] += 1
            log.debug("emulated motor: %s", exc)
            return
        if not self.acting:
            return
        self.counts["requests"] += 1
        fixed = self._act(d.command, d.values)
        if self.answering:
            due = rx_ns + self._latency_ns + self.extra_delay_ns
            heapq.heappush(self._replies, (due, self._seq, d.command, fixed))
            self._seq += 1

    def _act(self, command: str, v: Any) -> dict[str, Any] | None:
        """Apply ``command``; returns reply values fixed now, or None (built when the reply goes out)."""
        pl = self.plant
        cpd = 360.0 / self.params.counts_per_rev
        if command in _MOTION:
            if command == "absolute_position":
                goal = pl.counts_to_deg(v["position_counts"])
            elif command == "relative_position":
                goal = pl.pos_deg + v["delta_counts"] * cpd
            elif command == "origin_multi_turn":
                goal = pl.origin_deg
            elif command == "origin_shortest":
                c, n = pl.counts, self.params.counts_per_rev
                goal = pl.counts_to_deg(c - ((c + n // 2) % n - n // 2))
            else:
                goal = v.get("speed_rpm", 0.0) * 6.0 if command == "speed" else float(v.get("power", 0))
            if not pl.command(_MOTION[command], goal):
                self.counts["refused"] += 1
        elif command == "motor_off":
            pl.command("off")
        elif command == "clear_faults":
            pl.clear_fault()
        elif command == "position_loop_speed":
            if v["write"] == 1:
                pl.loop_speed_dps = abs(v["speed_rpm"]) * 6.0
            return {"write": v["write"], "speed_rpm": round(pl.loop_speed_dps / 6.0, 1)}
        elif command == "set_origin":
            ok = pl.mode == "off" and abs(pl.vel_dps) < 1e-9
            angle = pl.raw_single_turn
            if ok:
                pl.origin_deg = pl.pos_deg
            return {"single_turn_counts": angle, "ok": int(ok)}
        elif command == "calibrate_encoder":
            return {"ok": int(pl.mode == "off")}
        return None

    def _reply_values(self, command: str) -> dict[str, Any]:
        pl = self.plant
        if command in self._status_replies:
            return {"voltage_v": self.params.supply_v, "current_a": min(pl.current_a, 7.65),
                    "temperature_c": max(0.0, min(pl.temperature_c, 102.0)), "fault_code": pl.fault_code,
                    "run_state": 5 if pl.fault_code else _RUN_STATE[pl.mode]}
        c = pl.counts
        wrapped = (c + (1 << 31)) % (1 << 32) - (1 << 31)
        rpm = max(-3276.8, min(3276.7, pl.vel_dps / 6.0))
        return {"single_turn_counts": c % self.params.counts_per_rev, "multi_turn_counts": wrapped,
                "speed_rpm": round(rpm, 1)}

    def _send(self, command: str, values: dict[str, Any] | None) -> None:
        frame = self.codec.encode_reply_map(command, self.params.motor_id, values or self._reply_values(command))
        try:
            self.bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
            self.counts["replies"] += 1
        except can.CanOperationError as exc:
            self._bus_failed(exc)  # logged once; the reply is lost, as on a bus that is down
        except can.CanError as exc:
            log.warning("emulated motor could not reply: %s", exc)
        else:
            if self.bus_down_since_ns is not None:
                self._bus_back()

    # ---- on its own, in real time ----------------------------------------------
    def serve(self, should_stop: Callable[[], bool], poll_s: float = 0.0005, retry_s: float = 0.1) -> None:
        """Real-time loop (its own process or thread): frames are taken as received when read.
        While the interface is down it is tried again every ``retry_s``."""
        while not should_stop():
            wait = poll_s
            if self._replies:
                wait = max(0.0, min(wait, (self._replies[0][0] - time.monotonic_ns()) / 1e9))
            if self.bus_down_since_ns is not None:
                time.sleep(retry_s)  # a bus that fails at once would spin
            msg = self._recv(wait)
            now = time.monotonic_ns()
            self.advance(now)
            if msg is not None:
                self.handle(msg, now)
                self.advance(now)

    def close(self) -> None:
        self.bus.shutdown()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_hal.ht_motor_emulator", description="an emulated HT-S-6025 on a CAN bus")
    p.add_argument("--interface", default="socketcan")
    p.add_argument("--channel", default="vcan0")
    p.add_argument("--motor-id", type=int, default=1)
    p.add_argument("--latency-us", type=float, default=300.0)
    p.add_argument("--duration", type=float, default=0.0, help="seconds to run (0 = until killed)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        bus = can.Bus(interface=args.interface, channel=args.channel)
    except (can.CanError, OSError, ValueError) as exc:
        log.error("cannot open %s:%s (%s); for vcan0: modprobe vcan && ip link add dev vcan0 type vcan "
                  "&& ip link set up vcan0", args.interface, args.channel, exc)
        return 1
    emu = HtMotorEmulator(bus, MotorPlantConfig(motor_id=args.motor_id, latency_us=args.latency_us))
    end = None if args.duration <= 0 else time.monotonic() + args.duration
    log.info("emulated HT-S-6025 id %d on %s:%s", args.motor_id, args.interface, args.channel)
    try:
        emu.serve(lambda: end is not None and time.monotonic() >= end)
    except KeyboardInterrupt:
        pass
    finally:
        emu.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
