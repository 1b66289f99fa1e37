import sys

from services.emulator.service import EmulatorService
from services.runtime import service_main

sys.exit(service_main(EmulatorService))
