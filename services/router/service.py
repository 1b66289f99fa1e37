"""The router service: holds a router-mode session open and reports its links."""
from __future__ import annotations

from services.runtime import Service, ServiceConfig


class RouterService(Service[ServiceConfig]):
    """Zenoh router for multi-machine and secured deployments."""

    kind = "router"
    Config = ServiceConfig

    def setup(self) -> None:
        if self.bus.config.mode != "router":
            self.log.warning("started with bus mode %r; a router needs mode = \"router\"", self.bus.config.mode)

    def detail(self) -> dict[str, float]:
        return {"links": float(len(self.bus.peers()))}
