import sys

from services.leg_tracker.service import LegTrackerService
from services.runtime import service_main

sys.exit(service_main(LegTrackerService))
