import sys

from services.relabel.service import RelabelService
from services.runtime import service_main

sys.exit(service_main(RelabelService))
