import sys

from services.runtime import service_main
from services.sim.service import SimService

sys.exit(service_main(SimService))
