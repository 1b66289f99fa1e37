"""TD3+BC (Fujimoto & Gu 2021), following CORL's td3_bc.py.

Networks: a deterministic tanh actor and two critics, each with its own
encoder by default (CORL's critics are independent; ``shared_critic_encoder``
gives the reference-IQL layout), plus Polyak targets of all three.

One update:
  * critics: MSE to r + gamma (1-d) min Q_target(s', clip(pi_target(s') + clip(N(0, 0.2), +-0.5)));
  * every ``policy_freq`` updates, with the critics already stepped:
    actor loss -lambda mean Q1(s, pi(s)) + MSE(pi(s), a), lambda = alpha / mean|Q1|
    (lambda detached), then Polyak updates of the critic and actor targets.
Noise and clip are in units of the half-range of each action dimension (CORL
multiplies them by max_action; the holonomic box has half-range 1).
"""
from __future__ import annotations

import copy

import torch
import torch.nn.functional as F

from adapters.learning.offline_rl.agent import OfflineAgent, optimizer_step, soft_update, tensor_stats, with_device
from adapters.learning.offline_rl.buffer import Batch
from adapters.learning.offline_rl.config import TD3BCConfig
from adapters.learning.offline_rl.networks import DeterministicActor, TwinQ


def td3bc_lambda(q: torch.Tensor, alpha: float) -> torch.Tensor:
    """alpha / mean|Q|, detached: the Q term's weight so its scale matches the BC term's."""
    return alpha / q.abs().mean().detach()


class TD3BC(OfflineAgent):
    algo = "td3bc"
    config_cls = TD3BCConfig
    q_stat = "q1_mean"

    def __init__(self, cfg: TD3BCConfig | None = None, device: str | None = None) -> None:
        cfg = with_device(cfg or TD3BCConfig(), device)
        super().__init__(cfg)
        a_dim = cfg.action_dim
        with self._init_rng():
            self.actor = DeterministicActor(self._encoder(), a_dim, cfg.hidden, cfg.hidden_layers).to(self.device)
            self.qf = TwinQ(self._encoder, a_dim, cfg.hidden, cfg.hidden_layers,
                            shared_encoder=cfg.shared_critic_encoder, layer_norm=cfg.critic_layer_norm).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.q_target = copy.deepcopy(self.qf).requires_grad_(False)
        self.actor_opt = self._adam(self.actor, cfg.actor_lr)
        self.q_opt = self._adam(self.qf, cfg.critic_lr)  # one Adam over both critics == CORL's two
        self._parts.update(actor=self.actor, actor_target=self.actor_target, qf=self.qf, q_target=self.q_target,
                           actor_opt=self.actor_opt, q_opt=self.q_opt)

    # ------------------------------------------------------------------ update
    def update(self, batch: Batch) -> dict[str, float]:
        cfg = self.cfg
        self.total_it += 1
        obs, act, rew, next_obs, done = self._prep(batch)

        # -- critics ---------------------------------------------------------
        with torch.no_grad():
            noise = torch.randn(act.shape, generator=self.generator, device=self.device) * cfg.policy_noise
            next_act = (self.actor_target(next_obs) + noise.clamp(-cfg.noise_clip, cfg.noise_clip)).clamp(-1.0, 1.0)
            target_q = rew + (1.0 - done) * cfg.gamma * self.q_target(next_obs, next_act)
        q1, q2 = self.qf.both(obs, act)
        critic_loss = F.mse_loss(q1, target_q) + F.mse_loss(q2, target_q)
        optimizer_step(self.q_opt, critic_loss)
        stats = {"critic_loss": critic_loss, "q1_mean": q1.mean(), "target_q_mean": target_q.mean()}

        # -- delayed actor and targets --------------------------------------
        if self.total_it % cfg.policy_freq == 0:
            pi = self.actor(self._actor_obs(batch, obs))  # the robot's view, when the batch has one
            # Q1 of the *updated* critic; its encoder needs no gradient (the
            # actor's gradient enters through the action), so run it without.
            with torch.no_grad():
                z1 = self.qf.encoders[0](obs)
            q = self.qf.q1(z1, pi)
            lmbda = td3bc_lambda(q, cfg.alpha)
            actor_loss = -lmbda * q.mean() + F.mse_loss(pi, act)
            optimizer_step(self.actor_opt, actor_loss)  # the Q1-head grads it leaves are cleared by the next critic step
            soft_update(self.q_target, self.qf, cfg.tau)
            soft_update(self.actor_target, self.actor, cfg.tau)
            stats.update(actor_loss=actor_loss, lmbda=lmbda, bc_mse=F.mse_loss(pi.detach(), act))
        return tensor_stats(stats)

    # --------------------------------------------------------------------- act
    def _act_unit(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        # The policy is deterministic; `deterministic` is accepted for a uniform API.
        return self.actor(obs)
