import sys

from services.evaluator.service import EvaluatorService
from services.runtime import service_main

sys.exit(service_main(EvaluatorService))
