"""Which of a session's ports a run log records, and how (the taps themselves: :mod:`tools.runlog.taps`).

Each function fills ``notes`` (the manifest's ``ports``): per port, whether it is recorded and how, or why not.
"""
from __future__ import annotations

from typing import Any

from tools.runlog.taps import CableTap, CanSniffer, CanSource, WireTap, serial_tap


def port_names(session: Any, kind: str) -> list[str]:
    """The ports to record: in the simulator every port the world offers (the firmware may open one
    later, an IMU task on its first run: the simulated ports are made in advance, so handing one out
    early changes nothing); on real hardware only those the firmware has opened."""
    ports = session.firmware.ports
    if session.world is not None:
        return ports.names(kind)
    return sorted(n for k, n in ports.opened() if k == kind)


def can_sources(session: Any, notes: dict[str, dict[str, Any]]) -> list[CanSource]:
    fw = session.firmware
    out: list[CanSource] = []
    names = port_names(session, "can")
    if session.world is not None:
        world = session.world
        if names:
            label = names[0] if len(names) == 1 else "+".join(names)
            wire = world.can_wire()
            if wire is not None:
                how = (f"tap on the simulator's CAN wire {world.can_channel}; direction from who sent it (the devices "
                       "send only while they step)")
                out.append(WireTap(label, wire, lambda: bool(world.stepping), how))
            else:
                how = (f"sniffer on the simulated {world.can_interface} channel {world.can_channel}; direction from "
                       "the tick phase")
                out.append(CanSniffer(label, world.open_can(), "phase", how))
            for n in names:
                notes[f"can.{n}"] = {"recorded": True, "how": how}
        return out
    from hal.linux.can_bus import open_can  # real ports only
    for n in names:
        cfg = fw.config.hal.can.get(n)
        if cfg is None or cfg.interface != "socketcan":
            why = (f"interface {cfg.interface if cfg else '?'} cannot be shared with a second reader; "
                   "record it with the adapter's own tool")
            notes[f"can.{n}"] = {"recorded": False, "why": why}
            continue
        how = f"second SocketCAN socket on {cfg.channel}; direction from MSG_DONTROUTE (frames this host sent)"
        if cfg.channel.startswith("vcan"):
            how += ("; on a vcan every node is a socket of this host ('caudal sim' too), so the devices' "
                    "frames are marked T as well: the direction is not known")
        out.append(CanSniffer(n, open_can(f"{n}-log", cfg), "flags", how))
        notes[f"can.{n}"] = {"recorded": True, "how": how}
    return out


def serial_taps(session: Any, notes: dict[str, dict[str, Any]]) -> list[CableTap]:
    fw = session.firmware
    taps = []
    for n in port_names(session, "serial"):
        tap = serial_tap(n, fw.ports.serial(n))
        if tap is None:
            notes[f"serial.{n}"] = {"recorded": False, "why": "a real or pty serial line cannot be tapped from outside the firmware"}
        else:
            taps.append(tap)
            notes[f"serial.{n}"] = {"recorded": True, "how": tap.how}
    return taps


def datagram_notes(session: Any, notes: dict[str, dict[str, Any]]) -> None:
    """Datagram ports (the rig's F/T sensor) are not recorded: the rig's topics are in the log, but a
    replay cannot play the sensor's datagrams back, so a run with one is not replayable."""
    for n in port_names(session, "datagram"):
        notes[f"datagram.{n}"] = {"recorded": False, "why": "datagrams are not recorded (the rig.* topics are)"}


def pwm_adc(session: Any, notes: dict[str, dict[str, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    fw = session.firmware
    pwm, adc = {}, {}
    for n in port_names(session, "pwm"):
        pwm[n] = fw.ports.pwm(n)
        notes[f"pwm.{n}"] = {"recorded": True, "how": "output state after each tick's tasks"}
    for n in port_names(session, "adc"):
        if session.world is not None:
            adc[n] = fw.ports.adc(n)
            notes[f"adc.{n}"] = {"recorded": True, "how": "the simulated reading, after the world stepped"}
        else:
            notes[f"adc.{n}"] = {"recorded": False,
                                 "why": "reading a real converter again would add a conversion the firmware does not make"}
    return pwm, adc
