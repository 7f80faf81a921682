"""The human form of a run summary."""
from __future__ import annotations

from typing import Any


def format_summary(s: dict[str, Any]) -> str:
    lines = []
    speed = s["sim_time_s"] / s["wall_time_s"] if s.get("wall_time_s") else float("inf")
    mode = "real time" if s.get("realtime") else "lockstep"
    lines.append(f"caudal run: profile {s['profile']} on {s.get('hal', '?')} HAL, {mode}")
    lines.append(f"  {s['ticks']} ticks at {s['base_tick_hz']:g} Hz: {s['sim_time_s']:.3f} s simulated in "
                 f"{s['wall_time_s']:.3f} s wall (x{speed:.1f})")
    if s.get("realtime"):
        lines.append(f"  tick lateness p50 {s['tick_late_us_p50']:.0f} us, p99 {s['tick_late_us_p99']:.0f} us, "
                     f"skipped ticks {s['skipped_ticks']}")
    if s.get("realtime_setup"):
        lines.append(f"  {s['realtime_setup']}")
    lines.append("")
    lines.append(f"  {'task':<14}{'period':>9}{'prio':>6}{'runs':>9}{'p50 us':>9}{'p99 us':>9}{'max us':>9}"
                 f"{'budget':>8}{'overruns':>10}{'errors':>8}")
    for name, t in s["tasks"].items():
        lines.append(f"  {name:<14}{t['period_ms']:>7g}ms{t['priority']:>6}{t['runs']:>9}{t['run_us_p50']:>9.1f}"
                     f"{t['run_us_p99']:>9.1f}{t['run_us_max']:>9.1f}{t['budget_us']:>8g}{t['overruns']:>10}{t['errors']:>8}")
    if s.get("realtime") and s.get("tick_thread"):
        lines.extend(tick_thread_lines(s["tick_thread"], sum(t["overruns"] for t in s["tasks"].values()),
                                       s.get("realtime_sched_fifo")))
    if s.get("counters"):
        lines.append("")
        for name, c in s["counters"].items():
            items = ", ".join(f"{k} {v}" for k, v in c.items())
            lines.append(f"  {name}: {items}")
    if s.get("actuators"):
        lines.append("")
        for name, a in s["actuators"].items():
            items = ", ".join(f"{k} {v}" for k, v in a.items())
            lines.append(f"  actuator {name}: {items}")
    lines.append("")
    if s["faults"]:
        lines.append(f"  faults ({len(s['faults'])}):")
        for f in s["faults"]:
            cleared = f" (cleared at {f['cleared_at_s']:.3f} s)" if f.get("cleared_at_s") is not None else ""
            lines.append(f"    {f['detected_at_s']:8.3f} s  {f['name']}: {f['detail']} -> {f['action']}{cleared}")
    else:
        lines.append("  faults: none")
    for f in s.get("sim_failures", []):
        lines.append(f"  simulated {f['device']} failed at {f['at_s']:.3f} s ({f['error']}); it was no longer stepped")
    for f in s.get("fault_injection", {}).get("injected", []):
        if f.get("error"):
            lines.append(f"  injected fault {f['spec']} failed ({f['error']}); it was taken off")
    if s.get("stop"):
        st = s["stop"]
        lines.append(f"  safe stop: {st['reason']}; {st['took_s'] * 1e3:.0f} ms; all actuators safe: {st['all_safe']}")
    return "\n".join(lines)



def tick_thread_lines(u: dict[str, int], overruns: int, sched_fifo: bool | None) -> list[str]:
    """What the host did to the ticking thread, and what that says about the run's overruns."""
    n, major, minor = u["involuntary_switches"], u["page_faults_major"], u["page_faults_minor"]
    out = [f"  tick thread: taken off its CPU {n} times (involuntary context switches); "
           f"page faults {major} from disk, {minor} on first touch"]
    if overruns and n:
        who = ("the kernel or a higher-priority real-time thread (with SCHED_FIFO only those can)" if sched_fifo
               else "other threads (no SCHED_FIFO: see the real-time line above for how to get it)")
        out.append(f"    {who} ran in its place: some of the {overruns} overruns may be theirs; keep other real-time "
                   "work off its CPU")
    if major:
        out.append("    it waited for pages read from disk: allow locked memory (RLIMIT_MEMLOCK; caudal doctor)")
    if overruns and not n and not major:
        out.append(f"    none of the {overruns} overruns came from another thread or from paging: they are the tasks' "
                   "own time, interrupts, or (on a virtual machine) its host taking the CPU")
    return out
