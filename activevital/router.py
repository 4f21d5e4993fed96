"""``activevital router``: the robot's Zenoh router, as a Python session in router mode.

Every process on the robot connects to it on loopback; a second computer connects to its external
endpoint (TLS in production, see ``deploy/``). It declares a liveliness token and a status
queryable like every service.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

from activevital.common.bus import DEFAULT_ENDPOINT, BusSettings
from activevital.common.service import ServiceContext, run_service


class RouterSettings(BaseModel):
    """Settings of the router: a bus in router mode listening on ``bus.listen``."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(
        default_factory=lambda: BusSettings(mode="router", connect=[], listen=[DEFAULT_ENDPOINT])
    )

    @model_validator(mode="after")
    def _router_mode(self) -> RouterSettings:
        # `--connect` given to a router means "listen there": the one endpoint every process shares.
        listen = self.bus.listen or self.bus.connect or [DEFAULT_ENDPOINT]
        self.bus = self.bus.model_copy(update={"mode": "router", "listen": listen, "connect": []})
        return self


def main(settings: RouterSettings) -> int:
    """Run the router until SIGINT/SIGTERM."""

    def body(ctx: ServiceContext) -> None:
        ctx.detail["listen"] = ",".join(settings.bus.listen)
        ctx.stop.wait()

    return run_service("router", settings.bus, body)
