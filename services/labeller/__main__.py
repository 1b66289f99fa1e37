import sys

from services.labeller.service import LabellerService
from services.runtime import service_main

sys.exit(service_main(LabellerService))
