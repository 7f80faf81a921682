"""The recorder: what a running firmware did, tick by tick.

A :class:`Recorder` is driven by two calls per tick — ``pre`` (after the
simulated devices stepped, before the tasks: the inputs of the tick) and
``post`` (after the tasks: their outputs, and the CAN frames of the whole tick) —
plus ``gap`` before the devices step when a CAN source tells the direction by
when it is drained (python-can's virtual bus: see :mod:`tools.runlog.taps`), and
hands each finished tick to a sink as a :class:`RawTick`: references to what the tick published (topic values
are frozen, so a reference is the value), no encoding. The run's sink
(:class:`tools.runlog.handoff.Handoff`) queues it for a writer thread, which
encodes it (:func:`encode_tick`) and writes the MCAP file; the replay's sink
encodes it at once and compares it with the recorded tick. Everything in a tick
record except the timing row is a function of the firmware's inputs, so a
lockstep run and its replay produce the same records.
"""
from __future__ import annotations

import logging
import time
from operator import attrgetter
from dataclasses import dataclass, field
from collections.abc import Callable
from typing import Any, Protocol

import can

from hal.adc import AnalogInput
from hal.errors import HalError
from hal.pwm import PwmOutput
from firmware_py.firmware import Firmware
from firmware_py.topics import Sample
from tools.runlog.encode import canonical, encode_value
from tools.runlog.taps import CableTap, CanSource, Seen, copy_message, pwm_state

log = logging.getLogger(__name__)

Drained = tuple[str, list[Seen]]  # a port's frames as its source gave them (frame, is_rx), oldest first


@dataclass(slots=True)
class RawTick:
    """One tick as the tick left it: references, not yet encoded (the writer thread encodes)."""

    tick: int | None  # None: frames and bytes after the last tick (while the firmware closed)
    t_ns: int
    ins: dict[str, Any] = field(default_factory=dict)  # life, adc, hw: plain values
    pub: list[tuple[str, Sample]] = field(default_factory=list)  # (topic, its sample: value, t_ns, seq)
    faults: list[Any] = field(default_factory=list)  # the supervisor's new (frozen) faults
    cleared: list[tuple[str, float]] = field(default_factory=list)
    pwm: dict[str, list[int | bool]] = field(default_factory=dict)
    # the frames as drained, per port: (the bus's frame, is_rx); the writer makes the log's copies (log_frames)
    frames: list[Drained] = field(default_factory=list)
    rx: dict[str, bytes] = field(default_factory=dict)
    tx: dict[str, bytes] = field(default_factory=dict)
    timing: tuple[float, list[float]] | None = None  # (tick us, the scheduler's run time totals, us, in table order)
    phase: str | None = None
    n_frames: int = 0  # how many frames ``frames`` holds in all
    can_epoch_s: int = 0  # added to the tick's time in the log's frame stamps (can-utils want epoch times)


def log_frames(raw: RawTick) -> list[can.Message]:
    """A raw tick's CAN frames as the log has them: copies, stamped with the tick's time and named by port.
    Made by the writer, not the tick: nothing changes a frame once it was sent (the direction is kept beside it)."""
    t = raw.can_epoch_s + raw.t_ns / 1e9
    return [copy_message(m, is_rx, t, port) for port, seen in raw.frames for m, is_rx in seen]


@dataclass(slots=True)
class TickRecord:
    """One tick encoded: its record (plain JSON values), CAN frames, serial bytes, wall timing."""

    tick: int | None
    data: dict[str, Any]
    frames: list[can.Message] = field(default_factory=list)
    rx: dict[str, bytes] = field(default_factory=dict)
    tx: dict[str, bytes] = field(default_factory=dict)
    timing: tuple[float, list[float]] | None = None
    pub_types: list[type] = field(default_factory=list)  # each published value's type (its channel's schema)

    @property
    def line(self) -> str:
        """The record as one canonical JSON text (what a run and its replay are compared by)."""
        return canonical(self.data)


def tick_rest(raw: RawTick) -> dict[str, Any]:
    """A raw tick's record without its lifecycle change, publications and faults (which have channels of
    their own in the MCAP file): plain JSON values."""
    data: dict[str, Any] = {"k": raw.tick, "t": raw.t_ns}
    if raw.phase is not None:
        data["phase"] = raw.phase
    for key, v in raw.ins.items():
        if key != "life":
            data[key] = encode_value(v)  # ADC readings may be NaN (a broken converter)
    if raw.cleared:
        data["cleared"] = [[n, encode_value(t)] for n, t in raw.cleared]
    if raw.pwm:
        data["pwm"] = raw.pwm
    rx = {k: len(v) for k, v in raw.rx.items() if v}
    tx = {k: len(v) for k, v in raw.tx.items() if v}
    if rx:
        data["rx"] = rx
    if tx:
        data["tx"] = tx
    if raw.n_frames:
        data["can"] = raw.n_frames
    return data


def encode_tick(raw: RawTick) -> TickRecord:
    """A raw tick as plain JSON values: the record the run log stores and the replay compares."""
    data = tick_rest(raw)
    life = raw.ins.get("life")
    if life is not None:
        data["life"] = life
    if raw.pub:
        data["pub"] = [[name, smp.seq, smp.t_ns, encode_value(smp.value)] for name, smp in raw.pub]
    if raw.faults:
        data["faults"] = [encode_value(f) for f in raw.faults]
    return TickRecord(raw.tick, data, log_frames(raw), {k: v for k, v in raw.rx.items() if v},
                      {k: v for k, v in raw.tx.items() if v}, raw.timing, [type(smp.value) for _, smp in raw.pub])


_CHANGES = attrgetter("changes")  # a simulated PWM's change count, read in C

#: what the hardware conditions are when nothing says otherwise (not written until they change)
_DEFAULT_HW: dict[str, Any] = {"clock_offset_ns": 0}


def default_condition(key: str) -> Any:
    return _DEFAULT_HW.get(key, False)


class Sink(Protocol):
    def write(self, raw: RawTick) -> None: ...

    def close(self) -> None: ...


class Recorder:
    def __init__(self, fw: Firmware, sink: Sink, *, can_sources: list[CanSource],
                 serial_taps: list[CableTap], pwm: dict[str, PwmOutput], adc: dict[str, AnalogInput],
                 timing: bool = True, can_epoch_s: int = 0,
                 on_error: Callable[[Exception], None] | None = None) -> None:
        self.fw = fw
        # a failure inside the recorder's per-tick calls goes here (the recording ends, the run goes on); None: raised
        self.on_error = on_error
        self.can_epoch_s = can_epoch_s  # added to the run's clock in can.log (can-utils want epoch times)
        self.sink = sink
        self.can_sources = can_sources
        self._phased = [src for src in can_sources if src.phased]  # drained at each phase of the tick, not only after it
        self.serial_taps = serial_taps
        self.pwm = dict(sorted(pwm.items()))
        self.adc = dict(sorted(adc.items()))
        self.tick_ns = fw.scheduler.tick_ns
        self._journal = fw.topics.journal()  # every publication from now on, in order
        self._pwm_last: dict[str, list[int | bool]] = {n: pwm_state(p) for n, p in self.pwm.items()}
        self._adc_last: dict[str, Any] = {}
        self._life: Any = None  # the lifecycle state last recorded (the first tick says the one it began in)
        self._n_faults = len(fw.supervisor.faults)
        self._n_cleared = len(fw.supervisor.cleared)
        self._frames: list[Drained] = []
        self._n_frames = 0
        self._rx: dict[str, bytes] = {}
        self._in: dict[str, Any] = {}
        self._hw: dict[str, Any] = {}
        # the hardware conditions, compared as one tuple per tick (a dict only when one changed)
        # In real time the clock's offset from the tick's nominal time is the tick's own lateness (the run's
        # summary has it), not a condition a fault set: only a simulated clock is moved by one.
        self._clock = fw.ports.clock
        self._sim_clock = not self._clock.realtime
        self._hosts = [t.host for t in serial_taps]
        self._fail_ports = [p for p in self.pwm.values() if hasattr(p, "fail_writes")]  # the simulated PWM's fault hook
        self._cond_keys = (*(("clock_offset_ns",) if self._sim_clock else ()),
                           *(f"serial.{t.port}.unplugged" for t in serial_taps),
                           *(f"pwm.{n}.fail_writes" for n, p in self.pwm.items() if hasattr(p, "fail_writes")))
        self._cond_last: tuple[Any, ...] = tuple(default_condition(k) for k in self._cond_keys)
        # the flags among them, in _cond_keys' order: each serial host's 'unplugged', each PWM's 'fail_writes'
        self._flag_objs: list[Any] = [*self._hosts, *self._fail_ports]
        self._flag_attrs = ["unplugged"] * len(self._hosts) + ["fail_writes"] * len(self._fail_ports)
        self._pwm_ports = list(self.pwm.items())
        self._pwm_raw = {n: (p.pulse_ns, p.period_ns, p.enabled) for n, p in self._pwm_ports}
        # the simulated PWM counts its changes: one number per port to compare per tick; other ports are read each tick
        self._pwm_counted = [p for _, p in self._pwm_ports if isinstance(getattr(p, "changes", None), int)]
        self._pwm_uncounted = len(self._pwm_counted) != len(self._pwm_ports)
        self._pwm_changes = list(map(_CHANGES, self._pwm_counted))
        self._timing = timing
        self._w_pre = 0.0
        self.ticks = 0
        self.frames_total = 0
        self.last_tick: int | None = None
        self.stop_tick: int | None = None  # the first tick that began in a safe stop
        self.closed = False
        self._released = False
        self.initial_pwm = {n: list(v) for n, v in self._pwm_last.items()}

    # ---- per tick ------------------------------------------------------------------
    def _drain(self, sources: list[CanSource], phase: str) -> None:
        for src in sources:
            got = src.drain(phase)
            if got:
                self._frames.append((src.port, got))
                self._n_frames += len(got)

    def _failed(self, exc: Exception) -> None:
        if self.on_error is None:
            raise exc
        self.on_error(exc)

    def gap(self, now_ns: int) -> None:
        """Frames a phased CAN source saw since the last tick's tasks (called before the devices step)."""
        if not self.closed and self._phased:
            try:
                self._drain(self._phased, "gap")
            except Exception as exc:  # noqa: BLE001 - the recording's failure, not the run's (on_error)
                self._failed(exc)

    def pre(self, tick: int, now_ns: int) -> None:
        """The tick's inputs: what the devices sent while they stepped, the ADC readings, the conditions."""
        if self.closed:
            return
        try:
            if self._timing:
                self._w_pre = time.perf_counter()
            if self._phased:
                self._drain(self._phased, "pre")
            # the bytes the devices delivered while they stepped (devices deliver only then); a loop, not a
            # comprehension, which costs the tick a function call of its own
            rx: dict[str, bytes] = {}
            for tap in self.serial_taps:
                if tap.rx_pending:
                    rx[tap.port] = tap.take_rx()
            self._rx = rx
            ins: dict[str, Any] = {}
            state = self.fw.lifecycle.state
            if state is not self._life:
                self._life = state
                ins["life"] = state.value
                if state.value == "stopping" and self.stop_tick is None:
                    self.stop_tick = tick
            if self.adc:
                adc = {}
                for name, port in self.adc.items():
                    try:
                        v: Any = port.read_volts()
                    except HalError as exc:
                        v = {"error": str(exc)}
                    if self._adc_last.get(name) != v:
                        adc[name] = v
                        self._adc_last[name] = v
                if adc:
                    ins["adc"] = adc
            cond = self._conditions(now_ns)
            if cond != self._cond_last:
                hw = {k: v for k, v, old in zip(self._cond_keys, cond, self._cond_last) if v != old}
                ins["hw"] = hw
                self._hw.update(hw)
                self._cond_last = cond
            self._in = ins
        except Exception as exc:  # noqa: BLE001 - the recording's failure, not the run's (on_error)
            self._failed(exc)

    def _pwm_changed(self) -> dict[str, list[int | bool]]:
        """The PWM outputs whose state differs from the last recorded (each read through its port)."""
        self._pwm_changes = list(map(_CHANGES, self._pwm_counted))
        pwm: dict[str, list[int | bool]] = {}
        raw_last = self._pwm_raw
        for name, port in self._pwm_ports:
            st_raw = (port.pulse_ns, port.period_ns, port.enabled)  # compared as read, converted only on a change
            if st_raw != raw_last[name]:
                raw_last[name] = st_raw
                st = pwm_state(port)
                if st != self._pwm_last[name]:
                    pwm[name] = st
                    self._pwm_last[name] = st
        return pwm

    def _conditions(self, now_ns: int) -> tuple[Any, ...]:
        """Hardware conditions a fault can change and the firmware reacts to (replay sets them again)."""
        flags = map(getattr, self._flag_objs, self._flag_attrs)  # read in C: one pass over (object, attribute) pairs
        if self._sim_clock:
            return (self._clock.now_ns() - now_ns, *flags)
        return tuple(flags)

    def post(self, tick: int, now_ns: int) -> RawTick | None:
        """The tick's outputs, by reference; hands the record to the sink (no encoding here)."""
        if self.closed:
            return None
        try:
            for src in self.can_sources:
                got = src.drain("post")
                if got:
                    self._frames.append((src.port, got))
                    self._n_frames += len(got)
            j = self._journal
            pub: list[tuple[str, Sample]] = []
            if j:
                pub = j[:]  # the samples themselves (immutable): unpacked by the writer
                j.clear()
            sup = self.fw.supervisor
            faults: list[Any] = []
            cleared: list[tuple[str, float]] = []
            if len(sup.faults) != self._n_faults:
                faults = sup.faults[self._n_faults:]
                self._n_faults = len(sup.faults)
            if len(sup.cleared) != self._n_cleared:
                cleared = sup.cleared[self._n_cleared:]
                self._n_cleared = len(sup.cleared)
            pwm: dict[str, list[int | bool]] = {}
            if self._pwm_uncounted or self._pwm_changes != list(map(_CHANGES, self._pwm_counted)):
                pwm = self._pwm_changed()
            tx: dict[str, bytes] = {}
            for tap in self.serial_taps:
                if tap.tx_pending:
                    tx[tap.port] = tap.take_tx()
            frames = self._frames
            n_frames = self._n_frames
            if n_frames:
                self._frames = []
                self._n_frames = 0
            else:
                frames = []
            timing = None
            if self._timing:  # the tick's wall time and the scheduler's run totals: the writer takes the differences
                timing = ((time.perf_counter() - self._w_pre) * 1e6, self.fw.scheduler.run_us_totals())
            raw = RawTick(tick, now_ns, self._in, pub, faults, cleared, pwm, frames, self._rx, tx, timing, None,
                          n_frames, self.can_epoch_s)
            self._in = {}
            self.ticks += 1
            self.frames_total += n_frames
            self.last_tick = tick
            self.sink.write(raw)
            return raw
        except Exception as exc:  # noqa: BLE001 - the recording's failure, not the run's (on_error)
            self._failed(exc)
            return None

    def finish(self) -> RawTick | None:
        """After the firmware closed its parts: what it sent after the last tick."""
        if self.closed:
            return None
        t_ns = ((self.last_tick if self.last_tick is not None else -1) + 1) * self.tick_ns
        self._drain(self.can_sources, "close")
        tx = {tap.port: tap.take_tx() for tap in self.serial_taps if tap.tx_pending}
        frames, n_frames = self._frames, self._n_frames
        self._frames, self._n_frames = [], 0
        if not (frames or tx):
            return None
        raw = RawTick(None, t_ns, frames=frames, tx=tx, phase="close", n_frames=n_frames, can_epoch_s=self.can_epoch_s)
        self.frames_total += n_frames
        self.sink.write(raw)
        return raw

    def close(self) -> None:
        """Stop recording and release the taps, the sniffers and the files (each even if another fails)."""
        self.closed = True
        if self._released:
            return
        self._released = True
        self.fw.topics.close_journal(self._journal)
        for part in [*self.serial_taps, *self.can_sources, self.sink]:
            try:
                part.close()
            except Exception as exc:  # noqa: BLE001 - release the rest
                log.warning("run log: closing %s failed: %s", type(part).__name__, exc)
