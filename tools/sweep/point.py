"""One point of the thrust study, measured through the firmware's own chain.

:func:`measure` drives a started session (simulated or real): with the swing at
rest it zeroes the F/T sensor (the rig task's bias), then sends the CPG the
point's swing, as the radio link would (``set_command``), lets it settle for
``settle_cycles`` and samples every tick for ``measure_cycles``: ``rig.thrust``,
``rig.pitch_moment`` and the two IMUs' ``tail.pose``. The CPG, the IK, the motor
and servo tasks, the plant, the F/T box and the rig task all run as in any run;
nothing here writes a port or reads the plant. A point whose F/T stream went
stale or invalid while measuring is failed (with why), never averaged.

:func:`run_point` is what a worker runs for a simulated point: a fresh lockstep
session from the configuration table, the point's own plant seed, ``measure``,
and the result as plain JSON values (bit for bit the same wherever it runs).
"""
from __future__ import annotations

import copy
import math
import zlib
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

from firmware_py.profiles.dolphin import DolphinParts
from firmware_py.config import parse_config
from firmware_py.models.cpg import CpgCommand
from tools.sweep.metrics import PointSamples, summarize


#: the tail is still when its bend moves less than this (peak to peak, deg) over a whole rest: well above a JY901's
#: noise (~0.1 deg), well under the few degrees a ringing spine or joint shows
STILL_DEG = 0.5
#: how long past the rest it may take the tail to come still before the point fails (s)
STILL_TIMEOUT_S = 10.0


#: a point measured while the firmware skipped more than this share of its ticks, or more than this share of a
#: cycle at once (real time on a busy host), is failed, not averaged: the control stalled (the drive held, the tail
#: off its swing) and the samples of the stall are missing. A stall biases the mean where many short skips do not:
#: across processes in a one-CPU guest, 15 % of the ticks skipped in short runs left the mean thrust within 1 % of
#: lockstep's, runs with long stalls were off by up to twice the thrust
MAX_SKIPPED_FRACTION = 0.25
MAX_STALL_CYCLES = 0.05


class PointError(Exception):
    """The point could not be measured; the message says why and what to check."""


@dataclass(frozen=True, slots=True)
class Point:
    freq_hz: float
    amp_deg: float
    dir_deg: float
    joint: str
    fluke: str

    @property
    def key(self) -> str:
        return f"f{self.freq_hz:g}_a{self.amp_deg:g}_d{self.dir_deg:g}_{self.joint}_{self.fluke}"

    def label(self) -> str:
        return f"{self.freq_hz:g} Hz {self.amp_deg:g} deg ({self.joint} joint, {self.fluke} fluke)"


@dataclass(frozen=True, slots=True)
class Plan:
    settle_cycles: float = 2.0
    measure_cycles: float = 3.0
    rest_s: float = 0.5          # still, before the zero (and, on the real rig, between points)
    until_still: bool = False    # the rest lasts until the tail is still (the real rig), not only rest_s
    base_seed: int = 1
    trace: tuple[str, ...] = field(default=())  # point keys whose time series are kept


def point_seed(point: Point, base_seed: int) -> int:
    """The point's own plant seed: from its key, so it does not depend on which worker runs it, or when."""
    return (zlib.crc32(point.key.encode()) ^ (base_seed * 0x9E3779B1)) & 0x7FFFFFFF


def point_table(base: dict[str, Any], point: Point, plan: Plan) -> dict[str, Any]:
    """The configuration of a simulated point: the rig on, the point's condition and seed, the swing at rest."""
    t = copy.deepcopy(base)
    t.setdefault("rig", {})["enabled"] = True
    plant = t.setdefault("plant", {})
    plant["seed"] = point_seed(point, plan.base_seed)
    fl = plant.setdefault("fluke", {})
    fl["joint"], fl["material"] = point.joint, point.fluke
    cpg = t.setdefault("cpg", {})
    cpg.update(freq_hz=point.freq_hz, amp_deg=0.0, dir_deg=point.dir_deg)
    return t


def _run_until(fw: Any, done: Any, limit_s: float, what: str) -> None:
    sch = fw.scheduler
    end = sch.tick + max(1, round(limit_s * sch.base_tick_hz))
    while not done():
        if fw.should_stop():
            req = fw.supervisor.stop_request
            raise PointError(f"the firmware stopped while {what}: {req.reason if req else fw.stop_signal}")
        if sch.tick >= end:
            raise PointError(f"timed out after {limit_s:g} s while {what}")
        sch.step()


def _rest_until_still(fw: Any, ramp_s: float, rest_s: float) -> None:
    """Bring the tail to rest: the CPG's ramp down (at most ``ramp_s``), then until the peduncle's bend and the
    fluke's angle (the two IMUs' ``tail.pose``) have each moved less than :data:`STILL_DEG` over the last ``rest_s``
    (the spine, the passive joint and the water ring on after the drive stops: a zero taken then would offset the
    whole point)."""
    sch = fw.scheduler

    def ramped() -> bool:
        out = fw.topics.value("cpg.output")
        return out is None or not out.in_transition

    _run_until(fw, ramped, ramp_s + 1.0, "ramping the swing down")
    window = max(1, round(rest_s * sch.base_tick_hz))
    bends: deque[float] = deque(maxlen=window)
    flukes: deque[float] = deque(maxlen=window)
    moved = [math.inf]

    def still() -> bool:
        pose = fw.topics.value("tail.pose")
        if pose is None or not pose.valid or pose.theta_signed_deg is None or pose.beta_deg is None:
            bends.clear()
            flukes.clear()
        else:
            bends.append(pose.theta_signed_deg)
            flukes.append(pose.beta_deg)
        if len(bends) < window:
            return False
        moved[0] = max(max(bends) - min(bends), max(flukes) - min(flukes))
        return moved[0] < STILL_DEG

    try:
        _run_until(fw, still, rest_s + STILL_TIMEOUT_S, "waiting for the tail to come to rest")
    except PointError as exc:
        if "timed out" not in str(exc):
            raise
        raise PointError(f"the tail did not come to rest within {rest_s + STILL_TIMEOUT_S:g} s of the swing's end "
                         f"(the peduncle's bend or the fluke moved {moved[0]:.1f} deg over the last {rest_s:g} s, allowed "
                         f"{STILL_DEG:g}; none valid: check the IMUs): the sensor is not zeroed on a moving tail; "
                         "check the drive and the IMUs, or give a longer --rest-s") from None


def measure(session: Any, point: Point, plan: Plan, trace: bool = False) -> dict[str, Any]:
    fw = session.firmware
    parts = fw.parts
    if not isinstance(parts, DolphinParts) or parts.rig is None:
        raise PointError("the firmware has no rig task or no CPG: the sweep needs the dolphin with [rig] enabled")
    rig, cpg = parts.rig, parts.cpg
    sch = fw.scheduler
    topics = fw.topics
    # at rest: the sensor's zero with the tail still
    cur = cpg.command
    cpg.set_command(CpgCommand(freq_hz=point.freq_hz, amp_deg=0.0, dir_deg=point.dir_deg, lag_deg=0.0,
                               bias1_deg=cur.bias1_deg, bias2_deg=cur.bias2_deg))
    if plan.until_still:  # the real rig: after the previous point's swing, or whatever moved it, until it is still
        _rest_until_still(fw, fw.config.cpg.transition_cycles / min(cur.freq_hz, point.freq_hz), plan.rest_s)
    else:  # a simulated point: a fresh plant at rest, the rest as it is
        rest_end = sch.tick + round(plan.rest_s * sch.base_tick_hz)
        _run_until(fw, lambda: sch.tick >= rest_end, plan.rest_s + 1.0, "resting")
    rig.bias()

    def zeroed() -> bool:
        pose = topics.value("tail.pose")
        return rig.biased and pose is not None and pose.valid

    _run_until(fw, zeroed, 5.0, "zeroing the F/T sensor (check rig.thrust and the two IMUs: 'caudal run' shows "
               "ft-stale or imu faults)")
    at_zero = topics.value("tail.pose")
    cpg.set_command(CpgCommand(freq_hz=point.freq_hz, amp_deg=point.amp_deg, dir_deg=point.dir_deg, lag_deg=0.0,
                               bias1_deg=cur.bias1_deg, bias2_deg=cur.bias2_deg))
    settle_s = (plan.settle_cycles + fw.config.cpg.transition_cycles) / point.freq_hz
    settle_end = sch.tick + round(settle_s * sch.base_tick_hz)
    _run_until(fw, lambda: sch.tick >= settle_end, settle_s + 1.0, "settling")
    samples = PointSamples(plane_deg=point.dir_deg)
    faults0 = len(fw.supervisor.faults)
    # the measured cycles in the firmware's ticks, not in steps: on the real rig a busy host makes the scheduler skip
    # ticks, and a count of steps would then average over more than the whole cycles asked (a biased mean)
    ticks = round(plan.measure_cycles / point.freq_hz * sch.base_tick_hz)
    end = sch.tick + ticks
    skipped0 = sch.skipped_ticks
    stall = 0  # the most ticks skipped at once
    while sch.tick < end:
        if fw.should_stop():
            req = fw.supervisor.stop_request
            raise PointError(f"the firmware stopped while measuring: {req.reason if req else fw.stop_signal}")
        before = sch.tick
        sch.step()
        stall = max(stall, sch.tick - before - 1)
        samples.add(sch.sim_time_s, topics.value("rig.thrust"), topics.value("rig.pitch_moment"),
                    topics.value("tail.pose"))
    new_faults = [f.name for f in fw.supervisor.faults[faults0:]]
    active = [n for n in fw.supervisor.active_names() if n.startswith("ft-")]
    result = summarize(samples, point.freq_hz, keep_trace=trace)
    why = []
    if samples.invalid:
        why.append(f"{samples.invalid} of {samples.count} F/T samples were invalid")
    skipped = sch.skipped_ticks - skipped0
    stall_ms = stall * 1e3 / sch.base_tick_hz
    if skipped > MAX_SKIPPED_FRACTION * ticks or stall_ms > MAX_STALL_CYCLES * 1e3 / point.freq_hz:
        why.append(f"the firmware skipped {skipped} of its {ticks} ticks while measuring, {stall_ms:.0f} ms at once "
                   "(the host was too busy for its real time: the swing and the samples are not those asked; run "
                   "the sweep again to measure the point again, on a quieter machine)")
    ft_faults = sorted({f for f in new_faults + active if f.startswith("ft-")})
    if ft_faults:
        why.append("F/T faults while measuring: " + ", ".join(ft_faults))
    if why:
        result = {"status": "failed", "reason": "; ".join(why) + " (the point is not averaged: run it again)",
                  "faults": ft_faults, **({"trace": result["trace"]} if trace else {})}
    else:
        result["status"] = "ok"
    # back to rest (on the real rig the next point starts from here)
    cpg.set_command(CpgCommand(freq_hz=point.freq_hz, amp_deg=0.0, dir_deg=point.dir_deg, lag_deg=0.0,
                               bias1_deg=cur.bias1_deg, bias2_deg=cur.bias2_deg))
    result["sim_time_s"] = round(sch.sim_time_s, 6)
    result["ticks_skipped"] = skipped  # real time only: ticks the measuring had no sample of
    result["longest_stall_ms"] = round(stall_ms, 3)
    # the peduncle's bend when the sensor was zeroed: ~0 when the tail was at rest (the zero is then the rig's)
    result["zero_theta_deg"] = None if at_zero.theta_signed_deg is None else round(at_zero.theta_signed_deg, 3)
    return result


def run_point(base_table: dict[str, Any], point: Point, plan: Plan, faults: tuple[str, ...] = ()) -> dict[str, Any]:
    """A simulated point in a fresh lockstep session (what a worker runs); plain JSON values out."""
    import logging

    from tools.runner import open_session

    quiet = [logging.getLogger(name) for name in ("firmware_py", "drivers", "sim_hal", "tools.runner")]
    levels = [lg.level for lg in quiet]
    for lg in quiet:
        lg.setLevel(logging.ERROR)  # overruns on a busy worker are not news here
    try:
        cfg = parse_config(point_table(base_table, point, plan), "sweep point")
        session = open_session(cfg, hal="sim")
        try:
            for spec in faults:
                session.world.faults.add(spec)
            try:
                result = measure(session, point, plan, trace=point.key in plan.trace)
            except PointError as exc:
                result = {"status": "failed", "reason": str(exc)}
            session.firmware.safe_stop("sweep point done")
        finally:
            session.close()
    finally:  # a point run in the caller's process (the local pool's inline mode, tests) leaves its logging as it was
        for lg, level in zip(quiet, levels, strict=True):
            lg.setLevel(level)
    return {**asdict(point), "key": point.key, "seed": point_seed(point, plan.base_seed), **result}
