"""The bench result as rows: printed as text on a terminal, or as the Markdown page docs/benchmarks.md."""
from __future__ import annotations

from typing import Any

Row = list[str]


def _n(x: Any, digits: int = 1) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x:,}"
    if isinstance(x, float):
        return f"{x:,.0f}" if abs(x) >= 10_000 else f"{x:,.{digits}f}"
    return str(x)


def machine_line(r: dict[str, Any]) -> str:
    m = r["machine"]
    commit = m.get("commit_short") or "unknown commit"
    dirty = " + uncommitted changes" if m.get("dirty") else ""
    return (f"{m['cpu_model']}, {m['cores']} cores, Linux {m['kernel']}, {m['python_implementation']} {m['python']}; "
            f"commit {commit}{dirty}; host {m.get('host_ns_per_iteration')} ns/iteration (SPEC §8; figures "
            f"marked normalised are scaled to the 70 ns reference); load average {m.get('load_average_1min_start')} -> "
            f"{m.get('load_average_1min_end')}; build: {_build_text(r)}; {'--quick, ' if r['quick'] else ''}{r['elapsed_s']} s")


def _top(parts: dict[str, float], n: int) -> str:
    return ", ".join(f"{k} {v:.1f}" for k, v in sorted(parts.items(), key=lambda kv: -kv[1])[:n])


def why(r: dict[str, Any], name: str) -> str:
    """What the figures say about a missed goal (where the time goes, the load)."""
    b = ((r["details"].get("tickcpu") or {}).get("breakdown") or {}).get("dolphin")
    load = r["machine"].get("load_average_1min_start")
    if name == "tick_cpu" and b:
        return f"largest tasks (us per tick): {_top(b['tasks_us_per_tick'], 3)}"
    if name.startswith("lockstep"):
        goal = 20 if name == "lockstep" else 50
        profile = "mfc-fish" if name == "lockstep_mfc" else "dolphin"
        bp = ((r["details"].get("tickcpu") or {}).get("breakdown") or {}).get(profile)
        if not bp:
            return f"load average {load}"
        host = r["machine"].get("host_ns_per_iteration") or 70.0
        # the tick untimed (the breakdown's timing adds to every part); older results have only the timed one
        tick = bp.get("plain_us_per_tick", bp["total_us_per_tick"])
        return (f"{goal}x needs <= {1000 / goal:.0f} us (normalised) per 1 ms tick, firmware and simulator together; "
                f"a tick takes {tick:.0f} us of CPU here, {tick * 70 / host:.0f} us normalised (largest, timed: "
                f"{_top(_labelled(bp), 4)}; load average {load})")
    if name == "parser":
        p = r["details"].get("parser") or {}
        cpu = max((x.get("cpu_frames_per_s") or 0 for x in p.get("runs", {}).values()), default=0)
        return f"by CPU time {cpu:,} frames/s (load average {load})"
    if name == "loop_lateness":
        return f"ratio p50 {r.get('lateness_ratio_p50')} (load average {load})"
    return ""


def goal_rows(r: dict[str, Any]) -> list[Row]:
    rows = []
    for g in r["goals"]:
        state = {True: "met", False: "MISSED", None: "not measured"}[g["met"]]
        note = g["note"]
        if g["met"] is False and (extra := why(r, g["name"])):
            note += f" — {extra}"
        rows.append([g["what"], state, note])
    return rows


def rt_rows(r: dict[str, Any]) -> list[Row]:
    d = r["details"].get("rtloop")
    if d is None:
        return []
    rows = []
    names = {"trivial": "our loop, trivial task", "trivial_nospin": "our loop, trivial task, no spin",
             "dolphin": "our loop, full dolphin set + sim"}
    for rate, x in d["rates"].items():
        c = x.get("cyclictest")
        if c is not None:
            rows.append([f"{rate} Hz", "cyclictest (C)", _n(c["p50"]), _n(c["p99"]), _n(c["p99_9"]), _n(c["max"]),
                         _n(c["missed"]), "1", "1", "—"])
        else:
            rows.append([f"{rate} Hz", "cyclictest (C)", "—", "—", "—", "—", "—", "—", "—",
                         x.get("cyclictest_reason", "")])
        for v, f in x["loops"].items():
            ratio = (x.get("ratios") or {}).get(v, {})
            rows.append([f"{rate} Hz", f"{names.get(v, v)} (spin {f['spin_us']} us)", _n(f["p50"]), _n(f["p99"]),
                         _n(f["p99_9"]), _n(f["max"]), _n(f["skipped"]), _n(ratio.get("p50"), 2),
                         _n(ratio.get("p99"), 2),
                         _n(None if f["cpu_fraction"] is None else f["cpu_fraction"] * 100, 0) + " %"])
    return rows


def tick_rows(r: dict[str, Any]) -> list[Row]:
    d = r["details"].get("tickcpu")
    if d is None:
        return []
    rows = []
    for profile in ("dolphin", "mfc-fish"):
        t = d[profile]
        for label, key in (("firmware tasks only", "firmware_us"), ("simulator's devices", "sim_us"),
                           ("whole tick, firmware + simulator", "total_with_sim_us")):
            s = t[key]
            pt = s["per_tick"]
            rows.append([profile, label, _n(s["hyperperiod_mean"]["p50"]), _n(s["heaviest_tick_p50"]), _n(pt["p50"]),
                         _n(pt["p99"]), _n(pt["p99_9"]), _n(pt["max"])])
    return rows


def task_rows(r: dict[str, Any]) -> list[Row]:
    d = r["details"].get("tickcpu")
    if d is None:
        return []
    return [[profile, name, _n(t["period_ms"], 0), _n(t["run_us_p50"]), _n(t["run_us_p99"]), _n(t["budget_us"], 0),
             _n(t["overruns"])] for profile in ("dolphin", "mfc-fish") for name, t in d[profile]["tasks"].items()]


def _labelled(b: dict[str, Any]) -> dict[str, float]:
    """A breakdown's parts by label, each its own time: devices, plants, buses, tasks, the rest."""
    items = {f"device {n}": v for n, v in b["devices_us_per_tick"].items()}
    items.update({f"plant {n}": v for n, v in b.get("plants_us_per_tick", {}).items()})
    items.update({f"bus {n}": v for n, v in b.get("bus_us_per_tick", {}).items()})
    items.update({f"task {n}": v for n, v in b["tasks_us_per_tick"].items()})
    if "scheduler_us_per_tick" in b:  # the rest split: the scheduler's bookkeeping, and the hooks with what is left
        items["scheduler's bookkeeping (no-op rows)"] = b["scheduler_us_per_tick"]
        items["tick hooks, the rest and the timing's residual"] = b["hooks_and_rest_us_per_tick"]
    else:
        items["scheduler, hooks and the rest"] = b["rest_us_per_tick"]
    return items


def where_rows(r: dict[str, Any]) -> list[Row]:
    """Each device and task of a lockstep tick, largest first, with its share of the tick."""
    d = (r["details"].get("tickcpu") or {}).get("breakdown")
    if not d:
        return []
    rows = []
    for profile, b in d.items():
        total = b["total_us_per_tick"]
        for name, v in sorted(_labelled(b).items(), key=lambda kv: -kv[1]):
            rows.append([profile, name, _n(v, 1), f"{100 * v / total:.0f} %" if total else "—"])
        rows.append([profile, "whole tick", _n(total, 1), "100 %"])
        if "plain_us_per_tick" in b:  # the same tick untimed: the timing's own residual is the difference
            plain = b["plain_us_per_tick"]
            rows.append([profile, "whole tick untimed (a plain run, same session)", _n(plain, 1),
                         f"{100 * plain / total:.0f} %" if total else "—"])
    return rows


def _build_text(r: dict[str, Any]) -> str:
    b = ((r["details"].get("lockstep") or {}).get("build")) or {}
    if not b:
        return "—"
    if b["build"] == "pure":
        return "pure Python (the default install; the compiled build's figures need scripts/build-compiled.sh)"
    stale = f"; STALE: {b['stale_fix']}" if b.get("stale") else ""
    return f"{b['build']}: {len(b['compiled'])} modules compiled (setup.py COMPILED); pure Python in a child{stale}"


def figure_rows(r: dict[str, Any]) -> list[Row]:
    """What, measured, physical limit or budget."""
    rows = []
    ls = r["details"].get("lockstep")
    if ls is not None:
        build = (ls.get("build") or {}).get("build", "pure")
        builds = [(build, ls)] + ([("pure", ls["pure"])] if ls.get("pure") else [])
        host = r["machine"].get("host_ns_per_iteration")
        for name, figs in builds:
            label = "pure Python" if name == "pure" else f"compiled ({name})"
            for profile in ("dolphin", "mfc-fish"):
                x = figs[profile]
                goal = {("pure", "dolphin"): "goal 20x", ("pure", "mfc-fish"): "goal 50x"}.get(
                    (name, profile), "goal 50x" if profile == "dolphin" else "—")
                norm = f"; normalised {_n(x['speedup'] * host / 70.0)}x" if host else ""
                rows.append([f"lockstep speed, {profile} at {x['base_tick_hz']:g} Hz, {label}",
                             f"{_n(x['speedup'])}x real time (CPU: {_n(x['speedup_cpu'])}x; {_n(x['wall_us_per_tick'])} "
                             f"us/tick{norm})", goal])
        if ls.get("compiled_reason"):
            rows.append(["lockstep speed, compiled build", "not measured", ls["compiled_reason"]])
    p = r["details"].get("parser")
    if p is not None:
        rows.append(["JY901 parser", f"{_n(p['frames_per_s'])} frames/s (all recovered: {_n(r.get('parser_all_frames_recovered'))})",
                     f"line: {_n(p.get('line_frames_per_s_921600'))} frames/s at 921,600 baud"])
        h = p.get("hostile")
        if h:
            rows.append(["JY901 parser, hostile bytes", f"all 0x55: {_n(h['all_0x55_mb_per_s'])} MB/s, random: "
                         f"{_n(h['random_mb_per_s'])} MB/s ({_n(h['slowdown_0x55_vs_random'])}x)", "—"])
    fl = r["details"].get("flood")
    if fl is not None:
        f = fl["flood"]
        rows.append([f"MAVLink link, {_n(fl['datagrams_per_s'])} datagrams/s flood",
                     f"activation p50 {_n(f['run_us_p50'])} us (normalised {_n(fl['flood_run_us_p50_normalised'])} us, "
                     f"quiet {_n(fl['quiet']['run_us_p50'])} us); {_n(f['datagrams_dropped'])} of "
                     f"{_n(f['datagrams_read'])} dropped; link lost: {f['link_lost']}",
                     f"host {_n(fl['host_ns_per_iteration'])} ns/iteration"])
    c = r["details"].get("can")
    if c is not None:
        ph = c["physical"]
        for t in c["throughput"]:
            rows.append([f"CAN driver + emulator, {t['interface']}",
                         f"{_n(t['frames_per_s'])} frames/s, {t['lost_replies'] + t['unanswered']} lost",
                         f"line: {_n(ph['can_8byte_frames_per_s_worst_stuffing'])}-"
                         f"{_n(ph['can_8byte_frames_per_s_no_stuffing'])} frames/s at 1 Mbit/s"])
        for t in c["closed_loop_1khz"]:
            rows.append([f"CAN 1 kHz closed loop, {t['interface']}",
                         f"{t['ticks']:,} ticks, {t['lost_replies']} lost, latency p99 {_n(t['latency_us_p99'], 0)} us",
                         "—"])
    b = r["details"].get("bridge")
    if b is not None:
        for where in ("loopback", "veth"):
            x = b.get(where)
            if x is None:
                rows.append([f"CAN round trip through the bridge, {where}", f"not measured: {b.get('veth_reason')}", "—"])
                continue
            rows.append([f"CAN round trip through the bridge, {where}",
                         f"p50 {_n(x['through_us']['p50'], 0)} us, p99 {_n(x['through_us']['p99'], 0)} us "
                         f"(added p50 {_n(x['added_us_p50'], 0)}, p99 {_n(x['added_us_p99'], 0)} us; normalised "
                         f"{_n(x['added_us_p50_normalised'], 0)} / {_n(x['added_us_p99_normalised'], 0)} us at "
                         f"{_n(b['host_ns_per_iteration'])} ns/iteration)",
                         f"motor task: {b['motor_period_ms']:g} ms period, replies late past "
                         f"{b['reply_timeout_ms']:g} ms, silent past {b['silent_after_ms']:g} ms"])
    t = r["details"].get("telemetry")
    if t is not None:
        rows.append(["telemetry at 9600 baud (dolphin)",
                     f"{_n(t['tx_bytes_per_s_peak_1s'], 0)} B/s fullest second ({t['fraction_peak_1s'] * 100:.1f} %), "
                     f"{_n(t['tx_bytes_per_s_mean'], 0)} B/s mean", f"radio: {_n(t['radio_bytes_per_s'], 0)} B/s; goal 80 %"])
        rows.append(["resident memory, caudal run (dolphin + link)", f"{_n(t['maxrss_mib'])} MiB", "—"])
    m = r["details"].get("memory")
    if m is not None:
        rows.append(["resident memory, caudal run (mfc-fish)", f"{_n(m['mfc-fish']['maxrss_mib'])} MiB", "—"])
    return rows + startup_rows(r)


def startup_rows(r: dict[str, Any]) -> list[Row]:
    s = r["details"].get("startup")
    if s is None:
        return []
    host = f"host {_n(s['host_ns_per_iteration'])} ns/iteration"

    def fig(f: dict[str, Any]) -> str:
        return (f"{_n(f['best_ms_normalised'], 0)} ms normalised ({_n(f['best_ms'], 0)} ms best, "
                f"{_n(f['median_ms'], 0)} ms median of {f['runs']}; {host})")

    rows = [["start-up, caudal run: exec to its first tick", fig(s["run_first_tick"]), "—"],
            ["start-up, jog motor --stop, interface missing: exec to exit", fig(s["jog_stop_no_bus"]), "—"]]
    f = s.get("jog_stop_frame")
    rows.append(["start-up, jog motor --stop: exec to its motor-off frame on SocketCAN",
                 fig(f) if f is not None else f"not measured: {s.get('jog_stop_frame_reason')}", "goal 150 ms"])
    return rows


RT_HEAD = ["rate", "loop", "p50 us", "p99 us", "p99.9 us", "max us", "skipped", "p50 / C", "p99 / C", "CPU"]
RT_NOTE = ("lateness: the tick's first code (cyclictest: its wake-up) minus the deadline. skipped: deadlines our loop "
           "dropped after falling a tick behind (late_policy skip); for cyclictest, wake-ups at least one interval "
           "late. CPU: the loop's share of a core (the spin before each deadline is the MonotonicClock's design).")
TICK_HEAD = ["profile", "what", "per tick (cycle mean, p50) us", "heaviest tick p50 us", "tick p50 us",
             "tick p99 us", "tick p99.9 us", "tick max us"]
TASK_HEAD = ["profile", "task", "period ms", "run p50 us", "run p99 us", "budget us", "overruns"]
FIG_HEAD = ["figure", "measured", "limit"]
WHERE_HEAD = ["profile", "part", "us per tick", "share"]
GOAL_HEAD = ["goal", "state", "by how much"]


def _text_table(head: Row, rows: list[Row]) -> str:
    w = [max(len(x) for x in col) for col in zip(head, *rows)]
    lines = ["  ".join(h.ljust(n) for h, n in zip(head, w))]
    lines += ["  ".join(c.ljust(n) for c, n in zip(row, w)) for row in rows]
    return "\n".join("  " + ln.rstrip() for ln in lines)


def _md_table(head: Row, rows: list[Row]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]
    return "\n".join(out)


TICK_NOTE = ("cycle mean: the CPU time of a whole task-table cycle (10 ms: every row runs a whole number of "
             "times) over its ticks, the median over cycles (the tick-CPU goal); heaviest tick: the p50 of the "
             "tick of the cycle that runs the most rows; tick: every tick on its own (2 ms rows run on every "
             "other tick, so this distribution has two humps).")
Section = tuple[str, Row, list[Row], str]


def _sections(r: dict[str, Any]) -> list[Section]:
    policy = (r["details"].get("rtloop") or {}).get("policy", "")
    return [("goals", GOAL_HEAD, goal_rows(r), ""),
            (f"real-time loop start lateness ({policy}), side by side with cyclictest", RT_HEAD, rt_rows(r), RT_NOTE),
            ("CPU time per tick (lockstep, thread CPU time)", TICK_HEAD, tick_rows(r), TICK_NOTE),
            ("lockstep, parser, CAN, telemetry, memory, start-up", FIG_HEAD, figure_rows(r), ""),
            ("where a lockstep tick's CPU time goes (devices: thread CPU time; tasks: run-time p50 x runs per tick)",
             WHERE_HEAD, where_rows(r), ""),
            ("per task (scheduler's own run-time figures, wall clock)", TASK_HEAD, task_rows(r), "")]


def text(r: dict[str, Any]) -> str:
    out = [f"caudal bench: {machine_line(r)}"]
    for title, head, rows, _ in _sections(r):
        if rows:
            out += ["", f"{title}:", _text_table(head, rows)]
    for part, err in r["errors"].items():
        out.append(f"\n{part}: FAILED: {err}")
    return "\n".join(out)


MD_INTRO = """\
# Benchmarks

The control loop measured against the physical limits (SPEC §8). This page is
written by one command, `caudal bench --write-docs` (the same figures as
`caudal bench --json`); do not edit it by hand. The machine is shared and
noisy, so the real-time figures are given next to C `cyclictest` run in the
same benchmark (interleaved rounds), and the lockstep figures as medians;
per-tick figures are thread CPU time, which does not count the time other
processes take. `cyclictest` comes from `apt-get install rt-tests`; without it
the ratios are null with the reason.

How the firmware's own time is told apart from the simulator's: in lockstep the
simulated robot steps in a before-tick hook; a second hook after it and an
after-tick hook bracket exactly the firmware's tasks (with the scheduler's
bookkeeping). "whole tick" is the CPU time from one tick's end to the next,
simulator included. "Where a lockstep tick's CPU time goes" is a run of its
own (tools/bench/parts.py): each device's step, each plant's advance, each bus
end's send and receive and each task's run timed with the thread CPU clock,
each part's own time (what it calls that is timed too is taken out). What no
part covers is split in two: the scheduler's own bookkeeping (the same task table
run on no-op rows: each row's due test, its lateness, the clock reads around its
run, its two statistics), and the tick hooks (the firmware's clock check, the
world's device loop) with the timing's residual: a timed call costs more in the
middle of a tick than its no-op calibration says, and "whole tick untimed" (a
plain run of the same length in the same session) shows by how much.

Two builds: pure Python (the default install) and the optional compiled build
(`scripts/build-compiled.sh`: mypyc, the same source; docs/DEVELOPING.md). The
goals for the firmware's tick and for 20x / 50x in lockstep are pure Python's;
run from the compiled build, the bench measures its own figures and pure
Python's in a child process that imports the `.py` files.
"""


def markdown(r: dict[str, Any]) -> str:
    m = r["machine"]
    out = [MD_INTRO, "## Measured on", "",
           _md_table(["", ""], [["CPU", f"{m['cpu_model']} ({m['cores']} cores)"], ["kernel", f"Linux {m['kernel']}"],
                                ["Python", f"{m['python_implementation']} {m['python']}"],
                                ["commit", f"`{m.get('commit_short')}` {m.get('subject') or ''}"
                                           + (" (+ uncommitted changes)" if m.get("dirty") else "")],
                                ["load average", f"{m.get('load_average_1min_start')} at start, "
                                                 f"{m.get('load_average_1min_end')} at end"],
                                ["host speed", f"{m.get('host_ns_per_iteration')} ns/iteration (SPEC §8, best of the "
                                               f"start {m.get('host_ns_start')} and end {m.get('host_ns_end')}; "
                                               "normalised = time x 70 / this)"],
                                ["build", _build_text(r)],
                                ["run", f"{'caudal bench --quick' if r['quick'] else 'caudal bench'}, {r['elapsed_s']} s"]])]
    for title, head, rows, note in _sections(r):
        if rows:
            out += ["", f"## {title[0].upper()}{title[1:]}", "", _md_table(head, rows)]
            if note:
                out += ["", note]
    if r["errors"]:
        out += ["", "## Parts that failed", ""] + [f"- {p}: {e}" for p, e in r["errors"].items()]
    return "\n".join(out) + "\n"
