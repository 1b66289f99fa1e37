"""Actuation service: the safety governor between the policy and the robot's cmd_vel."""
import sys

from services.actuation.service import ActuationService
from services.runtime import service_main

sys.exit(service_main(ActuationService))
