"""caudal run: the firmware on the simulated robot (default) or the real ports."""
from __future__ import annotations

import argparse
import faulthandler
import logging
import sys
from typing import Any

from firmware_py.config import ConfigError, load_config
from firmware_py.link import LinkError
from firmware_py.link.param_store import ParamOverlayError, apply_overlay
from firmware_py.profiles import PROFILE_NAMES
from firmware_py.stop_signals import signal_number
from hal.errors import HalError
from hal.linux.sd_notify import SdNotify
from sim_hal.faults import FaultSpecError
from sim_hal.plant_config import load_plant_config
from tools import signals
from tools.argtypes import duration
from tools.exits import CommandError, Exit, as_command_error, config_fix, for_signal, silence_stdout, write_json
from tools.progress import Progress
from tools.run_options import RunOptionError, RunPlan, faults, link, live, recording, shape_report
from tools.runlog.layout import RunLogError
from tools.runlog.live import LiveViewError
from tools.runner import open_session
from tools.signals import Pending
from tools.summary import format_summary

log = logging.getLogger(__name__)

#: the word of the line on stderr that says the firmware runs (after its first tick)
READY = "running"

HELP = "run the firmware (simulated robot by default)"
DESCRIPTION = """\
Run a robot's firmware: its task table under one scheduler.

On the simulated HAL (--hal sim, the default) the ports are backed by emulators
and plant models, and time is lockstep: the scheduler owns the clock, so a run
goes faster than real time and repeats bit for bit. --realtime paces it to the
wall clock instead. On the real ports (--hal linux --config FILE) it runs in
real time against the devices the configuration names.

SIGINT (Ctrl-C), SIGTERM, SIGHUP and every other signal that would end the
process (firmware_py/stop_signals.py lists them) stop it safely: every actuator
is brought to its safe state (motor off, amplifiers ramped down) before the
process exits, with 128 + the signal's number (130 Ctrl-C, 143 SIGTERM). A second
signal does not cut the safe stop short. Before the ports are open a signal
just ends it. After the first tick, one line on stderr says that it runs.

Exit status: 0 a clean run; 4 it ended in a safe stop a fault asked for; 5 a
safe stop timed out with an actuator not confirmed safe; 2 bad configuration
or usage; 3 a port cannot be opened; 128 + n stopped by signal n
('caudal --help' has the table)."""
EPILOG = """\
examples:
  caudal run                                 10 s of the dolphin, lockstep
  caudal run --duration 60 --json > run.json
  caudal run --profile mfc-fish --realtime --duration 5
  caudal run --hal linux --config /etc/caudal/dolphin.toml
  caudal run --realtime --duration 0 --log run1 --foxglove 8765   record, and watch it live in Foxglove"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", choices=PROFILE_NAMES, default=None,
                   help="robot profile (default: the configuration's robot.profile, 'dolphin')")
    p.add_argument("--hal", choices=("sim", "linux"), default="sim", help="simulated ports (default) or the real ones")
    p.add_argument("--config", metavar="FILE", default=None, help="TOML configuration (see 'caudal config --dump')")
    p.add_argument("--duration", metavar="S", type=duration(zero="until Ctrl-C"), default=10.0,
                   help="seconds of (simulated or real) time to run; 0 = until Ctrl-C (default 10)")
    p.add_argument("--realtime", action="store_true", help="pace the simulation to the wall clock")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (the run summary) on stdout")
    p.add_argument("--no-progress", action="store_true", help="no live status line")
    recording.add_arguments(p)
    faults.add_arguments(p)
    link.add_arguments(p)
    live.add_arguments(p)


def _plan(args: argparse.Namespace) -> RunPlan:
    """The configuration, and what the options add to it: all of it before anything is built."""
    # the parameters kept from earlier runs ([mavlink] persist_params) are part of the configuration
    config, _ = apply_overlay(load_config(args.config, profile=args.profile))
    plan = RunPlan(config)
    load_plant_config(plan.config.plant)  # checked on every HAL, as 'caudal config --check' does
    for option in (recording, faults, link, live):
        plan = option.apply(args, plan)
    return plan


def main(args: argparse.Namespace) -> int:
    # SIGABRT (systemd's WatchdogSignal after a hang), SIGSEGV...: the stack of every thread on stderr
    if not faulthandler.is_enabled():
        faulthandler.enable(file=sys.__stderr__)
    if args.hal == "linux" and args.config is None:
        raise CommandError("--hal linux needs --config FILE naming the real ports",
                           "start from 'caudal config --dump' or docs/deploy.md", Exit.USAGE)
    try:
        plan = _plan(args)
    except ConfigError as exc:
        raise CommandError(f"invalid configuration: {exc}", config_fix(exc), Exit.USAGE) from None
    except RunOptionError as exc:
        raise CommandError(str(exc), "'caudal run --help' lists the options, with examples", Exit.USAGE) from None
    except ParamOverlayError as exc:  # its message says what to do with the overlay file
        raise CommandError(str(exc), "", Exit.USAGE) from None
    # from here a stop signal is kept for the safe stop instead of cutting the opening of the ports in half
    with signals.deferred() as caught:
        try:
            session = open_session(plan.config, hal=args.hal, realtime=args.realtime or args.hal == "linux",
                                   faults=plan.faults, log_dir=plan.log_dir, log_timing=plan.log_timing,
                                   live=plan.live, live_rate_hz=plan.live_rate_hz,
                                   service=SdNotify.from_environ())  # under systemd's Type=notify, else None
        except ConfigError as exc:  # what only the build can judge (task periods, the amplifier table, the link's URL)
            raise CommandError(f"invalid configuration: {exc}", config_fix(exc), Exit.USAGE) from None
        except (FaultSpecError, RunLogError) as exc:
            raise CommandError(str(exc), "'caudal run --list-faults' lists the faults; --log needs a new or empty "
                               "directory", Exit.USAGE) from None
        except LiveViewError as exc:
            raise CommandError(str(exc), "the live view needs pip install 'caudal[live]' and a free port on an "
                               "address of this machine (--foxglove 0: any free port)", Exit.USAGE) from None
        except (HalError, LinkError) as exc:  # a port or the link's socket: the machine, not the file
            err = as_command_error(exc)
            raise (err if err is not None else exc) from None
        result = _run(args, session, plan, caught)
        code = exit_code(result)
        try:  # still inside: a late signal cannot cut the summary short
            if args.json:
                write_json(result, default=_jsonable)
            else:
                print(format_summary(result), flush=True)
        except BrokenPipeError:
            silence_stdout()  # the run's own status matters more than a reader that went away
    return code


def _run(args: argparse.Namespace, session: Any, plan: RunPlan, caught: Pending) -> dict[str, Any]:
    """Run, stop safely whatever happens; the summary (ports closed on return)."""
    fw = session.firmware
    missing = recording.not_recorded(session)
    if session.live is not None:
        print(f"caudal run: live view on {session.live.address.url} (Foxglove: Open connection, "
              "Foxglove WebSocket)", file=sys.stderr, flush=True)
    if missing:
        print(f"caudal run: --log: not recorded: {', '.join(missing)} (see {plan.log_dir}/manifest.json)",
              file=sys.stderr)
    result: dict[str, Any] = {}
    tip = shape_report.observe(session)
    try:
        with fw.signals_stop():
            for name in caught.names:  # a signal while the ports were being opened: straight to the safe stop
                fw.request_stop(name)
            try:
                duration = None if args.duration == 0 else args.duration

                def status() -> str:
                    return f"faults {len(fw.supervisor.faults)}"

                progress = Progress(duration, status, enabled=None if not args.no_progress else False)
                fw.scheduler.add_after_tick(_announce(args, session))
                try:
                    fw.run(duration, on_progress=progress)
                finally:
                    progress.done()
            finally:
                reason = fw.stop_signal or (fw.supervisor.stop_request.reason if fw.supervisor.stop_request
                                            else "end of run")
                fw.safe_stop(reason)
        if session.recording is not None:
            session.recording.settle()  # what the log's writer found after the last tick (a full disk) is a fault too
        result = fw.summary()
    finally:
        if session.recording is not None:
            session.recording.close()  # closed first: its summary then says how closing went (a full disk...)
        for key, part in ((recording.KEY, recording.summary(session)), (faults.KEY, faults.summary(session, plan)),
                          (link.KEY, link.summary(session)), (live.KEY, live.summary(session)),
                          (shape_report.KEY, tip.summary() if tip else None)):
            if part is not None:
                result[key] = part
        session.close()
    result["hal"] = args.hal
    result["realtime"] = session.realtime
    if session.world is not None and session.world.failures:
        result["sim_failures"] = list(session.world.failures)
    if session.realtime_setup is not None:
        result["realtime_setup"] = session.realtime_setup.message
        result["realtime_sched_fifo"] = session.realtime_setup.sched_fifo
    return result


def _announce(args: argparse.Namespace, session: Any) -> Any:
    """After the first tick, one line on stderr: the firmware is running (what a test or a script waits for)."""
    fw = session.firmware
    where = "the real ports" if args.hal == "linux" else "the simulated robot"
    pace = "real time" if session.realtime else "lockstep"
    length = "until a signal" if args.duration == 0 else f"{args.duration:g} s"

    def hook(tick: int, now_ns: int) -> None:
        if tick == 0:
            sys.stderr.write(f"caudal run: {READY} {fw.profile} firmware on {where} ({pace}, {length}); "
                             "Ctrl-C or SIGTERM stops it safely\n")
            sys.stderr.flush()
    return hook


def exit_code(result: dict[str, Any]) -> int:
    """The run's exit status (tools.exits): unsafe, else the stop's cause (a signal, a fault), else 1 when a task
    crashed along the way, else 0."""
    stop = result.get("stop") or {}
    if stop.get("all_safe") is False:
        return Exit.UNSAFE
    reason = stop.get("reason")
    if reason == result.get("stop_signal") and reason is not None:
        num = signal_number(reason)
        if num is not None:
            return for_signal(num)
    if reason not in (None, "end of run"):
        return Exit.FAULT_STOP
    if any(f.get("name", "").startswith("task-crash") for f in result.get("faults", [])):
        return Exit.FAILED  # it ran to its end, with a task that raised: it did not succeed
    return Exit.OK


def _jsonable(o: Any) -> Any:
    if hasattr(o, "__dict__"):
        return vars(o)
    return str(o)
