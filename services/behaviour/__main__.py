import sys

from services.behaviour.service import BehaviourService
from services.runtime import service_main

sys.exit(service_main(BehaviourService))
