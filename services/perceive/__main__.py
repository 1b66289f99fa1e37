import sys

from services.perceive.service import PerceiveService
from services.runtime import service_main

sys.exit(service_main(PerceiveService))
