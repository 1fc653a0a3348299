"""The achievement contract (issue 34): sizes from specs, any batch shape, bad input refused at construction with
what the contract needs, the positions -> achievement transform, an achievement rule of one's own, outputs on the
env's device, and a goal layer that imports without pymunk."""

import subprocess
import sys
import textwrap

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Binary, Bounded, Categorical, Composite, OneHot, Unbounded
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_decimsap import keys
from torchrl_decimsap.achievement_rules import every_agent_on_goal
from torchrl_decimsap.goals import GoalSpace
from torchrl_decimsap.transforms import GoalConditioning, PositionsToAchievement, goal_env, goal_layer
from torchrl_decimsap.transforms.null_action import NullAction


class TargetsEnv(EnvBase):
    """A user's own env: N agents on a line with L targets at 0, 1, ..., L-1; action k moves an agent to
    position k (k < L) or leaves it (k == L, the "stay" action). Reports the positions, no touches."""

    def __init__(self, batch=(4,), n_agents=2, n_targets=3, signal=False, action="categorical", device="cpu",
                 agent_ends=False):
        super().__init__(batch_size=torch.Size(batch), device=device)
        B, N, L = tuple(batch), n_agents, n_targets
        self.L = L
        group = dict(shape=(*B, N), device=device)
        obs = dict(observation=Unbounded((*B, N, 1), device=device), position=Unbounded((*B, N, 1), device=device))
        if signal is True:
            obs["touches"] = Binary(n=L, shape=(*B, N, L), dtype=torch.bool, device=device)
        elif signal == "float":  # a bad signal: not boolean
            obs["touches"] = Unbounded((*B, N, L), device=device)
        root = {}
        if signal == "flat":  # a bad signal: no agent dimension
            root["bad"] = Binary(n=L, shape=(*B, L), dtype=torch.bool, device=device)
        self.observation_spec = Composite(agents=Composite(**obs, **group), **root, shape=B, device=device)
        spec = {"categorical": Categorical(L + 1, shape=(*B, N), device=device),
                "onehot": OneHot(L + 1, shape=(*B, N, L + 1), device=device),
                "continuous": Bounded(-1.0, 1.0, shape=(*B, N, 1), device=device)}[action]
        self.action_spec = Composite(agents=Composite(action=spec, **group), shape=B, device=device)
        self.reward_spec = Composite(agents=Composite(reward=Unbounded((*B, N, 1), device=device), **group),
                                     shape=B, device=device)
        self.done_spec = Composite(done=Categorical(2, (*B, 1), dtype=torch.bool, device=device),
                                   terminated=Categorical(2, (*B, 1), dtype=torch.bool, device=device),
                                   shape=B, device=device)
        if agent_ends:  # the env's own per-agent ends: an agent that moves to the last target is out
            flag = dict(n=2, shape=(*B, N, 1), dtype=torch.bool, device=device)
            self.done_spec["agents"] = Composite(done=Categorical(**flag), terminated=Categorical(**flag),
                                                 truncated=Categorical(**flag), **group)
        self.signal, self.kind, self.agent_ends = signal, action, agent_ends
        self.pos = torch.full((*B, N, 1), -5.0, device=device)

    def _obs(self):
        agents = {"observation": self.pos.clone(), "position": self.pos.clone()}
        if self.signal is True:
            agents["touches"] = (self.pos == torch.arange(self.L, device=self.device)).bool()
        return agents

    def _ends(self, agents):
        if self.agent_ends:
            out = self.pos == self.L - 1
            agents.update(done=out, terminated=out.clone(), truncated=torch.zeros_like(out))
        return agents

    def _reset(self, td):
        self.pos.fill_(-5.0)
        B = self.batch_size
        return TensorDict({"agents": TensorDict(self._ends(self._obs()), batch_size=(*B, self.pos.shape[-2])),
                           "done": torch.zeros(*B, 1, dtype=torch.bool, device=self.device),
                           "terminated": torch.zeros(*B, 1, dtype=torch.bool, device=self.device)}, B,
                          device=self.device)

    def _step(self, td):
        a = td.get(keys.ACTION)
        if self.kind == "onehot":
            a = a.long().argmax(-1)
        if self.kind != "continuous":
            self.pos = torch.where(a.unsqueeze(-1) < self.L, a.unsqueeze(-1).float(), self.pos)
        B = self.batch_size
        agents = self._obs()
        agents["reward"] = torch.full((*B, self.pos.shape[-2], 1), 7.0, device=self.device)  # the env's own
        self._ends(agents)
        return TensorDict({"agents": TensorDict(agents, batch_size=(*B, self.pos.shape[-2])),
                           "done": torch.zeros(*B, 1, dtype=torch.bool, device=self.device),
                           "terminated": torch.zeros(*B, 1, dtype=torch.bool, device=self.device)}, B,
                          device=self.device)

    def _set_seed(self, seed):
        pass


def positions(env, **kw):
    return TransformedEnv(env, PositionsToAchievement([[0.0], [1.0], [2.0]], positions_key=keys.POSITION,
                                                      radius=0.25, dim=1, **kw))


@pytest.mark.parametrize("batch", [(), (3,), (2, 3)])
def test_any_batch_shape_sizes_from_specs_and_goals_paid(batch):
    env = goal_env(positions(TargetsEnv(batch)), "centralized", goal_set="individual", null_action=3, seed=0)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert td.get(keys.GOAL_INDEX).shape == (*batch, 2)
    goal = td.get(keys.GOAL_INDEX)  # centralized: the same individual goal (target k = goal k) for both agents
    step = td.set(keys.ACTION, goal.clone())  # both agents move onto their goal's target
    out = env.step(step)
    nxt = out.get("next")
    assert torch.allclose(nxt.get(keys.REWARD), torch.full((*batch, 2, 1), 0.5))  # 1/beta, beta 2
    assert nxt.get(keys.AGENT_TERMINATED).all() and nxt.get(keys.DONE).all() and not nxt.get(keys.AGENT_MASK).any()
    assert (nxt.get(("agents", "env_reward")) == 7.0).all(), "the env's own reward is kept"


def test_a_wrong_target_pays_nothing_and_a_user_rule_changes_what_counts():
    env = TransformedEnv(positions(TargetsEnv()), GoalConditioning(GoalSpace(3, goal_set="cooperative"),
                                                                   goals=["110", "110"], null_action=3))
    td = env.reset().set(keys.ACTION, torch.tensor([[0, 1]] * 4))  # agents on targets 0 and 1: pair 110 achieved
    assert (env.step(td).get(("next", keys.REWARD)) == 1).all()
    td = env.reset().set(keys.ACTION, torch.tensor([[0, 0]] * 4))  # both on target 0: not the pair
    assert (env.step(td).get(("next", keys.REWARD)) == 0).all()
    # the user's rule: everyone must gather on the goal's targets; an individual goal "100" now needs both agents
    space = GoalSpace(3, goal_set="individual", rule=every_agent_on_goal)
    env = TransformedEnv(positions(TargetsEnv()), GoalConditioning(space, goals=["100", "100"], null_action=3))
    td = env.reset().set(keys.ACTION, torch.tensor([[0, 3]] * 4))  # one agent on target 0, the other stays away
    assert (env.step(td).get(("next", keys.REWARD)) == 0).all()
    td = env.reset().set(keys.ACTION, torch.tensor([[0, 0]] * 4))  # both on it
    assert (env.step(td).get(("next", keys.REWARD)) == 0.5).all()


def test_the_envs_own_per_agent_ends_are_kept_and_the_goal_ends_added():
    """Agent 0 leaves by the env's own rule (onto the last target) while agent 1 achieves its goal: both are done,
    agent 0 terminated by the env with no reward, agent 1 by its goal; the world ends only when both are."""
    env = TransformedEnv(positions(TargetsEnv(agent_ends=True)), GoalConditioning(GoalSpace(3, goal_set="individual"),
                                                                                goals=["100", "100"], null_action=3))
    check_env_specs(env, seed=0)
    td = env.reset().set(keys.ACTION, torch.tensor([[2, 3]] * 4))  # agent 0 out, agent 1 stays
    nxt = env.step(td).get("next")
    assert nxt.get(keys.AGENT_DONE)[..., 0, 0].all() and not nxt.get(keys.AGENT_DONE)[..., 1, 0].any()
    assert nxt.get(keys.AGENT_MASK).tolist() == [[False, True]] * 4 and not nxt.get(keys.DONE).any()
    assert (nxt.get(keys.REWARD) == 0).all()
    td = nxt.set(keys.ACTION, torch.tensor([[3, 0]] * 4))  # agent 1 onto its goal's target
    nxt = env.step(td).get("next")
    assert nxt.get(keys.AGENT_TERMINATED).all() and nxt.get(keys.DONE).all()
    assert nxt.get(keys.REWARD)[..., 1, 0].eq(0.5).all() and nxt.get(keys.REWARD)[..., 0, 0].eq(0).all()


def test_positions_to_achievement_box_margin_and_targets_from_a_key():
    t = PositionsToAchievement([[0.0, 0.0], [10.0, 0.0]], half_size=[1.0, 1.0], margin=0.5, positions_key="p",
                               group="agents")
    t.n_targets = 2
    td = TensorDict({"agents": TensorDict({}, batch_size=(1, 3)),
                     "p": torch.tensor([[[1.4, 0.0], [1.6, 0.0], [9.0, -1.5]]])}, batch_size=(1,))
    assert t._call(td).get(("agents", "touches")).tolist() == [[[True, False], [False, False], [False, True]]]
    rel = PositionsToAchievement(targets_key="rel", targets_slice=(0, 4), relative=True, radius=1.0)
    rel.n_targets = 2
    td = TensorDict({"agents": TensorDict({}, batch_size=(1, 2)),
                     "rel": torch.tensor([[[0.5, 0.0, 3.0, 0.0], [2.0, 0.0, 0.0, -0.9]]])}, batch_size=(1,))
    assert rel._call(td).get(("agents", "touches")).tolist() == [[[True, False], [False, True]]]


def test_the_env_touches_read_directly_and_one_hot_and_continuous_null_actions():
    env = goal_env(TargetsEnv(signal=True, action="onehot"), "independent", null_action=3, seed=0)
    check_env_specs(env, seed=0)
    n = NullAction(3, env.full_action_spec[keys.ACTION], torch.Size((4, 2)))
    out = n.apply(torch.zeros(4, 2, 4), torch.tensor([[True, False]] * 4))
    assert out[:, 0].argmax(-1).eq(3).all() and out[:, 1].eq(0).all()
    spec = TargetsEnv(action="continuous").full_action_spec[keys.ACTION]
    cont = NullAction(0.25, spec, torch.Size((4, 2)))
    assert cont.apply(torch.ones(4, 2, 1), torch.tensor([[True, False]] * 4))[:, 0].eq(0.25).all()
    assert NullAction(None, spec, torch.Size((4, 2))).apply(torch.ones(4, 2, 1), torch.ones(4, 2, dtype=bool)).eq(1).all()


@pytest.mark.parametrize("case, match", [
    ("no key", r"no achievement key \('agents', 'touches'\).*PositionsToAchievement"),
    ("wrong dtype", r"has shape \(4, 2, 3\) and dtype torch.float32; the contract needs dtype torch.bool"),
    ("wrong shape", r"has shape \(4, 3\).*shape \[\*batch, N, L\] = \[4, 2, L\]"),
    ("L", r"the goal space has 6 targets but the env's achievement key .* has L=3"),
    ("group", r"no agent group 'robots'.*its groups: \['agents'\].*RenameTransform"),
    ("null action", r"null_action=9 is not an action of the env's Categorical\(4\) action spec; allowed: an integer in 0\.\.3"),
    ("continuous null", r"null_action=2\.0 is outside the env's action spec Bounded"),
])
def test_bad_input_is_refused_at_construction_with_what_the_contract_needs(case, match):
    env = TargetsEnv(signal=True)
    kwargs = {}
    if case == "no key":
        env = TargetsEnv()
    elif case == "wrong dtype":
        env = TargetsEnv(signal="float")
    elif case == "wrong shape":
        env = TargetsEnv(signal="flat")
        kwargs["achievement_key"] = "bad"
    elif case == "L":
        kwargs["goal_space"] = GoalSpace(6)
    elif case == "group":
        kwargs["group"] = "robots"
    elif case == "null action":
        kwargs["null_action"] = 9
    elif case == "continuous null":
        env = TargetsEnv(signal=True, action="continuous")
        kwargs["null_action"] = 2.0
    with pytest.raises(ValueError, match=match):
        goal_env(env, "gcg", **kwargs)


def test_every_output_follows_the_envs_device():
    """The goal layer's outputs are on the env's device (here the CPU, the only one this machine has; the CUDA
    smoke test, tests/test_cuda.py, checks a GPU), and its generators and buffers live there too."""
    env = goal_env(positions(TargetsEnv()), "gcg", null_action=3, seed=0)
    td = env.rollout(4, break_when_any_done=False)
    device = env.device
    assert all(v.device == device for v in td.values(True, True))
    coordinator, conditioning = goal_layer(env)
    assert coordinator._rng.device == device and conditioning._rng.device == device
    assert all(b.device == device for b in coordinator.buffers())


def test_the_goal_layer_imports_without_pymunk():
    """pymunk made unimportable: the package, the goal layer, the coordination and the learners import, and
    bring in none of pymunk, pettingzoo or gymnasium beyond what torchrl itself imports; the world does not."""
    code = textwrap.dedent('''
        import importlib.abc, importlib.machinery, sys
        class Refuse(importlib.abc.Loader):
            def create_module(self, spec): return None
            def exec_module(self, module): raise ImportError(module.__name__ + " is made unimportable")
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name.split(".")[0] == "pymunk":
                    return importlib.machinery.ModuleSpec(name, Refuse())
        sys.meta_path.insert(0, Block())
        import torchrl, torchrl.envs, torchrl.objectives, torchrl.collectors
        before = {m.split(".")[0] for m in sys.modules}
        import torchrl_decimsap
        from torchrl_decimsap.transforms import GoalConditioning, GoalCoordinator, PositionsToAchievement, goal_env
        from torchrl_decimsap.coordination import GoalCoordinationGame
        from torchrl_decimsap.learners import PPOLearner, make_actor
        from torchrl_decimsap import measures, samplers, goals, GoalSpace, goal_env
        new = {m.split(".")[0] for m in sys.modules} - before
        assert new == {"torchrl_decimsap"}, new
        try:
            from torchrl_decimsap.envs import LandmarksEnv
        except ImportError as error:
            assert "pymunk is made unimportable" in str(error)
        else:
            raise AssertionError("the world imported without pymunk")
        print("ok")
    ''')
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]
