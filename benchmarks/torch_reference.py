"""The PyTorch eager loop a user would write from the paper's pseudo-code (Algorithm 4:
backward REINFORCE with baseline): one forward, backward and Adam step per timestep.

It is the peer reference of the benchmarks: same networks (2x128 ReLU MLPs), the same initial
weights when given them, Adam, gamma, and discounted returns computed the same way.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn


def mlp(in_dim: int, hidden, out: int) -> nn.Sequential:
    layers, d = [], in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(nn.Linear(d, out))
    return nn.Sequential(*layers)


def load_flax_params(net: nn.Sequential, flax_params) -> None:
    """Copy a Flax MLP's weights (Dense_i kernel (in, out), bias) into the torch Linear layers."""
    linears = [m for m in net if isinstance(m, nn.Linear)]
    with torch.no_grad():
        for i, lin in enumerate(linears):
            layer = flax_params["params"][f"Dense_{i}"]
            lin.weight.copy_(torch.tensor(np.asarray(layer["kernel"]).T))
            lin.bias.copy_(torch.tensor(np.asarray(layer["bias"])))


def discounted_returns(rewards, gamma: float) -> list[float]:
    g, out = 0.0, []
    for r in reversed(rewards):
        g = r + gamma * g
        out.append(g)
    return out[::-1]


class Agent:
    def __init__(self, obs_dim, n_actions, hidden=(128, 128), lr=1e-4, gamma=0.99):
        self.policy, self.value = mlp(obs_dim, hidden, n_actions), mlp(obs_dim, hidden, 1)
        self.opt_pi = torch.optim.Adam(self.policy.parameters(), lr=lr)
        self.opt_v = torch.optim.Adam(self.value.parameters(), lr=lr)
        self.gamma = gamma

    def act(self, obs) -> int:
        with torch.no_grad():
            logits = self.policy(torch.as_tensor(obs, dtype=torch.float32))
        return int(torch.distributions.Categorical(logits=logits).sample())

    def train_episode(self, states, actions, rewards) -> int:
        """Backward per-step updates: t = T-1 .. 0, re-evaluating both nets at every step."""
        returns = discounted_returns(rewards, self.gamma)
        for t in reversed(range(len(rewards))):
            s = torch.as_tensor(states[t], dtype=torch.float32)
            v = self.value(s)[0]
            delta = returns[t] - v
            logp = torch.log_softmax(self.policy(s), dim=-1)[actions[t]]
            loss = -delta.detach() * logp + 0.5 * delta**2
            self.opt_pi.zero_grad()
            self.opt_v.zero_grad()
            loss.backward()
            self.opt_pi.step()
            self.opt_v.step()
        return len(rewards)


def train(env_id: str, seed: int, episodes: int, lr: float = 1e-4) -> dict:
    """One seed of backward REINFORCE-with-baseline on a Gymnasium env; returns its throughput."""
    import gymnasium as gym

    torch.manual_seed(seed)
    env = gym.make(env_id)
    agent = Agent(env.observation_space.shape[0], env.action_space.n, lr=lr)
    steps, t0 = 0, time.perf_counter()
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        states, actions, rewards, done = [], [], [], False
        while not done:
            a = agent.act(obs)
            nxt, r, term, trunc, _ = env.step(a)
            states.append(obs)
            actions.append(a)
            rewards.append(float(r))
            obs, done = nxt, term or trunc
        steps += agent.train_episode(states, actions, rewards)
    env.close()
    return {"env_steps": steps, "seconds": time.perf_counter() - t0}
