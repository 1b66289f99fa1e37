import sys

from services.recorder.recorder import RecorderService
from services.runtime import service_main

sys.exit(service_main(RecorderService))
