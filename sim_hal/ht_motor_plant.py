"""The HT-S-6025's "true" dynamics behind the emulator (``[plant.motor]``).

Motor-shaft frame, degrees. Position loop: the speed set-point is the
largest that can still brake onto the target at the acceleration limit
(``sqrt(2 a |e|)``), capped by the position-loop speed; the speed follows it
at the acceleration limit. Speed loop and open-loop power (steady speed
proportional to power) use the same acceleration limit; off free-wheels to
rest at a friction deceleration. Integration is fixed-step (``substep_us``),
so a result does not depend on how often the emulator is stepped. A motor at
rest (a substep that leaves it exactly as it was: off and still, or holding its
target) is not stepped through the rest of the advance: a fixed point stays one.

Defaults (stated, plausible for a 60 mm-class brushless servo driving a light
traction disc): 400 rpm, 30,000 deg/s^2, 24 V; the tail at 3 Hz and 62 deg of
gamma2 needs about 195 rpm and 22,000 deg/s^2 at its peaks.

**Torque.** The traction disc carries the pitch tendons, which pull back on it
(``load``: the torque the disc must give to hold them, from the tail plant, and its
growth with the angle, taken once per advance and held linear over it). The
motor gives at most ``peak_torque_nm`` at stall, falling linearly to zero at
``no_load_speed_rpm`` (a DC machine at a fixed supply: the back-EMF eats the
voltage); the rotor and the disc are light against the tail (their inertia,
~6e-5 kg m^2, is left out), so the torque balance bounds the speed the loop can
take: ``-w0 (1 + T/T_pk) <= w <= w0 (1 - T/T_pk)``. Unloaded that is the speed
limit; under a heavy load the motor slows, and a load beyond its torque drives
it back (a load beyond the stall torque wins). Off, the motor coasts as before
(the tendons' pull on a motor that is off is left out).
The HT-S-6025's datasheet is not public (SPEC §7): its torque is an **estimate
from its size**. Read as brushless motors are named, 6025 is a stator 60 mm
across and 25 mm tall; a small, naturally cooled permanent-magnet machine
carries an air-gap shear stress of about 7 kPa continuously (Hendershot &
Miller's torque per rotor volume, 7-14 kN m/m^3 for such motors), so
``T = sigma pi D^2 L / 2 = 1.0 N m`` continuous, and about 3 N m for the
seconds a swing lasts at three times the continuous current (the usual peak
rating). Its torque constant at 400 rpm no-load from 24 V is 0.57 N m/A, so
3 N m is 5.2 A: within the 7.65 A the status reply can carry.
Current: idle + a part proportional to acceleration and to speed + the load's
torque over the torque constant, at most the stall torque's (a heavier load
back-drives the motor at its current limit); temperature: first order towards ambient +
heating x current^2; over-temperature trips fault 3.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class MotorPlantConfig:
    motor_id: int = field(default=1, metadata={"min": 0, "max": 15, "doc": "CAN id the emulated motor answers to"})
    gear_ratio: float = field(default=1.0, metadata={"min": 0.01, "max": 1000.0, "doc": "true motor turns per output turn"})
    counts_per_rev: int = field(default=16384, metadata={"min": 1, "max": 1 << 24, "unit": "counts", "doc": "encoder quantisation"})
    max_speed_rpm: float = field(default=400.0, metadata={"min": 1.0, "max": 3276.0, "unit": "rpm", "doc": "motor shaft speed limit"})
    max_accel_dps2: float = field(default=30000.0, metadata={"min": 10.0, "max": 1e7, "unit": "deg/s^2", "doc": "motor shaft acceleration limit"})
    freewheel_decel_dps2: float = field(default=3000.0, metadata={"min": 0.0, "max": 1e7, "unit": "deg/s^2", "doc": "friction deceleration when off"})
    power_full_scale: int = field(default=1000, metadata={"min": 1, "max": 32767, "doc": "open-loop power that gives max_speed_rpm"})
    latency_us: float = field(default=300.0, metadata={"min": 0.0, "max": 100000.0, "unit": "us", "doc": "reply latency after a request arrives"})
    supply_v: float = field(default=24.0, metadata={"min": 0.0, "max": 51.0, "unit": "V", "doc": "supply voltage reported"})
    idle_current_a: float = field(default=0.15, metadata={"min": 0.0, "max": 7.0, "unit": "A"})
    peak_current_a: float = field(default=3.0, metadata={"min": 0.0, "max": 7.0, "unit": "A", "doc": "extra current at the acceleration limit"})
    ambient_c: float = field(default=25.0, metadata={"min": -20.0, "max": 60.0, "unit": "degC"})
    heating_c_per_a2: float = field(default=4.0, metadata={"min": 0.0, "max": 100.0, "unit": "degC/A^2", "doc": "steady temperature rise per A^2"})
    thermal_tau_s: float = field(default=120.0, metadata={"min": 0.1, "max": 1e5, "unit": "s"})
    over_temp_c: float = field(default=80.0, metadata={"min": 30.0, "max": 100.0, "unit": "degC", "doc": "temperature that trips fault 3"})
    initial_angle_deg: float = field(default=0.0, metadata={"min": -3600.0, "max": 3600.0, "unit": "deg", "doc": "output angle at power-up"})
    substep_us: float = field(default=100.0, metadata={"min": 10.0, "max": 1000.0, "unit": "us", "doc": "integration step"})
    peak_torque_nm: float = field(default=3.0, metadata={"min": 0.01, "max": 1000.0, "unit": "N*m",
        "doc": "motor shaft torque at stall, the current limit (estimate from the size, 60 x 25 mm: 1.0 N m continuous, 3x for a swing; the"
               " datasheet is not public)"})
    no_load_speed_rpm: float = field(default=400.0, metadata={"min": 1.0, "max": 10000.0, "unit": "rpm",
        "doc": "motor shaft speed at which the available torque falls to 0 (the supply against the back-EMF; at max_speed_rpm by default)"})


def _same(a: float, b: float) -> bool:
    """The same float, the sign of a zero included (a substep from -0.0 may differ from one from 0.0)."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


class MotorPlant:
    """State and dynamics; ``mode`` is one of off, power, speed, position."""

    def __init__(self, p: MotorPlantConfig) -> None:
        self.p = p
        self.pos_deg = p.initial_angle_deg * p.gear_ratio  # motor shaft
        self.vel_dps = 0.0
        self.accel_dps2 = 0.0
        self.origin_deg = 0.0
        self.mode = "off"
        self.target_deg = self.pos_deg
        self.speed_cmd_dps = 0.0
        self.loop_speed_dps = p.max_speed_rpm * 6.0
        self.temperature_c = p.ambient_c
        self.fault_code = 0
        self.substep_s = p.substep_us * 1e-6
        self._carry_s = 0.0
        self.load: Callable[[float], tuple[float, float]] | None = None  # output deg -> (N m, N m/deg) to hold
        self.load_torque_nm = 0.0  # at the output, the last substep
        self._w0 = p.no_load_speed_rpm * 6.0  # deg/s at the shaft
        self._w_per_nm = self._w0 / p.peak_torque_nm  # how much the bound falls per N m of shaft torque
        self._t0 = self._tk = self._p0 = 0.0
        self._loaded = False
        self._kt_nm_per_a = 60.0 * p.supply_v / (2.0 * math.pi * p.no_load_speed_rpm) if p.supply_v > 0 else math.inf

    # ---- what the encoder and sensors say -----------------------------------
    @property
    def counts(self) -> int:
        return math.floor((self.pos_deg - self.origin_deg) * self.p.counts_per_rev / 360.0)

    @property
    def raw_single_turn(self) -> int:
        return math.floor(self.pos_deg * self.p.counts_per_rev / 360.0) % self.p.counts_per_rev

    @property
    def output_deg(self) -> float:
        """The true output angle (gamma2), unquantised, from the power-up zero."""
        return self.pos_deg / self.p.gear_ratio

    @property
    def current_a(self) -> float:
        p = self.p
        if self.mode == "off":
            return p.idle_current_a
        return (p.idle_current_a + p.peak_current_a * abs(self.accel_dps2) / p.max_accel_dps2
                + 0.5 * abs(self.vel_dps) / (p.max_speed_rpm * 6.0)
                # the load's share: the shaft torque the motor gives against it, at most its current limit (a
                # heavier load back-drives the motor, it does not draw more current)
                + min(abs(self.load_torque_nm) / p.gear_ratio, p.peak_torque_nm) / self._kt_nm_per_a)

    # ---- commands ----------------------------------------------------------------
    def command(self, mode: str, value: float = 0.0) -> bool:
        """Start ``mode``; False (refused) while a fault is latched, except for off."""
        if self.fault_code and mode != "off":
            return False
        self.mode = mode
        vmax = self.p.max_speed_rpm * 6.0
        if mode == "position":
            self.target_deg = value
        elif mode == "speed":
            self.speed_cmd_dps = max(-vmax, min(vmax, value))
        elif mode == "power":
            self.speed_cmd_dps = max(-vmax, min(vmax, value / self.p.power_full_scale * vmax))
        return True

    def counts_to_deg(self, counts: int) -> float:
        return self.origin_deg + counts * 360.0 / self.p.counts_per_rev

    def trip(self, code: int) -> None:
        self.fault_code = code
        self.mode = "off"

    # ---- time ----------------------------------------------------------------------
    def advance(self, dt_s: float) -> None:
        self._carry_s += dt_s
        n = int(self._carry_s / self.substep_s + 1e-9)
        self._carry_s -= n * self.substep_s
        if n:
            self.take_load()
            dt = self.substep_s
            if self.vel_dps == 0.0 and n > 1:  # perhaps at rest: nothing moves if one substep moves nothing
                pos, vel = self.pos_deg, self.vel_dps
                self._substeps(1, dt)
                if not (_same(self.pos_deg, pos) and _same(self.vel_dps, vel)):
                    self._substeps(n - 1, dt)
                # else: a fixed point of the substep (its inputs are held over the advance), the other n - 1
                # substeps would leave it, its acceleration and its load as they are, bit for bit
            else:
                self._substeps(n, dt)
            self._heat(n * dt)

    def take_load(self) -> None:
        """The tendons' torque at the output now, and its slope, as shaft torque per shaft degree (held linear)."""
        g = self.p.gear_ratio
        if self.load is None or self.mode == "off":
            self._t0 = self._tk = 0.0
            self._loaded = False
            return
        torque, per_deg = self.load(self.output_deg)
        self._t0, self._tk, self._p0 = torque / g, per_deg / (g * g), self.pos_deg
        self._loaded = torque != 0.0 or per_deg != 0.0

    def _substeps(self, n: int, dt: float) -> None:
        """``n`` calls of :meth:`substep` in one loop on local variables.

        The same arithmetic bit for bit: ``min``/``max`` are written out as the
        comparisons they make, in their order (``min`` keeps the first of equal or
        unordered values, as here).
        """
        p = self.p
        a = p.max_accel_dps2
        mode = self.mode
        pos, vel, acc = self.pos_deg, self.vel_dps, self.accel_dps2
        dv = 0.0
        loaded = self._loaded
        t0, tk, p0, w0, wpn = self._t0, self._tk, self._p0, self._w0, self._w_per_nm
        if mode == "position":
            target = self.target_deg
            cap = min(self.loop_speed_dps, p.max_speed_rpm * 6.0)
            two_a = 2.0 * a
            lo, hi = -a * dt, a * dt
            sqrt, copysign = math.sqrt, math.copysign
            for _ in range(n):
                e = target - pos
                ae = abs(e)
                v = cap
                r = sqrt(two_a * ae)
                if r < v:
                    v = r
                r = ae / dt
                if r < v:
                    v = r
                d = copysign(v, e) - vel
                m = d if d < hi else hi
                dv = m if m > lo else lo
                if loaded:  # the torque bound (_torque_bound, written out: this runs 10 times a tick)
                    t = t0 + tk * (pos - p0)
                    nv = vel + dv
                    r = w0 - t * wpn
                    if nv > r:
                        dv = r - vel
                    else:
                        r = -w0 - t * wpn
                        if nv < r:
                            dv = r - vel
                vel += dv
                pos += vel * dt
        else:
            if mode in ("speed", "power"):
                v_des = self.speed_cmd_dps
            else:
                v_des, a = 0.0, p.freewheel_decel_dps2
            lo, hi = -a * dt, a * dt
            for _ in range(n):
                d = v_des - vel
                m = d if d < hi else hi
                dv = m if m > lo else lo
                if loaded:  # the torque bound (_torque_bound, written out: this runs 10 times a tick)
                    t = t0 + tk * (pos - p0)
                    nv = vel + dv
                    r = w0 - t * wpn
                    if nv > r:
                        dv = r - vel
                    else:
                        r = -w0 - t * wpn
                        if nv < r:
                            dv = r - vel
                vel += dv
                pos += vel * dt
        if n > 0:
            acc = dv / dt  # only the last substep's acceleration is kept: divided once, after the loop
        self.pos_deg, self.vel_dps, self.accel_dps2 = pos, vel, acc
        self.load_torque_nm = (self._t0 + self._tk * (pos - self._p0)) * p.gear_ratio if loaded else 0.0

    def _torque_bound(self, pos: float, vel: float, dv: float) -> float:
        """``dv`` cut so that ``vel + dv`` stays within what the motor's torque allows against the load at
        ``pos`` (shaft deg, deg/s): ``-w0 (1 + T/T_pk) <= w <= w0 (1 - T/T_pk)``."""
        t = self._t0 + self._tk * (pos - self._p0)
        nv = vel + dv
        r = self._w0 - t * self._w_per_nm
        if nv > r:
            return r - vel
        r = -self._w0 - t * self._w_per_nm
        return r - vel if nv < r else dv

    def substep(self, dt: float) -> None:
        """One substep, the equations as written: the position loop's speed is the least of the loop speed, the
        speed limit, the speed it can still brake from and the speed that reaches the target in the step."""
        p = self.p
        a = p.max_accel_dps2
        if self.mode == "position":
            e = self.target_deg - self.pos_deg
            v_des = math.copysign(min(self.loop_speed_dps, p.max_speed_rpm * 6.0, math.sqrt(2.0 * a * abs(e)), abs(e) / dt), e)
        elif self.mode in ("speed", "power"):
            v_des = self.speed_cmd_dps
        else:
            v_des, a = 0.0, p.freewheel_decel_dps2
        dv = max(-a * dt, min(a * dt, v_des - self.vel_dps))
        if self._loaded and self.mode != "off":
            dv = self._torque_bound(self.pos_deg, self.vel_dps, dv)
        self.accel_dps2 = dv / dt
        self.vel_dps += dv
        self.pos_deg += self.vel_dps * dt

    def _heat(self, dt: float) -> None:
        p = self.p
        goal = p.ambient_c + p.heating_c_per_a2 * self.current_a ** 2
        self.temperature_c += (goal - self.temperature_c) * min(1.0, dt / p.thermal_tau_s)
        if self.temperature_c >= p.over_temp_c and self.fault_code == 0:
            self.trip(3)

    def clear_fault(self) -> None:
        """Clear a latched fault unless its cause is still there (over-temperature until 5 degC below)."""
        if self.fault_code == 3 and self.temperature_c > self.p.over_temp_c - 5.0:
            return
        self.fault_code = 0
