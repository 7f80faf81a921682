"""The Haitai HT servo CAN protocol (HT-S-6025), as one declarative table.

This module is the only place that knows the protocol (SPEC §7). Classic CAN,
11-bit id ``(command << 4) | motor_id``; the reply carries the same id; data
little-endian; 1 Mbit/s by default; encoder 16384 counts per revolution of the
motor shaft (counts and speeds on the wire are the motor shaft's: the gear
ratio is applied by the driver).

What the SPEC states is marked (spec); what it leaves open is a decision of
this table, marked (ours), and documented in ``docs/motor.md``:

- read requests carry no data (spec: "read position/status"; ours: DLC 0);
- replies to 0x50-0x52 use the position layout, like 0x2F/0x53-0x56 (ours),
  so feedback goes on while the motor is off;
- the reply to 0x41 is the status layout (ours), so a clear is verified;
- the reply to 0x57 echoes the read/write byte and the loop speed (ours);
- the reply to 0x20 is one result byte, 1 = ok (ours);
- the set-origin reply is uint16 angle then one byte, 1 = ok (spec);
- the fault-code and run-state tables (ours: the public documentation of the
  HT family gives none; replace them here when the datasheet is known).
"""
from __future__ import annotations

from drivers.htmotor.schema import Command, Field, Protocol

FAULT_CODES: tuple[tuple[int, str], ...] = (
    (0, "no fault"),
    (1, "over-voltage: the supply is above the motor's limit; check the supply voltage"),
    (2, "under-voltage: the supply sagged; check the supply, its current limit and the power wiring"),
    (3, "over-temperature: let the motor cool and lower the swing amplitude or frequency"),
    (4, "over-current: the load is jammed or the tendons are over-tensioned; check the mechanics"),
    (5, "encoder fault: run the encoder calibration (0x20) with the motor unloaded"),
    (6, "stall: the position was not reached; check the tendons and the traction disc for a jam"),
)

RUN_STATES: tuple[tuple[int, str], ...] = (
    (0, "off"), (1, "open-loop"), (2, "speed"), (3, "position"), (4, "calibrating"), (5, "fault"),
)
RUN_STATE_NAMES: dict[int, str] = dict(RUN_STATES)  # run_state byte -> name, for the motor task, jog and doctor

OK_FLAG: tuple[tuple[int, str], ...] = ((0, "refused"), (1, "ok"))

_POSITION_REPLY = (
    Field("single_turn_counts", "H", unit="counts", doc="encoder angle within one turn, 0..16383"),
    Field("multi_turn_counts", "i", unit="counts", doc="accumulated encoder counts since the origin"),
    Field("speed_rpm", "h", 0.1, "rpm", "motor shaft speed"),
)
_STATUS_REPLY = (
    Field("voltage_v", "B", 0.2, "V", "supply voltage"),
    Field("current_a", "B", 0.03, "A", "phase current"),
    Field("temperature_c", "B", 0.4, "degC", "driver temperature"),
    Field("fault_code", "B", doc="0 = no fault", choices=FAULT_CODES),
    Field("run_state", "B", doc="what the motor is doing", choices=RUN_STATES),
)
_LOOP_SPEED = (
    Field("write", "B", doc="0 = read, 1 = write", choices=((0, "read"), (1, "write"))),
    Field("speed_rpm", "h", 0.1, "rpm", "position-loop speed limit (motor shaft)"),
)

HT_PROTOCOL = Protocol(
    name="haitai-ht",
    id_shift=4,
    byte_order="<",
    counts_per_rev=16384,
    bitrate=1_000_000,
    doc="Haitai HT servo CAN protocol (HT-S-6025)",
    fault_codes=FAULT_CODES,
    commands=(
        Command("calibrate_encoder", 0x20, (), (Field("ok", "B", choices=OK_FLAG),),
                "encoder calibration: the motor turns by itself; unloaded only"),
        Command("set_origin", 0x21, (),
                (Field("single_turn_counts", "H", unit="counts", doc="encoder angle taken as the origin"),
                 Field("ok", "B", choices=OK_FLAG)),
                "the present position becomes the origin (motor off)"),
        Command("read_position", 0x2F, (), _POSITION_REPLY, "read the position and speed"),
        Command("read_status", 0x40, (), _STATUS_REPLY, "read voltage, current, temperature, fault, state"),
        Command("clear_faults", 0x41, (), _STATUS_REPLY, "clear latched faults"),
        Command("motor_off", 0x50, (), _POSITION_REPLY, "motor off: free-wheel (the power-up state)"),
        Command("origin_multi_turn", 0x51, (), _POSITION_REPLY, "return to the origin, unwinding every turn"),
        Command("origin_shortest", 0x52, (), _POSITION_REPLY, "return to the origin by the shortest path"),
        Command("open_loop_power", 0x53, (Field("power", "h", unit="raw", doc="open-loop drive, signed"),),
                _POSITION_REPLY, "open-loop power"),
        Command("speed", 0x54, (Field("speed_rpm", "h", 0.1, "rpm", "speed set-point (motor shaft)"),),
                _POSITION_REPLY, "speed loop"),
        Command("absolute_position", 0x55, (Field("position_counts", "i", unit="counts", doc="target, multi-turn"),),
                _POSITION_REPLY, "position loop to an absolute multi-turn target"),
        Command("relative_position", 0x56, (Field("delta_counts", "i", unit="counts", doc="move by this much"),),
                _POSITION_REPLY, "position loop, relative to the present position"),
        Command("position_loop_speed", 0x57, _LOOP_SPEED, _LOOP_SPEED, "read or write the position-loop speed"),
    ),
)
