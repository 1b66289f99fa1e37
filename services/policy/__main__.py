"""Policy service: runs a trained policy (or the goal heuristic) on live states at the policy rate."""
import sys

from services.policy.service import PolicyService
from services.runtime import service_main

sys.exit(service_main(PolicyService))
