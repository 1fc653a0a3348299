"""Learners (SPEC.md section 5): per-agent actor/critic networks and PPO from TorchRL's losses."""

from .models import add_critic_inputs, critic_input_module, make_actor, make_critic
from .recurrent import recurrent_primers
from .ppo import PPOLearner

__all__ = ["PPOLearner", "add_critic_inputs", "critic_input_module", "make_actor", "make_critic", "recurrent_primers"]
