"""Conservative Q-Learning (Kumar et al. 2020) on SAC, following CORL's cql.py.

Networks: a tanh-Gaussian actor and two critics. CORL's critics are
independent, so by default each has its own encoder here too
(``shared_critic_encoder`` switches to the reference-IQL layout).

One update, in CORL's order (everything is computed first, then the steps:
alpha, actor, critics, targets):
  * actor loss: alpha log pi(a~|s) - min Q(s, a~)   (BC loss for the first bc_steps);
  * alpha loss: -log_alpha (log pi + target_entropy), target_entropy = -|A|;
  * critic loss: SAC TD error to r + gamma (1-d) min Q_target(s', a'~pi(s'))
    plus cql_alpha * (logsumexp over sampled actions - Q(s, a_data)), where the
    sampled actions are 10 uniform, 10 from pi(.|s) and 10 from pi(.|s'),
    importance-weighted by their densities.

Exact shortcuts (same values and gradients as CORL, fewer FLOPs):
  * each encoder runs once per state: the critic heads take (B, n, A)
    actions against one (B, Z) code, so CQL's 31 Q evaluations per state cost
    one encoder pass and one batched head pass;
  * pi(.|s) for the CQL term reuses the actor's forward of the policy loss
    (detached), as CORL evaluates it before any parameter changes;
  * the policy loss reads the critic codes detached: its gradient reaches the
    actor only through the action, and the critic gradients it leaves are
    cleared before the critic step, as in CORL.
"""
from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F

from adapters.learning.offline_rl.agent import OfflineAgent, make_adam, optimizer_step, soft_update, tensor_stats, with_device
from adapters.learning.offline_rl.buffer import Batch
from adapters.learning.offline_rl.config import CQLConfig
from adapters.learning.offline_rl.networks import TanhGaussianActor, TwinQ


# ============================================================================
# The conservative penalty (module level so tests can call it directly)
# ============================================================================
def cql_logsumexp(q_rand: torch.Tensor, q_next: torch.Tensor, q_curr: torch.Tensor, q_data: torch.Tensor,
                  next_logp: torch.Tensor, curr_logp: torch.Tensor, action_dim: int,
                  importance_sample: bool = True, temp: float = 1.0) -> torch.Tensor:
    """temp * logsumexp(Q(s, a_i) / temp) over the sampled actions, per state: (B,).

    With importance sampling each Q is divided by the density its action was
    drawn from (uniform on [-1,1]^A: 0.5^A; policy: pi), i.e. log-density
    subtracted, estimating log of the integral of exp Q over the action box.
    """
    if importance_sample:
        log_uniform = action_dim * math.log(0.5)
        cat = torch.cat([q_rand - log_uniform, q_next - next_logp, q_curr - curr_logp], dim=1)
    else:
        cat = torch.cat([q_rand, q_data.unsqueeze(1), q_next, q_curr], dim=1)
    return torch.logsumexp(cat / temp, dim=1) * temp


# ============================================================================
# Agent
# ============================================================================
class CQL(OfflineAgent):
    algo = "cql"
    config_cls = CQLConfig
    q_stat = "average_qf1"

    def __init__(self, cfg: CQLConfig | None = None, device: str | None = None) -> None:
        cfg = with_device(cfg or CQLConfig(), device)
        super().__init__(cfg)
        a_dim = cfg.action_dim
        with self._init_rng():
            self.actor = TanhGaussianActor(self._encoder(), a_dim, cfg.hidden, cfg.actor_hidden_layers,
                                           cfg.log_std_multiplier, cfg.log_std_offset).to(self.device)
            self.qf = TwinQ(self._encoder, a_dim, cfg.hidden, cfg.q_hidden_layers,
                            shared_encoder=cfg.shared_critic_encoder, layer_norm=cfg.critic_layer_norm)
            if cfg.orthogonal_init:
                self.qf.q1.init_orthogonal()
                self.qf.q2.init_orthogonal()
            self.qf.to(self.device)
        self.q_target = copy.deepcopy(self.qf).requires_grad_(False)
        self.target_entropy = -float(a_dim) if cfg.target_entropy is None else float(cfg.target_entropy)

        self.log_alpha = torch.zeros((), device=self.device, requires_grad=True)
        self.log_alpha_prime = torch.ones((), device=self.device, requires_grad=True)
        self.actor_opt = self._adam(self.actor, cfg.policy_lr)
        self.q_opt = self._adam(self.qf, cfg.qf_lr)  # one Adam over both critics == CORL's two (Adam is per-parameter)
        self.alpha_opt = make_adam([self.log_alpha], cfg.policy_lr, cfg.fused_adam)
        self.alpha_prime_opt = make_adam([self.log_alpha_prime], cfg.qf_lr, cfg.fused_adam)
        self._parts.update(actor=self.actor, qf=self.qf, q_target=self.q_target, actor_opt=self.actor_opt,
                           q_opt=self.q_opt, alpha_opt=self.alpha_opt, alpha_prime_opt=self.alpha_prime_opt,
                           scalars=_Scalars(self))

    # ------------------------------------------------------------------ update
    def update(self, batch: Batch) -> dict[str, float]:
        cfg = self.cfg
        n = cfg.cql_n_actions
        self.total_it += 1
        obs, act, rew, next_obs, done = self._prep(batch)
        gen = self.generator

        # -- actor forward on s (policy loss, alpha loss, CQL "current" actions)
        mean, log_std = self.actor.dist_params(self._actor_obs(batch, obs))  # the robot's view, when the batch has one
        new_act, log_pi = self.actor.sample(mean, log_std, gen)
        if cfg.use_automatic_entropy_tuning:
            alpha_loss = -(self.log_alpha * (log_pi.detach() + self.target_entropy)).mean()
            alpha = self.log_alpha.detach().exp() * cfg.alpha_multiplier
        else:
            alpha_loss = torch.zeros((), device=self.device)
            alpha = torch.tensor(cfg.alpha_multiplier, device=self.device)

        z1, z2 = self.qf.encode(obs)
        if self.total_it <= cfg.bc_steps:
            bc_logp = self.actor.log_prob_of(act, mean, log_std)
            policy_loss = (alpha * log_pi - bc_logp).mean()
        else:
            q_new = torch.min(*self.qf.heads(z1.detach(), z2.detach(), new_act))
            policy_loss = (alpha * log_pi - q_new).mean()

        # -- sampled actions for the target and the penalty --------------
        with torch.no_grad():
            next_mean, next_log_std = self.actor.dist_params(next_obs)
            n_target = n if cfg.cql_max_target_backup else 1
            next_all, next_all_logp = self.actor.sample(next_mean, next_log_std, gen, n_target + n)
            cql_next, cql_next_logp = next_all[:, n_target:], next_all_logp[:, n_target:]
            cql_curr, cql_curr_logp = self.actor.sample(mean.detach(), log_std.detach(), gen, n)
            cql_rand = torch.rand((act.shape[0], n, act.shape[1]), generator=gen, device=self.device) * 2 - 1

            # -- TD target ---------------------------------------------------
            tz1, tz2 = self.q_target.encode(next_obs)
            tq = torch.min(*self.q_target.heads(tz1, tz2, next_all[:, :n_target]))  # (B, n_target)
            t_logp = next_all_logp[:, :n_target]
            if cfg.cql_max_target_backup:
                tq, idx = tq.max(dim=1)
                t_logp = t_logp.gather(1, idx.unsqueeze(1)).squeeze(1)
            else:
                tq, t_logp = tq[:, 0], t_logp[:, 0]
            if cfg.backup_entropy:
                tq = tq - alpha * t_logp
            td_target = rew + (1.0 - done) * cfg.gamma * tq

        # -- critics on data + 3n sampled actions, one head pass each -------
        all_act = torch.cat([act.unsqueeze(1), cql_rand, cql_next, cql_curr], dim=1)  # (B, 1 + 3n, A)
        q1_all, q2_all = self.qf.heads(z1, z2, all_act)
        q1_pred, q2_pred = q1_all[:, 0], q2_all[:, 0]
        qf1_loss = F.mse_loss(q1_pred, td_target)
        qf2_loss = F.mse_loss(q2_pred, td_target)

        def split(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
            return q[:, 1:1 + n], q[:, 1 + n:1 + 2 * n], q[:, 1 + 2 * n:]

        diffs = []
        for q_all, q_pred in ((q1_all, q1_pred), (q2_all, q2_pred)):
            q_rand, q_next, q_curr = split(q_all)
            ood = cql_logsumexp(q_rand, q_next, q_curr, q_pred, cql_next_logp, cql_curr_logp, act.shape[1],
                                cfg.cql_importance_sample, cfg.cql_temp)
            diffs.append(torch.clamp(ood - q_pred, cfg.cql_clip_diff_min, cfg.cql_clip_diff_max).mean())

        if cfg.cql_lagrange:
            alpha_prime = torch.clamp(self.log_alpha_prime.exp(), 0.0, 1e6)
            gaps = [(d.detach() - cfg.cql_target_action_gap) for d in diffs]
            alpha_prime_loss = -alpha_prime * cfg.cql_alpha * (gaps[0] + gaps[1]) * 0.5
            alpha_prime = alpha_prime.detach()
            penalties = [alpha_prime * cfg.cql_alpha * (d - cfg.cql_target_action_gap) for d in diffs]
        else:
            alpha_prime_loss = torch.zeros((), device=self.device)
            alpha_prime = torch.zeros((), device=self.device)
            penalties = [cfg.cql_alpha * d for d in diffs]
        qf_loss = qf1_loss + qf2_loss + penalties[0] + penalties[1]

        # -- steps: alpha, actor, critics (CORL's order), then targets ------
        if cfg.use_automatic_entropy_tuning:
            optimizer_step(self.alpha_opt, alpha_loss)
        optimizer_step(self.actor_opt, policy_loss)
        if cfg.cql_lagrange:
            optimizer_step(self.alpha_prime_opt, alpha_prime_loss)
        optimizer_step(self.q_opt, qf_loss)  # zero_grad first: drops what the policy loss left on the heads
        if self.total_it % cfg.target_update_period == 0:
            soft_update(self.q_target, self.qf, cfg.tau)

        return tensor_stats({
            "policy_loss": policy_loss, "alpha_loss": alpha_loss, "alpha": alpha, "log_pi": log_pi.mean(),
            "qf1_loss": qf1_loss, "qf2_loss": qf2_loss, "cql_qf1_diff": diffs[0], "cql_qf2_diff": diffs[1],
            "average_qf1": q1_pred.mean(), "average_target_q": tq.mean(),
            "cql_q1_rand": split(q1_all)[0].mean(), "alpha_prime": alpha_prime, "alpha_prime_loss": alpha_prime_loss,
        })

    # --------------------------------------------------------------------- act
    def _act_unit(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        mean, log_std = self.actor.dist_params(obs)
        if deterministic:
            return torch.tanh(mean)
        return self.actor.sample(mean, log_std, self.generator)[0]


class _Scalars:
    """Adapter so the two learnable temperatures go through the agent's state_dict like the modules."""

    def __init__(self, agent: CQL) -> None:
        self.agent = agent

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"log_alpha": self.agent.log_alpha.detach().clone(),
                "log_alpha_prime": self.agent.log_alpha_prime.detach().clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        with torch.no_grad():
            self.agent.log_alpha.copy_(state["log_alpha"])
            self.agent.log_alpha_prime.copy_(state["log_alpha_prime"])
