"""Implicit Q-Learning (Kostrikov et al. 2021), following CORL's iql.py and
the SPLC reference (crowd_nav/offline/iql.py).

Networks (each with its own encoder, as in the reference): a Gaussian actor,
a twin-Q critic whose two heads share one encoder, and V. Q_target is a
Polyak copy of the critic, encoder included.

One update, in the reference's order:
  1. V(s') under no_grad, with V *before* this step's V update (CORL does this);
  2. V: expectile regression of V(s) on min Q_target(s, a);
  3. Q: MSE of both heads to r + gamma (1 - d) V(s'), then Polyak Q_target;
  4. actor: advantage-weighted log-likelihood of the dataset action, with
     A = min Q_target(s, a) - V(s) from step 2 (V before its update), and
     the cosine learning-rate schedule stepped. With a batch's ``actor_obs``
     (the robot's view) the likelihood is of the action given that view,
     while the advantage stays the critics' on ``obs``.
All three losses come from the parameters before this update, so one backward
pass over their sum serves the three optimizers (``IQLConfig.one_backward``).
"""
from __future__ import annotations

import copy

import torch
import torch.nn.functional as F

from adapters.learning.offline_rl.agent import OfflineAgent, optimizer_step, soft_update, tensor_stats, with_device
from adapters.learning.offline_rl.buffer import Batch
from adapters.learning.offline_rl.config import IQLConfig
from adapters.learning.offline_rl.networks import GaussianActor, TwinQ, ValueNet


# ============================================================================
# Losses (module level so tests can check them on hand-computed values)
# ============================================================================
def expectile_loss(u: torch.Tensor, expectile: float) -> torch.Tensor:
    """mean(|expectile - 1(u < 0)| u^2), u = Q - V: V is pushed up toward the expectile of Q."""
    weight = torch.where(u < 0, 1.0 - expectile, expectile)
    return (weight * u.square()).mean()


def advantage_weights(adv: torch.Tensor, beta: float, max_weight: float) -> torch.Tensor:
    """exp(beta * A) clipped at max_weight; no gradient flows into the critics."""
    return torch.exp(beta * adv.detach()).clamp(max=max_weight)


# ============================================================================
# Agent
# ============================================================================
class IQL(OfflineAgent):
    algo = "iql"
    config_cls = IQLConfig
    q_stat = "q_mean"

    def __init__(self, cfg: IQLConfig | None = None, device: str | None = None) -> None:
        cfg = with_device(cfg or IQLConfig(), device)
        super().__init__(cfg)
        a_dim = cfg.action_dim
        with self._init_rng():
            self.actor = GaussianActor(self._encoder(), a_dim, cfg.hidden, cfg.hidden_layers,
                                       cfg.log_std_min, cfg.log_std_max).to(self.device)
            self.qf = TwinQ(self._encoder, a_dim, cfg.hidden, cfg.hidden_layers,
                            shared_encoder=cfg.shared_critic_encoder, layer_norm=cfg.critic_layer_norm).to(self.device)
            self.vf = ValueNet(self._encoder(), cfg.hidden, cfg.hidden_layers).to(self.device)
        self.q_target = copy.deepcopy(self.qf).requires_grad_(False)

        self.actor_opt = self._adam(self.actor, cfg.actor_lr)
        self.q_opt = self._adam(self.qf, cfg.qf_lr)
        self.v_opt = self._adam(self.vf, cfg.vf_lr)
        # CORL always builds the schedule; with actor_cosine off T_max is huge, i.e. a constant rate.
        self.actor_sched = torch.optim.lr_scheduler.CosineAnnealingLR(
            self.actor_opt, T_max=cfg.max_steps if cfg.actor_cosine else 2 ** 62)
        self._parts.update(actor=self.actor, qf=self.qf, q_target=self.q_target, vf=self.vf,
                           actor_opt=self.actor_opt, q_opt=self.q_opt, v_opt=self.v_opt,
                           actor_sched=self.actor_sched)

    # ------------------------------------------------------------------ update
    def update(self, batch: Batch) -> dict[str, float]:
        cfg = self.cfg
        self.total_it += 1
        obs, act, rew, next_obs, done = self._prep(batch)

        with torch.no_grad():
            next_v = self.vf(next_obs)
            target_q = self.q_target(obs, act)

        # -- V: expectile regression -------------------------------------
        v = self.vf(obs)
        adv = target_q - v
        v_loss = expectile_loss(adv, cfg.expectile)

        # -- Q: TD regression on V(s') ------------------------------------
        targets = rew + (1.0 - done) * cfg.gamma * next_v
        q1, q2 = self.qf.both(obs, act)
        q_loss = (F.mse_loss(q1, targets) + F.mse_loss(q2, targets)) / 2

        # -- actor: advantage-weighted regression -------------------------
        weights = advantage_weights(adv, cfg.beta, cfg.exp_adv_max)
        actor_loss = -(weights * self.actor.log_prob(self._actor_obs(batch, obs), act)).mean()

        if cfg.one_backward:
            # Each loss reaches only its own network's parameters (the targets and the advantage
            # weights are detached) and all three were computed before any step, so one backward
            # pass over their sum gives every network the gradient CORL's three passes give it.
            for opt in (self.v_opt, self.q_opt, self.actor_opt):
                opt.zero_grad(set_to_none=True)
            (v_loss + q_loss + actor_loss).backward()
            self.v_opt.step()
            self.q_opt.step()
            self.actor_opt.step()
        else:
            optimizer_step(self.v_opt, v_loss)
            optimizer_step(self.q_opt, q_loss)
            optimizer_step(self.actor_opt, actor_loss)
        soft_update(self.q_target, self.qf, cfg.tau)
        self.actor_sched.step()

        return tensor_stats({"value_loss": v_loss, "q_loss": q_loss, "actor_loss": actor_loss,
                             "v_mean": v.mean(), "q_mean": q1.mean(), "adv_mean": adv.mean(),
                             "weight_mean": weights.mean()})

    # --------------------------------------------------------------------- act
    def _act_unit(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        mean = self.actor.mean(obs)  # tanh output, already in [-1, 1]
        if deterministic:
            return mean
        std = torch.exp(self.actor.clamped_log_std())
        noise = torch.randn(mean.shape, generator=self.generator, device=mean.device)
        return (mean + std * noise).clamp(-1.0, 1.0)
