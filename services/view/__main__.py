import sys

from services.runtime import service_main
from services.view.service import ViewService

sys.exit(service_main(ViewService))
