import sys

from services.robot.service import RobotService
from services.runtime import service_main

sys.exit(service_main(RobotService))
