"""The result of one doctor check."""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

Status = Literal["ok", "warn", "fail"]


@dataclass(frozen=True, slots=True)
class Check:
    kind: str  # can, serial, pwm, adc, host, config
    port: str  # the profile's port name, or what a host check is about
    status: Status
    detail: str
    fix: str = ""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def line(self) -> str:
        head = f"{self.status.upper():<4} {self.kind} {self.port}: {self.detail}"
        return head if not self.fix else f"{head}\n     fix: {self.fix}"
