"""caudal sweep through its front door: the contract, resume, bad input, a failed point."""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

QUICK = ["--settle-cycles", "0.5", "--cycles", "1", "--rest-s", "0.2", "--no-plots", "--no-progress"]


def sweep(caudal: list[str], *args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*caudal, "sweep", *args], capture_output=True, text=True, timeout=timeout)


def test_contract_json_local(caudal: list[str], tmp_path: Path) -> None:
    r = sweep(caudal, "--freq-hz", "1,2", "--amp-deg", "30", "--joint", "free,locked", "--fluke", "rigid",
              "--out", str(tmp_path / "o"), "--json", "--workers", "2", *QUICK)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["engine"] == "local" and s["workers"] == 2 and s["wall_s"] > 0
    assert len(s["points"]) == 4
    for p in s["points"]:
        for k in ("freq_hz", "amp_deg", "joint", "fluke", "thrust_mean_n", "pitch_moment_abs_mean_nm", "alpha_amp_deg"):
            assert k in p
        assert p["status"] == "ok"
    by = {(p["freq_hz"], p["joint"]): p for p in s["points"]}
    assert by[(1.0, "free")]["thrust_mean_n"] > 0.1 > abs(by[(1.0, "locked")]["thrust_mean_n"])
    assert by[(1.0, "free")]["alpha_amp_deg"] > 10 > by[(1.0, "locked")]["alpha_amp_deg"]
    csv = (tmp_path / "o" / "sweep.csv").read_text().splitlines()
    assert len(csv) == 5 and csv[0].startswith("freq_hz,amp_deg")
    # resume: nothing runs again, the same numbers come back
    again = sweep(caudal, "--freq-hz", "1,2", "--amp-deg", "30", "--joint", "free,locked", "--fluke", "rigid",
                  "--out", str(tmp_path / "o"), "--json", "--workers", "1", *QUICK)
    s2 = json.loads(again.stdout)
    assert s2["ran"] == 0 and s2["resumed"] == 4 and s2["points"] == s["points"]


def test_results_do_not_depend_on_the_workers(caudal: list[str], tmp_path: Path) -> None:
    args = ["--freq-hz", "1.5", "--amp-deg", "20,40", "--json", *QUICK]
    one = json.loads(sweep(caudal, *args, "--workers", "1", "--out", str(tmp_path / "a")).stdout)
    two = json.loads(sweep(caudal, *args, "--workers", "2", "--out", str(tmp_path / "b")).stdout)
    assert one["points"] == two["points"]  # bit for bit: each point has its own seed


def test_a_point_outside_the_workspace_is_refused_before_anything_runs(caudal: list[str], tmp_path: Path) -> None:
    out = tmp_path / "o"
    r = sweep(caudal, "--amp-deg", "30,95", "--out", str(out), *QUICK, timeout=60)
    assert r.returncode == 2
    assert "95 deg" in r.stderr and "workspace" in r.stderr and "nothing was run" in r.stderr
    assert not (out / "points.jsonl").exists()
    r = sweep(caudal, "--amp-deg", "80", "--dir-deg", "0", "--out", str(out), *QUICK, timeout=60)
    assert r.returncode == 2 and "servo" in r.stderr and "gamma1" in r.stderr


@pytest.mark.parametrize("opt, value", [("--freq-hz", "0.5:3"), ("--amp-deg", "10:x:10"), ("--freq-hz", "3:1:0.5"),
                                        ("--joint", "free,loose")])
def test_malformed_ranges_name_the_option_and_the_form(caudal: list[str], opt: str, value: str) -> None:
    r = sweep(caudal, opt, value, timeout=60)
    assert r.returncode == 2 and opt in r.stderr
    assert ("START:STOP:STEP" in r.stderr) or ("free, locked" in r.stderr)
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("given, missing", [((), "--joint"), (("--joint", "free"), "--fluke")])
def test_the_real_rig_needs_its_build_stated(caudal: list[str], tmp_path: Path, given: tuple[str, ...],
                                             missing: str) -> None:
    """On the real rig the joint and the fluke are how it is built: no default labels points with a guess."""
    cfg = tmp_path / "rig.toml"
    cfg.write_text("[rig]\nenabled = true\n")
    r = sweep(caudal, "--hal", "linux", "--config", str(cfg), *given, "--out", str(tmp_path / "o"), *QUICK, timeout=60)
    assert r.returncode == 2 and f"--hal linux needs {missing}" in r.stderr and "as the rig is built" in r.stderr
    assert not (tmp_path / "o" / "points.jsonl").exists() and "Traceback" not in r.stderr


@pytest.mark.parametrize("opt, values", [("--joint", "free,locked"), ("--fluke", "rigid,flexible")])
def test_the_real_rig_runs_one_build_at_a_time(caudal: list[str], tmp_path: Path, opt: str, values: str) -> None:
    cfg = tmp_path / "rig.toml"
    cfg.write_text("[rig]\nenabled = true\n")
    both = {"--joint": "free", "--fluke": "rigid"}
    both[opt] = values
    r = sweep(caudal, "--hal", "linux", "--config", str(cfg), *[x for kv in both.items() for x in kv],
              "--out", str(tmp_path / "o"), "--json", *QUICK, timeout=60)
    assert r.returncode == 2
    err = json.loads(r.stdout)
    assert err["error"] == "usage" and "rebuild the rig" in err["message"] and "same --out DIR" in err["message"]
    assert not (tmp_path / "o" / "points.jsonl").exists()


def test_a_stale_ft_stream_fails_the_point_not_averaged(caudal: list[str], tmp_path: Path) -> None:
    r = sweep(caudal, "--freq-hz", "1", "--amp-deg", "30", "--fault", "ft-silent@1.5+0.3", "--out", str(tmp_path / "o"),
              "--json", "--settle-cycles", "0.2", "--cycles", "1", "--rest-s", "0.2", "--no-plots", "--no-progress")
    assert r.returncode == 1
    s = json.loads(r.stdout)
    p = s["points"][0]
    assert p["status"] == "failed" and "ft-stale" in p["reason"] and "thrust_mean_n" not in p
    assert s["failed"][0]["key"] == p["key"]


def test_the_figures_are_drawn(caudal: list[str], tmp_path: Path) -> None:
    out = tmp_path / "o"
    r = sweep(caudal, "--freq-hz", "1", "--amp-deg", "20,30", "--out", str(out), "--settle-cycles", "0.5",
              "--cycles", "2", "--rest-s", "0.2", "--no-progress")
    assert r.returncode == 0, r.stderr
    for name in ("heatmap_free_rigid.png", "timeseries.png", "alpha_force_f1_a30_d90_free_rigid.png",
                 "trace_f1_a30_d90_free_rigid.json"):
        assert (out / name).stat().st_size > 1000, name


def test_the_longest_points_are_handed_out_first(tmp_path: Path) -> None:
    """The engine gets the points longest first (cycles over frequency), so that the workers finish together."""
    from tools.sweep.grid import grid
    from tools.sweep.point import Plan
    from tools.sweep.run import sim_seconds, sweep_sim

    seen: list[tuple[float, float]] = []

    class Recording:
        def run(self, fn, items):
            for it in items:
                point, plan = it.args[1], it.args[2]
                seen.append((point.freq_hz, sim_seconds(point, plan)))
                yield it, {"status": "ok"}

        def close(self) -> None:
            pass

    points = grid((2.0, 0.5, 1.0, 3.0, 1.5), (20.0, 40.0), (90.0,), ("free",), ("rigid",))
    plan = Plan(settle_cycles=1.0, measure_cycles=2.0, rest_s=0.2)
    out = sweep_sim({}, points, plan, tmp_path / "o", Recording(), (), progress=False)
    assert [f for f, _ in seen] == [0.5, 0.5, 1.0, 1.0, 1.5, 1.5, 2.0, 2.0, 3.0, 3.0]
    assert seen[0][1] == pytest.approx(0.2 + 3.0 / 0.5)
    assert set(out.results) == {p.key for p in points}
