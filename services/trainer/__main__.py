import sys

from services.runtime import service_main
from services.trainer.service import TrainerService

sys.exit(service_main(TrainerService))
