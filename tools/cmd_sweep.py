"""caudal sweep: the thrust study of seed 000 (§IV.B-C, Figs. 9-11) over a grid of swings."""
from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any, NoReturn

from firmware_py.config import ConfigError, load_config
from hal.errors import HalError
from sim_hal.faults import FaultSpecError, parse_spec
from tools.campaign import CampaignError
from tools.sweep import outputs
from tools.sweep.grid import GridError, check_grid, grid, parse_choices, parse_range
from tools.sweep.point import Plan, Point
from firmware_py.stop_signals import signal_number
from tools.sweep.run import base_table, local_backend, stored_points, sweep_real, sweep_sim
from tools.exits import CommandError, Exit, for_signal
from tools.argtypes import number, output_dir_path

log = logging.getLogger(__name__)

HELP = "the thrust study: thrust and pitch moment over a grid of swings (seed 000 Figs. 9-11)"
DESCRIPTION = """\
Swing the tail at every point of a grid (frequency x amplitude x direction x joint x
fluke) and measure, on the six-axis F/T sensor it hangs from, the mean thrust (-F_z),
the mean |pitch moment| (T_x), both peak to peak, the attack angle's range from the
two IMUs, and the swing achieved. Each point runs the firmware's own chain: the CPG
is sent the swing as the radio link would, then CPG -> IK -> motor and servo -> the
plant (the tail in the tank) -> the F/T box on UDP -> the rig task.

On the simulated rig (default) each point is a fresh lockstep run with its own seed,
so results do not depend on how many workers ran them, or where: a local process
pool (--workers), or a Dask cluster (--scheduler tcp://HOST:8786, started with
'dask scheduler' and 'dask worker tcp://HOST:8786'). On the real rig (--hal linux
--config FILE) the points run one after another, from rest, with --rest-s between
them and the firmware's safety chain armed (a fault that asks for a safe stop, or
Ctrl-C, ends the sweep safely; the points measured are kept; exit 4, 5 or 128+n as
'caudal --help' lists). Each zero waits for the tail still (both IMUs), and a point
the firmware could not keep its real time on (ticks skipped, a stall) is failed and
measured again on resume, not averaged. There the joint
(free or locked) and the fluke (rigid or flexible) are how the rig is built, not
settings: --joint and --fluke are required and take one value each, the rig's. For
the other condition, rebuild the rig and run the same command with the other value
into the same --out DIR: the points of both go into that DIR's one grid (its CSV,
JSON and figures).

Everything goes into --out DIR: points.jsonl (each point as it finishes: run the same
command again to resume, finished points are not run again), sweep.csv, sweep.json,
heat maps (Fig. 10), two cycles of each condition (Fig. 9) and alpha against force
(Fig. 11) for the trace point."""
EPILOG = """\
examples:
  caudal sweep --out runs/fig10                        the seed's grid: 0.5-3 Hz x 10-60 deg, joint free, rigid fluke
  caudal sweep --freq-hz 1 --amp-deg 30 --joint free,locked --fluke rigid,flexible --out runs/fig9
  caudal sweep --freq-hz 0.5:3:0.5 --amp-deg 10:60:10 --joint free,locked --json > sweep.json
  dask scheduler & dask worker tcp://127.0.0.1:8786 &
  caudal sweep --scheduler tcp://127.0.0.1:8786 --out runs/dask
  caudal sweep --hal linux --config rig.toml --joint free --fluke rigid --rest-s 5 --out runs/tank
                                                       the real rig, point by point, as it is built
  caudal sweep --hal linux --config rig.toml --joint locked --fluke rigid --rest-s 5 --out runs/tank
                                                       ... the joint locked by hand: both in runs/tank
ranges: START:STOP:STEP (both ends included), A,B,C, or one number."""

JOINTS = ("free", "locked")
FLUKES = ("rigid", "flexible")


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("grid")
    g.add_argument("--freq-hz", type=parse_range, default=parse_range("0.5:3:0.5"), metavar="RANGE",
                   help="swing frequencies (default 0.5:3:0.5)")
    g.add_argument("--amp-deg", type=parse_range, default=parse_range("10:60:10"), metavar="RANGE",
                   help="swing amplitudes, the bend theta (default 10:60:10)")
    g.add_argument("--dir-deg", type=parse_range, default=(90.0,), metavar="RANGE",
                   help="swing directions: 90 = pitch, the seed's (default), 0 = yaw")
    g.add_argument("--joint", type=parse_choices(JOINTS), default=None, metavar="LIST",
                   help="passive joint free and/or locked (default free; with --hal linux required, one value: "
                        "how the rig is built)")
    g.add_argument("--fluke", type=parse_choices(FLUKES), default=None, metavar="LIST",
                   help="fluke rigid and/or flexible (default rigid; with --hal linux required, one value: "
                        "the fluke mounted)")
    m = p.add_argument_group("measuring")
    m.add_argument("--settle-cycles", type=number(0.0, 100.0), default=2.0, help="cycles before measuring (default 2)")
    m.add_argument("--cycles", type=number(0.0, 100.0, lo_open=True), default=3.0, help="cycles measured (default 3)")
    m.add_argument("--rest-s", type=number(0.0, 60.0, unit="s"), default=0.5, help="still time before each point's zero (default 0.5 s)")
    m.add_argument("--seed", type=number(0, 2**32 - 1, integer=True), default=1, help="base of the per-point seeds (default 1)")
    m.add_argument("--trace", metavar="F:A", default=None,
                   help="the point whose time series is kept and drawn (Figs. 9 and 11), e.g. 1:30 "
                        "(default: 1 Hz 30 deg if in the grid, else the first)")
    r = p.add_argument_group("where it runs")
    r.add_argument("--workers", type=number(1, 256, integer=True), default=None, help="local worker processes (default: all cores)")
    r.add_argument("--scheduler", metavar="ADDRESS", default=None, help="a Dask scheduler, tcp://HOST:PORT")
    r.add_argument("--hal", choices=("sim", "linux"), default="sim", help="the simulated rig (default) or the real one")
    r.add_argument("--config", metavar="FILE", default=None, help="TOML configuration (the real rig's ports, the plant)")
    r.add_argument("--fault", metavar="NAME@T", action="append", default=[],
                   help="inject a fault into every simulated point, T seconds after the point's start (caudal run "
                        "--list-faults)")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", type=output_dir_path, default=Path("sweep-out"), help="results directory (default sweep-out)")
    o.add_argument("--no-plots", action="store_true", help="no PNG figures")
    o.add_argument("--json", action="store_true", help="print one JSON object (points, engine, workers, wall_s)")
    o.add_argument("--no-progress", action="store_true", help="no live line")


def _have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401 - only whether it is there
    except ModuleNotFoundError:
        return False
    return True


def _fail(msg: str, code: int = Exit.USAGE) -> NoReturn:
    """A refusal (usage, 2) or a failure (1): the entry point prints it, and with --json one error object."""
    raise CommandError(msg, "" if code != Exit.USAGE else "'caudal sweep --help' has examples", code)


def _trace_key(text: str | None, points: list[Point]) -> tuple[str, ...]:
    if text is None:  # the seed's Figs. 9 and 11 point, else the first of the grid (its every condition)
        hits = [p for p in points if p.freq_hz == 1.0 and p.amp_deg == 30.0]
        return tuple(p.key for p in (hits or points[:1]))
    try:
        f, a = (float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"--trace {text!r}: give FREQ:AMP, e.g. 1:30") from None
    hits = [p for p in points if p.freq_hz == f and p.amp_deg == a]
    if not hits:
        raise ValueError(f"--trace {text}: no such point in the grid")
    return tuple(p.key for p in hits)


def _conditions(args: argparse.Namespace) -> None:
    """--joint and --fluke: on the simulated rig settings (default free, rigid); on the real rig how it is built,
    which the software cannot change or know: the operator states it, one value each."""
    if args.hal != "linux":
        args.joint = args.joint or JOINTS[:1]
        args.fluke = args.fluke or FLUKES[:1]
        return
    for opt, values, choices, what in (("--joint", args.joint, JOINTS, "the passive joint"),
                                       ("--fluke", args.fluke, FLUKES, "the fluke")):
        if values is None:
            _fail(f"--hal linux needs {opt} {'|'.join(choices)}: {what} as the rig is built now (the software cannot "
                  "tell, and every point is labelled with it)")
        if len(values) > 1:
            _fail(f"{opt} {','.join(values)}: on the real rig {what} is how the rig is built, one at a time; run "
                  f"with {opt} {values[0]}, then rebuild the rig and run the same command with {opt} {values[1]} "
                  "into the same --out DIR (its points then join the first run's in one grid)")


def main(args: argparse.Namespace) -> int:
    for name in ("settle_cycles", "rest_s"):
        if getattr(args, name) < 0:
            return _fail(f"--{name.replace('_', '-')} must be >= 0")
    if args.cycles <= 0:
        return _fail("--cycles must be > 0 (the cycles measured)")
    if args.workers is not None and args.workers < 1:
        return _fail("--workers must be >= 1")
    if args.hal == "linux" and args.config is None:
        return _fail("--hal linux needs --config FILE naming the rig's ports ([hal.datagram.ft], the motor, "
                     "the servo, the IMUs) and [rig] enabled = true")
    if args.hal == "linux" and (args.scheduler or args.fault):
        return _fail("the real rig runs its points one after another on this machine: leave out --scheduler and --fault")
    _conditions(args)
    try:
        cfg = load_config(args.config, profile="dolphin")
        for spec in args.fault:
            parse_spec(spec)
    except ConfigError as exc:
        return _fail(f"invalid configuration: {exc}")
    except FaultSpecError as exc:
        return _fail(str(exc))
    points = grid(args.freq_hz, args.amp_deg, args.dir_deg, args.joint, args.fluke)
    try:
        check_grid(points, cfg)
        trace = _trace_key(args.trace, points)
    except (GridError, ValueError) as exc:
        return _fail(f"{exc}; nothing was run")
    plan = Plan(settle_cycles=args.settle_cycles, measure_cycles=args.cycles, rest_s=args.rest_s,
                base_seed=args.seed, trace=trace)
    if not args.no_plots and not _have_matplotlib():  # before hours of sweep, not after
        raise CommandError("the figures need matplotlib, which a robot install leaves out",
                           "pip install 'caudal[plot]', or run with --no-plots (the CSV and JSON need nothing more)",
                           Exit.USAGE)
    progress = not args.no_progress and sys.stderr.isatty()
    stop: dict[str, Any] | None = None
    try:
        if args.hal == "linux":
            outcome, stop = _real(cfg, points, plan, args.out, progress)
            engine, workers = "rig", 1
            # the other conditions measured into this DIR before (the rig rebuilt between runs): one grid
            for p, r in stored_points(args.out):
                if p.key not in outcome.results:
                    points.append(p)
                    outcome.results[p.key] = r
        else:
            outcome, engine, workers = _sim(cfg, points, plan, args, progress)
    except CampaignError as exc:
        return _fail(str(exc), 1)
    except (HalError, ConfigError, OSError) as exc:
        return _fail(str(exc), 1)
    summary = _summary(points, outcome, engine, workers, args)
    if stop is not None:
        summary["stop"] = stop
    outputs.write_json(args.out / "sweep.json", summary)
    outputs.write_csv(args.out / "sweep.csv", summary["points"])
    if not args.no_plots:
        summary["figures"] = _figures(args.out, points, outcome.results)
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
    else:
        _print(summary)
    return _exit_code(summary, stop)


def _exit_code(summary: dict[str, Any], stop: dict[str, Any] | None) -> int:
    """tools.exits: on the real rig an unconfirmed safe stop (5), a signal (128 + n) or a fault's safe stop (4) first;
    then 1 when a point failed or was not run, else 0."""
    if stop is not None:
        if stop.get("all_safe") is False:
            return Exit.UNSAFE
        if stop.get("signal"):
            return for_signal(signal_number(stop["signal"]) or 0)
        if stop.get("fault"):
            return Exit.FAULT_STOP
    return Exit.OK if not summary["failed"] and not summary["errors"] and not summary["not_run"] else Exit.FAILED


def _sim(cfg: Any, points: list[Point], plan: Plan, args: argparse.Namespace, progress: bool) -> tuple[Any, str, int]:
    if args.scheduler:
        from tools.campaign import DaskBackend

        backend: Any = DaskBackend(args.scheduler)
    else:
        backend = local_backend(args.workers)
    try:
        outcome = sweep_sim(base_table(cfg), points, plan, args.out, backend, tuple(args.fault), progress)
    finally:
        backend.close()
    return outcome, backend.name, backend.workers


def _real(cfg: Any, points: list[Point], plan: Plan, out: Path, progress: bool) -> tuple[Any, dict[str, Any]]:
    """The points on the real rig, and how its session ended: the safe stop's reason and whether every actuator
    confirmed safe, and the signal or the fault that asked for it (None: the sweep ran to its end)."""
    if not cfg.rig.enabled:
        raise ConfigError("rig.enabled", False, "true: the sweep reads the rig's F/T sensor")
    from tools.runner import open_session

    session = open_session(cfg, hal="linux", realtime=True)
    fw = session.firmware
    try:
        with fw.signals_stop():
            try:
                outcome = sweep_real(session, points, plan, out, progress, lambda: fw.stop_signal is not None)
            finally:
                req = fw.supervisor.stop_request
                reason = fw.stop_signal or (req.reason if req else "sweep done")
                result = fw.safe_stop(reason)
    finally:
        session.close()
    stop = {"reason": reason, "all_safe": bool(result.get("all_safe")), "signal": fw.stop_signal,
            "fault": None if fw.stop_signal or req is None else req.reason}
    return outcome, stop


def _summary(points: list[Point], outcome: Any, engine: str, workers: int, args: argparse.Namespace) -> dict[str, Any]:
    rows = [outputs.without_trace(outcome.results[p.key]) for p in points if p.key in outcome.results]
    failed = [{"key": r["key"], "reason": r.get("reason")} for r in rows if r.get("status") != "ok"]
    missing = [p.key for p in points if p.key not in outcome.results]
    return {"points": rows, "engine": engine, "workers": workers, "wall_s": round(outcome.wall_s, 3),
            "ran": outcome.ran, "resumed": outcome.skipped, "failed": failed, "not_run": missing,
            "errors": outcome.errors, "out": str(args.out), "hal": args.hal,
            "grid": {"freq_hz": list(args.freq_hz), "amp_deg": list(args.amp_deg), "dir_deg": list(args.dir_deg),
                     "joint": sorted({p.joint for p in points}), "fluke": sorted({p.fluke for p in points}),
                     "settle_cycles": args.settle_cycles,
                     "cycles": args.cycles, "seed": args.seed}}


def _figures(out: Path, points: list[Point], results: dict[str, Any]) -> list[str]:
    from tools.sweep import plots  # matplotlib: the [plot] extra

    rows = list(results.values())
    made = []
    for joint in sorted({p.joint for p in points}):
        for fluke in sorted({p.fluke for p in points}):
            path = plots.heatmaps(out / f"heatmap_{joint}_{fluke}.png", rows, joint, fluke)
            if path is not None:
                made.append(path)
    traced = [(r, Point(r["freq_hz"], r["amp_deg"], r["dir_deg"], r["joint"], r["fluke"])) for r in rows if r.get("trace")]
    for r, p in traced:
        outputs.write_trace(out / f"trace_{p.key}.json", r)
    series = [(p.label(), r["trace"]) for r, p in traced]
    if series:
        path = plots.time_series(out / "timeseries.png", series)
        if path is not None:
            made.append(path)
    for r, p in traced:
        path = plots.alpha_force(out / f"alpha_force_{p.key}.png", p.label(), r["trace"])
        if path is not None:
            made.append(path)
    return [str(m) for m in made]


def _print(s: dict[str, Any]) -> None:
    print(f"caudal sweep: {len(s['points'])} points on {s['engine']} ({s['workers']} workers) in {s['wall_s']:.1f} s "
          f"({s['ran']} run, {s['resumed']} from before), results in {s['out']}")
    print(f"  {'freq':>5} {'amp':>5} {'joint':>7} {'fluke':>9} {'thrust N':>9} {'|Tx| Nm':>8} {'alpha amp':>9} {'amp':>6}")
    for r in s["points"]:
        if r.get("status") != "ok":
            print(f"  {r['freq_hz']:>5g} {r['amp_deg']:>5g} {r['joint']:>7} {r['fluke']:>9}  FAILED: {r.get('reason')}")
            continue
        aa = r.get("alpha_amp_deg")
        print(f"  {r['freq_hz']:>5g} {r['amp_deg']:>5g} {r['joint']:>7} {r['fluke']:>9} {r['thrust_mean_n']:>9.3f} "
              f"{r['pitch_moment_abs_mean_nm']:>8.3f} {'' if aa is None else f'{aa:.1f}':>9} "
              f"{r.get('amp_achieved_deg') or 0:>6.1f}")
    for k, e in s["errors"].items():
        print(f"  {k}: error: {e}")
    if s["not_run"]:
        print(f"  not run: {', '.join(s['not_run'])} (run the same command again to measure them)")
    if "stop" in s:
        st = s["stop"]
        print(f"  the rig stopped: {st['reason']}; " + ("every actuator safe" if st["all_safe"] else
                                                       "an actuator is NOT confirmed safe: check the rig"))
    for f in s.get("figures", []):
        print(f"  figure {f}")
