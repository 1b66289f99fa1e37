import sys

from services.reward_learner.service import RewardLearnerService
from services.runtime import service_main

sys.exit(service_main(RewardLearnerService))
