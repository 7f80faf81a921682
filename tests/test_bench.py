"""caudal bench: the JSON contract, --quick, goals met or missed by how much, nulls with reasons.

Behaviour only: no figure's size is asserted (the machine is shared; speed goals
live in the benchmark's output, never in a test).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tools import cmd_bench
from tools.bench import cyclic, goals, lockstep, report, suite
from tools.bench.dist import summarize, summarize_histogram
from tools.bench.headline import CONTRACT_KEYS
from tools.bench.live import Live

REPO = Path(__file__).resolve().parents[1]
NUMBER = (int, float)


@pytest.fixture(scope="module")
def quick() -> dict[str, Any]:
    """One real ``caudal bench --quick --json`` run, shared by the tests below."""
    r = subprocess.run([sys.executable, "-m", "tools.cli", "bench", "--quick", "--json"], cwd=REPO,
                       capture_output=True, text=True, timeout=400, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    return {"result": json.loads(r.stdout), "stdout": r.stdout}  # the whole stdout is one JSON object


@pytest.mark.timeout(420)
def test_quick_json_has_the_contract_fields_typed(quick: dict[str, Any]) -> None:
    r = quick["result"]
    assert r["quick"] is True and r["errors"] == {}
    for key in CONTRACT_KEYS:
        assert key in r, key
    for key in ("tick_cpu_us_p50", "lockstep_speedup", "parser_frames_per_s", "can_frames_per_s",
                "telemetry_budget_fraction"):
        assert isinstance(r[key], NUMBER) and not isinstance(r[key], bool) and math.isfinite(r[key]) and r[key] > 0, key
    assert isinstance(r["can_lost"], int) and r["can_lost"] >= 0
    if r["lateness_ratio_p50"] is None:
        assert r["lateness_ratio_p50_reason"]
    else:
        assert isinstance(r["lateness_ratio_p50"], float) and r["lateness_ratio_p50"] >= 0
    assert 0 < r["telemetry_budget_fraction"] < 10
    for key in ("tick_cpu_us_p50_mfc", "lockstep_speedup_mfc", "rss_mib", "rss_mib_mfc"):
        assert isinstance(r[key], NUMBER) and r[key] > 0, key


@pytest.mark.timeout(420)
def test_quick_reports_every_part_and_the_machine(quick: dict[str, Any]) -> None:
    r = quick["result"]
    assert set(r["details"]) == set(suite.PARTS)
    m = r["machine"]
    assert m["cpu_model"] and m["cores"] >= 1 and m["kernel"] and m["python"]
    assert m["commit"] is None or len(m["commit"]) == 40
    rates = r["details"]["rtloop"]["rates"]
    assert set(rates) == {"1000", "500"}
    for x in rates.values():
        for v in ("trivial", "trivial_nospin", "dolphin"):
            f = x["loops"][v]
            assert f["count"] > 0 and f["p50"] <= f["p99"] <= f["p99_9"] <= f["max"] and f["skipped"] >= 0
        if x["cyclictest"] is not None:
            assert x["cyclictest"]["count"] > 0 and set(x["ratios"]) == {"trivial", "trivial_nospin", "dolphin"}
        else:
            assert "rt-tests" in x["cyclictest_reason"] or x["cyclictest_reason"]
    rec = r["details"]["recorder"]["variants"]
    assert set(rec) == {"off", "log", "live", "live_slow", "live_dead", "rt_off", "rt_log"}
    assert rec["rt_log"]["ticks"] > 0 and rec["rt_log"]["skipped_ticks"] >= 0 and rec["off"]["added_us"] == 0.0
    writer = r["details"]["recorder"]["writer"]  # the sink's own work over captured ticks
    assert writer["ticks"] > 0 and writer["take_us_per_tick"] > 0 and r["recorder_take_us_per_tick"] > 0
    tick = r["details"]["tickcpu"]
    for profile in ("dolphin", "mfc-fish"):
        assert tick[profile]["hyperperiod_ticks"] == 10
        assert tick[profile]["firmware_us"]["per_tick"]["count"] > 0
        assert set(tick[profile]["tasks"])  # the scheduler's per-task figures


@pytest.mark.timeout(420)
def test_every_goal_is_met_missed_or_not_measured_with_a_note(quick: dict[str, Any]) -> None:
    r = quick["result"]
    names = [g["name"] for g in r["goals"]]
    assert names == ["tick_cpu", "lockstep", "lockstep_mfc", "lockstep_compiled", "recorder", "live_added",
                     "live_slow_added", "live_dead_added", "loop_lateness", "parser", "can", "telemetry", "jog_stop",
                     "sweep36", "dask_speedup"]
    by = {g["name"]: g for g in r["goals"]}
    # --quick runs two sweep points as a smoke test: the sweep's goals say where they are measured
    assert by["sweep36"]["met"] is None and "--only sweep" in by["sweep36"]["note"]
    assert r["details"]["sweep"]["grid36"]["ok"] == r["details"]["sweep"]["grid36"]["points"] == 2
    for g in r["goals"]:
        assert g["met"] in (True, False, None) and g["note"]
        if g["met"] is False:
            assert g["note"].startswith("MISSED") and (g["margin"] is not None or "lost" in g["note"])
    assert r["goals_met"] + r["goals_missed"] + r["goals_not_measured"] == len(r["goals"])
    text = report.text(r)
    md = report.markdown(r)
    assert "goals:" in text and "cyclictest" in text
    assert "## Measured on" in md and r["machine"]["commit_short"] in md and r["machine"]["kernel"] in md


def test_a_missed_goal_says_by_how_much() -> None:
    fig = {"tick_cpu_us_p50": 150.0, "lockstep_speedup_pure": 5.0, "loop_late_us_p50": 200.0,
           "cyclictest_late_us_p50": 60.0, "parser_frames_per_s": 2_000_000, "can_frames_per_s": 9000,
           "can_lost": 3, "telemetry_budget_fraction": 0.5}
    by = {g.name: g for g in goals.evaluate(fig)}
    t = by["tick_cpu"]
    assert t.met is False and t.margin == pytest.approx(50.0) and "MISSED by 50" in t.note and "1.50x less" in t.note
    ls = by["lockstep"]
    assert ls.met is False and ls.margin == pytest.approx(-15.0) and "MISSED by 15" in ls.note and "4.00x more" in ls.note
    lat = by["loop_lateness"]
    assert lat.limit == pytest.approx(100.0) and lat.met is False and "MISSED by 100" in lat.note
    assert by["parser"].met is True and "to spare" in by["parser"].note
    assert by["can"].met is False and "3 frames lost" in by["can"].note  # fast enough, but frames were lost
    assert by["telemetry"].met is True and "50.0 %" in by["telemetry"].note
    assert by["lockstep_compiled"].met is None  # no compiled figure: not measured


def test_the_compiled_goal_without_the_build_says_how_to_get_it() -> None:
    by = {g.name: g for g in goals.evaluate({"lockstep_speedup_pure": 25.0, "lockstep_speedup_mfc_pure": 60.0,
                                             "lockstep_speedup_compiled_reason": "not installed: scripts/setup.sh compiled"})}
    assert by["lockstep"].met is True and by["lockstep_mfc"].met is True
    assert by["lockstep_compiled"].met is None and "scripts/setup.sh compiled" in by["lockstep_compiled"].note


def test_a_goal_without_its_figure_is_not_measured_with_the_reason() -> None:
    by = {g.name: g for g in goals.evaluate({"lateness_ratio_p50_reason": "cyclictest is not installed"})}
    assert by["loop_lateness"].met is None and "cyclictest is not installed" in by["loop_lateness"].note
    assert all(g.met is None for g in by.values())


def test_without_cyclictest_the_ratios_are_null_with_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cyclic, "find", lambda: None)
    plan = suite.Plan(True, {1000: 0.04, 500: 0.04}, 1, 0.1, 0.1, 1, 1.0, 1.0)
    r = suite.run_suite(plan, ("rtloop",))
    assert r["errors"] == {}
    assert r["lateness_ratio_p50"] is None and "apt-get install rt-tests" in r["lateness_ratio_p50_reason"]
    x = r["details"]["rtloop"]["rates"]["1000"]
    t = x["loops"]["trivial"]
    assert x["cyclictest"] is None and t["count"] >= 1 and t["count"] + t["skipped"] >= 40  # 40 deadlines: run or skipped
    lat = next(g for g in r["goals"] if g["name"] == "loop_lateness")
    assert lat["met"] is None and "rt-tests" in lat["note"]
    assert r["tick_cpu_us_p50"] is None and "not run" in r["tick_cpu_us_p50_reason"]


def test_a_part_that_fails_gives_nulls_with_its_error_and_the_rest_still_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(plan: suite.Plan, live: Live) -> dict[str, Any]:
        raise RuntimeError("the parser module is missing")

    monkeypatch.setitem(suite.RUNNERS, "parser", broken)
    plan = suite.Plan(True, {1000: 0.04, 500: 0.04}, 1, 0.2, 0.2, 1, 1.0, 1.0)
    r = suite.run_suite(plan, ("parser", "tickcpu"))
    assert r["errors"] == {"parser": "RuntimeError: the parser module is missing"}
    assert r["parser_frames_per_s"] is None and "the parser module is missing" in r["parser_frames_per_s_reason"]
    assert isinstance(r["tick_cpu_us_p50"], float) and isinstance(r["tick_cpu_us_p50_mfc"], float)
    assert next(g for g in r["goals"] if g["name"] == "parser")["met"] is None


def test_cli_refuses_an_unknown_part_and_writes_the_docs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    r = subprocess.run([sys.executable, "-m", "tools.cli", "bench", "--only", "lockstep,warp"], cwd=REPO,
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 2 and "unknown part(s) warp" in r.stderr and "tickcpu" in r.stderr
    page = tmp_path / "benchmarks.md"
    monkeypatch.setattr(cmd_bench, "DOCS", page)
    monkeypatch.setattr(suite, "QUICK", suite.Plan(True, {1000: 0.04, 500: 0.04}, 1, 0.2, 0.2, 1, 1.0, 1.0))
    monkeypatch.setattr(cmd_bench, "QUICK", suite.QUICK)
    parser = cmd_bench.argparse.ArgumentParser()
    cmd_bench.add_arguments(parser)
    args = parser.parse_args(["--quick", "--only", "tickcpu", "--json", "--write-docs", "--no-progress"])
    args.verbose = 0
    assert cmd_bench.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    text = page.read_text()
    assert text.startswith("# Benchmarks") and "caudal bench --write-docs" in text
    assert out["machine"]["cpu_model"] in text and "firmware tasks only" in text


def test_cyclictest_histfile_parsing_and_missed_deadlines() -> None:
    text = "# Histogram\n000000 000000\n000012 000005\n000013 000003\n001500 000001\n# Total: 000000010\n" \
           "# Min Latencies: 00012\n# Avg Latencies: 00160\n# Max Latencies: 12000\n# Histogram Overflows: 00001\n"
    counts, overflows, s = cyclic.parse_histfile(text)
    assert counts == {12: 5, 13: 3, 1500: 1} and overflows == 1 and s == {"min": 12.0, "avg": 160.0, "max": 12000.0}
    run = cyclic.CyclicRun(1000, 10, counts, overflows, s["min"], s["avg"], s["max"])
    assert cyclic.missed(run) == 2  # the 1.5 ms wake-up and the overflow
    merged = cyclic.merge([run, run])
    assert merged.samples == 20 and merged.counts[12] == 10 and merged.max_us == 12000.0
    h = summarize_histogram(merged.counts, merged.overflows, merged.max_us)
    assert h["p50"] == 12.0 and h["p99"] == 12000.0 and h["max"] == 12000.0 and h["count"] == 20


def test_quantiles_and_the_hyperperiod() -> None:
    s = summarize([float(i) for i in range(1, 1001)])
    assert (s["p50"], s["p99"], s["p99_9"], s["max"], s["count"]) == (500.0, 990.0, 999.0, 1000.0, 1000)
    assert summarize([])["p50"] is None
    assert lockstep.hyperperiod_ticks([1, 2, 2, 10, 10]) == 10 and lockstep.hyperperiod_ticks([1, 5, 10]) == 10
    assert lockstep.hyperperiod_ticks([7, 11, 13, 17]) == 1000  # capped


@pytest.mark.timeout(420)
def test_quick_measures_start_up_normalised_to_the_host(quick: dict[str, Any]) -> None:
    r = quick["result"]
    s = r["details"]["startup"]
    host = s["host_ns_per_iteration"]
    assert isinstance(host, float) and host > 0 and r["startup_host_ns_per_iteration"] == host
    for part in ("run_first_tick", "jog_stop_no_bus"):
        f = s[part]
        assert f["runs"] == 3 and 0 < f["best_ms"] <= f["median_ms"]
        assert f["best_ms_normalised"] == pytest.approx(f["best_ms"] * 70.0 / host, abs=0.1)
    assert r["run_first_tick_ms_normalised"] == s["run_first_tick"]["best_ms_normalised"]
    goal = next(g for g in r["goals"] if g["name"] == "jog_stop")
    assert goal["limit"] == 150.0 and goal["unit"] == "ms"
    if s["jog_stop_frame"] is None:  # no vcan0 here: null, with what to do instead
        assert "vcan0" in s["jog_stop_frame_reason"] and goal["met"] is None
        assert r["jog_stop_frame_ms_normalised"] is None and r["jog_stop_frame_ms_normalised_reason"]
    else:
        assert goal["value"] == s["jog_stop_frame"]["best_ms_normalised"] and goal["met"] in (True, False)


def test_host_speed_is_the_specs_loop() -> None:
    from tools.bench.machine import host_ns_per_iteration

    ns = host_ns_per_iteration(runs=1)
    assert isinstance(ns, float) and 1.0 < ns < 100_000.0
