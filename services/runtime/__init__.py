"""Service runtime shared by every service."""
from services.runtime.config import ConfigError, ServiceConfig, build_config, opt
from services.runtime.service import Service, service_main

__all__ = ["ConfigError", "ServiceConfig", "build_config", "opt", "Service", "service_main"]
