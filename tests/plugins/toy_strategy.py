"""A strategy from outside the package, as a user would write it (README "Extending"): every agent is handed
the same fixed goal; it counts the batches it learned from, keeps that count as its snapshot, and draws a figure
(a text file) at the end. Its config is named by import path, so any process can rebuild it."""

from dataclasses import dataclass

import torch

from torchrl_decimsap.coordination import CoordinationStrategy, StrategyConfig, register_strategy
from torchrl_decimsap.coordination.strategies import no_messages
from torchrl_decimsap.validation import setting


class Fixed(CoordinationStrategy):
    def __init__(self, goal_space, n_agents, goal: int):
        super().__init__(goal_space, n_agents)
        self.goal = goal
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    def assign(self, count, sampler, generator, members=None):
        return no_messages(torch.full((count, self.n_agents), self.goal, dtype=torch.long))

    def update(self, episodes, generator=None):
        self.updates += 1

    def measures(self):
        return {"toy/updates": float(self.updates)}

    def snapshot(self):
        return self.updates.clone()

    def figures(self, snapshots, run_dir, title):
        path = run_dir / "toy.txt"
        path.write_text(" ".join(str(int(s)) for s in snapshots))
        return [path]


@dataclass
class ToyConfig(StrategyConfig):
    strategy: str = "toy_strategy:ToyConfig"
    goal: int = setting(3, ge=0)

    def build(self, goal_space, n_agents, learner=None):
        if self.goal >= goal_space.n_goals:
            raise ValueError(f"toy: goal {self.goal} is not one of the {goal_space.n_goals} goals")
        return Fixed(goal_space, n_agents, self.goal)


register_strategy("toy", Fixed, ToyConfig)
