"""The MFC fish (seed 001): TI F28069 task set.

Task table (priority 0 runs first in a tick):

==============  =======  ========  ======  =====================================
task            period   priority  budget  does
==============  =======  ========  ======  =====================================
supervisor      10 ms    200       200 us  watchdogs, faults
==============  =======  ========  ======  =====================================
"""
from __future__ import annotations

from firmware_py.profiles.common import BuildContext, Parts, task
from firmware_py.tasks.supervisor_task import SupervisorTask


def build(ctx: BuildContext) -> Parts:
    parts = Parts()
    sup = SupervisorTask(ctx.topics, ctx.supervisor)
    parts.objects["supervisor"] = sup
    parts.tasks.append(task(ctx, "supervisor", sup.run, period_ms=10, priority=200, budget_us=200))
    return parts
