"""Gymnasium environments: ``LooseSoilRover-v0`` (:class:`LooseSoilRoverEnv`)
and its tasks (:mod:`mjsoil.envs.tasks`)."""
from .rover_env import RANDOMIZE_KEYS, LooseSoilRoverEnv, StepTimings
from .tasks import REWARD_TERMS, TASKS, TaskSpec

__all__ = ["LooseSoilRoverEnv", "StepTimings", "RANDOMIZE_KEYS", "REWARD_TERMS", "TASKS",
           "TaskSpec", "ENV_ID"]

ENV_ID = "LooseSoilRover-v0"
