"""The firmware: a profile's tasks under one scheduler, with lifecycle and safe stop.

Nothing here knows whether the ports are real or simulated. The profile builds every
task from the configuration, once; a simulator hooks itself in with
``firmware.scheduler.add_before_tick`` (the plant steps to the tick's time before the
tasks run).
"""
from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

from drivers.amd2012 import AmplifierConfigError
from hal.ports import Ports
from hal.service import ServiceManager
from firmware_py.link.errors import LinkUrlError, SigningKeyError
from firmware_py.config import ConfigError, RobotConfig
from firmware_py.lifecycle import Lifecycle, State
from firmware_py.context import BuildContext
from firmware_py.profiles import Parts, builder
from firmware_py.scheduler import Scheduler, SchedulerError
from firmware_py.service_watchdog import ServiceWatchdog
from firmware_py.stop_signals import STOP_SIGNALS, signal_name
from firmware_py.supervisor import Supervisor
from firmware_py.thread_usage import ZERO, ThreadUsage, thread_usage
from firmware_py.topics import Topics

log = logging.getLogger(__name__)


#: a harness's additions to a profile's parts before the scheduler is built (a simulator's injected
#: task, a test's actuator); the table is complete once the firmware is built
Extension = Callable[[BuildContext, Parts], None]


class Firmware:
    def __init__(self, config: RobotConfig, ports: Ports, profile: str | None = None,
                 extend: Extension | None = None, check_only: bool = False,
                 service: ServiceManager | None = None) -> None:
        """Build the profile's tasks on ``ports``. Whatever the configuration makes impossible (a task
        period the base tick does not divide, an amplifier table the ePWM cannot follow, a link URL or
        key that cannot be used...) is a :class:`ConfigError` naming the key, as the loader's are.
        ``extend``: a harness's additions to the parts before the scheduler is built.
        ``check_only``: build to check, opening nothing outside the process (the link).
        ``service``: the service manager to tell (systemd's ``NOTIFY_SOCKET``), None for none."""
        self.config = config
        self.profile = profile or config.robot.profile
        self.ports = ports
        self.topics = Topics()
        self.supervisor = Supervisor()
        self.lifecycle = Lifecycle()
        self.stop_signal: str | None = None
        self.later_signals: list[str] = []  # signals after the first: they never cut the safe stop short
        self.stop_result: dict[str, Any] | None = None
        # the ticking thread's preemptions and page faults over the runs (None: the platform does not count them)
        self.thread_usage: ThreadUsage | None = ZERO
        ctx = BuildContext(config, ports, self.topics, self.supervisor, self.lifecycle, check_only)
        try:
            self.parts = builder(self.profile)(ctx)
        except AmplifierConfigError as exc:
            raise ConfigError("amplifier", "(the table and the ePWM)", str(exc)) from None
        except LinkUrlError as exc:
            raise ConfigError("mavlink.url", config.mavlink.url, str(exc)) from None
        except SigningKeyError as exc:
            raise ConfigError("mavlink.key_file", config.mavlink.key_file, str(exc)) from None
        try:
            if extend is not None:
                extend(ctx, self.parts)
            self.scheduler = self._schedule(config)
        except Exception:
            self.close()  # what the build opened (the link's transport)
            raise
        self._clock_stalled = self.supervisor.condition("clock-stalled", "safe-stop", "scheduler")
        self._overrun = {t.name: self.supervisor.condition(f"task-overrun:{t.name}", "log", "scheduler")
                         for t in self.scheduler.tasks}
        self._overrun_tick: dict[str, int] = {}  # task -> tick of its last overrun (while its fault is active)
        self.scheduler.add_before_tick(self._set_time)
        self.service = service
        self._ready_sent = False
        self.service_watchdog: ServiceWatchdog | None = None
        interval_ns = service.watchdog_interval_ns if service is not None else None
        if service is not None and interval_ns:
            self.service_watchdog = ServiceWatchdog(service, ports.clock, interval_ns, config.scheduler.watchdog_late_ms)
            self.scheduler.add_after_tick(self.service_watchdog.after_tick)

    def _schedule(self, config: RobotConfig) -> Scheduler:
        names = [t.name for t in self.parts.tasks]
        for key in config.tasks:
            if key not in names:
                raise ConfigError("tasks", key, f"a task of the {self.profile} profile: {', '.join(names)}")
        sc = config.scheduler
        try:
            return Scheduler(self.ports.clock, self.parts.tasks, base_tick_hz=sc.base_tick_hz,
                             overrun_policy=sc.overrun_policy, late_policy=sc.late_policy,
                             on_fault=self._task_overrun, on_task_error=self._task_error,
                             on_hook_error=self._hook_error)
        except SchedulerError as exc:
            o = config.tasks.get(exc.task or "")
            if o is not None and o.period_ms is not None:
                raise ConfigError(f"tasks.{exc.task}.period_ms", o.period_ms, str(exc)) from None
            raise ConfigError("scheduler.base_tick_hz", sc.base_tick_hz, str(exc)) from None

    # ---- hooks ---------------------------------------------------------------
    def _set_time(self, tick: int, now_ns: int) -> None:
        self.supervisor.now_s = tick * self.scheduler.tick_ns / 1e9
        # after the scheduler's wait the clock is at or past the tick's deadline; behind it, it has stalled
        behind_ns = now_ns - self.ports.clock.now_ns()
        self._clock_stalled.update(behind_ns > 0, lambda: f"the clock is {behind_ns / 1e6:.3f} ms behind the tick's "
                                   "deadline (stopped or went back): timestamps and watchdogs cannot be trusted")
        if self._overrun_tick:
            quiet = round(self.scheduler.base_tick_hz)  # 1 s without an overrun clears a task's fault
            for name, k in list(self._overrun_tick.items()):
                if tick - k >= quiet:
                    del self._overrun_tick[name]
                    self._overrun[name].update(False)

    def _task_overrun(self, name: str, detail: str) -> None:
        self._overrun_tick[name] = self.scheduler.tick
        self._overrun[name].update(True, detail)

    def _task_error(self, name: str, exc: BaseException) -> None:
        log.exception("task %s raised", name, exc_info=exc)
        self.supervisor.report(f"task-crash:{name}", f"{type(exc).__name__}: {exc}", "safe-stop", source=name)

    def _hook_error(self, name: str, exc: BaseException) -> None:
        """A tick hook (the simulated plant, a recorder) raised: reported, the ticks go on."""
        log.debug("tick hook %s raised", name, exc_info=exc)
        self.supervisor.report(f"tick-hook-failed:{name}", f"{type(exc).__name__}: {exc}", "log", source="scheduler")

    # ---- lifecycle -----------------------------------------------------------
    def start(self) -> None:
        """unconfigured -> inactive -> active."""
        self.lifecycle.configure()
        self.lifecycle.activate()

    def should_stop(self) -> bool:
        return self.stop_signal is not None or self.supervisor.stop_request is not None

    def run(self, duration_s: float | None, on_progress: Callable[[float], None] | None = None,
            extra_stop: Callable[[], bool] | None = None) -> None:
        """Tick until the duration, a signal, or a fault that asks for a safe stop."""
        stop = self.should_stop if extra_stop is None else (lambda: self.should_stop() or extra_stop())
        if self.service is not None and not self._ready_sent:
            # ready = active and about to tick: the watchdog's first window starts with the loop, not before
            self._ready_sent = True
            self.service.notify("READY=1", f"STATUS={self.profile} firmware active")
            if self.service_watchdog is not None:
                self.service_watchdog.restart()
        u0 = thread_usage()
        try:
            self.scheduler.run(duration_s, should_stop=stop, on_progress=on_progress)
        finally:
            u1 = thread_usage()
            if u0 is None or u1 is None or self.thread_usage is None:
                self.thread_usage = None
            else:
                self.thread_usage = self.thread_usage.plus(u1.since(u0))

    def safe_stop(self, reason: str) -> dict[str, Any]:
        """Drive every actuator to its safe state, ticking the scheduler meanwhile."""
        if self.lifecycle.state is State.ACTIVE:
            self.lifecycle.begin_stop()
        if self.service is not None:
            self.service.notify("STOPPING=1", f"STATUS=safe stop: {reason}")
        t0 = self.scheduler.sim_time_s
        for a in self.parts.actuators:
            try:
                a.begin_safe_stop(reason)
            except Exception as exc:
                log.exception("safe stop of %s failed to start", a.name, exc_info=exc)
                self.supervisor.report(f"safe-stop-failed:{a.name}", str(exc), "log", source="firmware")
        timeout = self.config.supervisor.safe_stop_timeout_s
        max_ticks = max(1, round(timeout * self.scheduler.base_tick_hz))
        ticks = 0
        while not all(self._safe(a) for a in self.parts.actuators) and ticks < max_ticks:
            try:
                self.scheduler.step()
            except Exception as exc:
                log.debug("a tick of the safe stop raised", exc_info=exc)
                self.supervisor.report("safe-stop-tick-error", f"{type(exc).__name__}: {exc}", "log", source="firmware")
            ticks += 1
        unsafe = [a.name for a in self.parts.actuators if not self._safe(a)]
        if unsafe:
            self.supervisor.report("safe-stop-timeout", f"not safe after {timeout} s: {', '.join(unsafe)}", "log", source="firmware")
        if self.lifecycle.state is State.STOPPING:
            self.lifecycle.stopped()
        self.stop_result = {"reason": reason, "took_s": round(self.scheduler.sim_time_s - t0, 6),
                            "ticks": ticks, "all_safe": not unsafe}
        log.info("safe stop (%s) took %d ticks; all safe: %s", reason, ticks, not unsafe)
        return self.stop_result

    @staticmethod
    def _safe(a: Any) -> bool:
        try:
            return bool(a.is_safe())
        except Exception:  # noqa: BLE001 - an actuator that cannot tell is not safe
            return False

    def close(self) -> None:
        for closer in reversed(self.parts.closers):
            try:
                closer()
            except Exception as exc:  # noqa: BLE001 - one failing closer must not keep the others from closing
                log.warning("closing failed: %s", exc)
        if self.lifecycle.state in (State.INACTIVE, State.UNCONFIGURED):
            self.lifecycle.finalize()

    # ---- signals -------------------------------------------------------------
    def request_stop(self, signal_name_: str) -> None:
        """A signal asks for a safe stop: the run ends at the next tick and :meth:`safe_stop` follows.

        A signal after the first (a second Ctrl-C, systemd's SIGTERM after a SIGHUP) is
        logged and counted, and changes nothing: the safe stop under way finishes, bounded
        by ``supervisor.safe_stop_timeout_s``; only SIGKILL ends it sooner."""
        if self.stop_signal is None:
            self.stop_signal = signal_name_
            log.warning("%s: stopping safely", signal_name_)
            return
        self.later_signals.append(signal_name_)
        if len(self.later_signals) == 1:
            log.warning("%s while stopping for %s: the safe stop finishes first (at most %g s)", signal_name_,
                        self.stop_signal, self.config.supervisor.safe_stop_timeout_s)

    @contextmanager
    def signals_stop(self) -> Iterator[None]:
        """Every catchable terminating signal (:mod:`firmware_py.stop_signals`) asks for a stop;
        the safe stop runs before exit."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def handler(signum: int, frame: FrameType | None) -> None:
            self.request_stop(signal_name(signum))

        old = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    # ---- reporting -----------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        sch = self.scheduler
        tasks = {}
        for r in sch.reports():
            tasks[r.name] = {
                "period_ms": r.period_s * 1e3, "priority": r.priority, "budget_us": r.budget_us,
                "runs": r.runs, "overruns": r.overruns, "errors": r.errors,
                "run_us_p50": round(r.run_us_p50, 2), "run_us_p99": round(r.run_us_p99, 2),
                "run_us_max": round(r.run_us_max, 2), "late_us_p50": round(r.late_us_p50, 2),
                "late_us_p99": round(r.late_us_p99, 2), "late_us_max": round(r.late_us_max, 2),
            }
        counters = {}
        for rep in self.parts.reporters:
            counters[rep.name] = rep.counters()
        actuators = {}
        for a in self.parts.actuators:
            try:
                actuators[a.name] = a.final_state()
            except Exception as exc:  # noqa: BLE001 - one actuator that cannot report must not lose the summary
                actuators[a.name] = {"error": str(exc)}
        out: dict[str, Any] = {
            "profile": self.profile,
            "ticks": sch.tick,
            "base_tick_hz": sch.base_tick_hz,
            "sim_time_s": round(sch.sim_time_s, 6),
            "wall_time_s": round(sch.wall_s, 6),
            "skipped_ticks": sch.skipped_ticks,
            "tick_late_us_p50": round(sch.tick_lateness_us.quantile(0.5), 2),
            "tick_late_us_p99": round(sch.tick_lateness_us.quantile(0.99), 2),
            "lifecycle": self.lifecycle.state.value,
            "stop": self.stop_result,
            "stop_signal": self.stop_signal,
            "later_signals": list(self.later_signals),
            "tasks": tasks,
            "tick_thread": None if self.thread_usage is None else self.thread_usage.as_dict(),
            "faults": self.supervisor.as_dicts(),
            "active_faults": self.supervisor.active_names(),
            "actuators": actuators,
            "counters": counters,
        }
        if self.service_watchdog is not None:
            out["service_watchdog"] = self.service_watchdog.counters()
        return out
