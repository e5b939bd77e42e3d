"""ehss-gym: a Gymnasium benchmark for learning-based control of electro-hydraulic servo systems."""

from gymnasium.envs.registration import register, registry

from .distributions import DEFAULT_SENSOR_NOISE, TRAINING_ENVS
from .env import EHSSEnv
from .layout import FAILURES
from .params import PlantParams, alpha, theta
from .scenario import DEFAULT_RANGES, Scenario
from .task import set_num_threads
from .vector_env import EHSSVectorEnv

__version__ = "0.1.0"

#: The article's three cases: nominal plant, its disturbance f(t), no sensor noise; episode long enough for
#: the article's metrics over the last two reference periods after the (1 - e^-t) ramp has settled.
PAPER_TASKS = {"Normal": ("normal", 10.0), "Low": ("low", 30.0), "Fast": ("fast", 5.0)}

#: The randomised training distributions first (`ehss_gym.distributions`), then the article's cases.
ENV_IDS = list(TRAINING_ENVS) + [f"ehss_gym/EHSS-Paper-{case}-v0" for case in PAPER_TASKS]

#: The residual task (`agents.tasks.residual`): an agent's correction on top of a base controller, on any plant task
#: above (kwarg `task`).
RESIDUAL_ENV_ID = "ehss_gym/EHSS-Residual-v0"

#: The gain-scheduling task (`agents.tasks.gain_schedule`): an agent's multipliers on ESO-ARISE's gains, on any plant
#: task above (kwarg `task`).
GAIN_SCHEDULE_ENV_ID = "ehss_gym/EHSS-GainSchedule-v0"


def _register() -> None:
    if ENV_IDS[0] in registry:
        return
    for env_id, kwargs in TRAINING_ENVS.items():
        register(id=env_id, entry_point="ehss_gym.env:EHSSEnv",
                 vector_entry_point="ehss_gym.vector_env:EHSSVectorEnv", kwargs=kwargs)
    for case, (trajectory, duration) in PAPER_TASKS.items():
        register(id=f"ehss_gym/EHSS-Paper-{case}-v0", entry_point="ehss_gym.env:EHSSEnv",
                 vector_entry_point="ehss_gym.vector_env:EHSSVectorEnv",
                 kwargs={"trajectory": trajectory, "force": "paper", "randomize": False, "duration": duration})
    register(id=RESIDUAL_ENV_ID, entry_point="agents.tasks.residual:ResidualEnv",
             vector_entry_point="agents.tasks.residual:ResidualVectorEnv")
    register(id=GAIN_SCHEDULE_ENV_ID, entry_point="agents.tasks.gain_schedule:GainScheduleEnv",
             vector_entry_point="agents.tasks.gain_schedule:GainScheduleVectorEnv")


_register()

__all__ = ["DEFAULT_RANGES", "DEFAULT_SENSOR_NOISE", "ENV_IDS", "EHSSEnv", "EHSSVectorEnv", "FAILURES",
           "GAIN_SCHEDULE_ENV_ID", "PAPER_TASKS", "PlantParams", "RESIDUAL_ENV_ID", "Scenario", "TRAINING_ENVS",
           "__version__", "alpha", "set_num_threads", "theta"]
