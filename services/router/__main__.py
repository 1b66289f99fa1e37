import sys

from services.router.service import RouterService
from services.runtime import service_main

sys.exit(service_main(RouterService))
