"""IQL, CQL and TD3+BC: learning on a bandit, bounds, determinism, checkpoints, loss pieces."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from adapters.learning.offline_rl.checkpoint import load_checkpoint, save_checkpoint
from adapters.learning.offline_rl.config import action_bounds
from adapters.learning.offline_rl.cql import cql_logsumexp
from adapters.learning.offline_rl.iql import advantage_weights, expectile_loss
from adapters.learning.offline_rl.synthetic import TINY, TRAINING_BEARING, bandit_dataset, random_dataset, synthetic_input
from adapters.learning.offline_rl.td3bc import td3bc_lambda
from adapters.learning.offline_rl.registry import make_agent, make_buffer, make_config
from adapters.learning.offline_rl.train import BestPolicy, train

pytestmark = [pytest.mark.training, pytest.mark.torch_threads(2)]
ALGOS = ["iql", "cql", "td3bc"]
# Learning rates raised from CORL's so a few hundred updates show the trend. CQL also
# scales the reward: its entropy bonus and conservative penalty do not scale with it,
# and at reward differences below 1 they flatten Q for far more than 300 updates.
FAST = {"iql": dict(actor_lr=3e-3, qf_lr=3e-3, vf_lr=3e-3),
        "cql": dict(policy_lr=3e-3, qf_lr=3e-3, reward_scale=10.0),
        "td3bc": dict(actor_lr=3e-3, critic_lr=3e-3)}



def tiny(algo: str, **kw):
    return make_config(algo, **{**TINY, **kw})


def flat_params(agent) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for name in ("actor", "qf") for p in getattr(agent, name).parameters()])


# ============================================================================
# Learning: the policy moves toward the rewarded action
# ============================================================================
@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("kinematics,best", [("holonomic", (0.6, -0.5)), ("unicycle", (0.7, 0.4))])
def test_bandit_policy_moves_toward_rewarded_action(algo: str, kinematics: str, best: tuple[float, float]) -> None:
    best_a = np.array(best, np.float32)
    arrays, rewards = bandit_dataset(best_a, n=2048, kinematics=kinematics)
    cfg = tiny(algo, kinematics=kinematics, seed=0, **FAST[algo])
    agent = make_agent(algo, cfg)
    probe = arrays["observations"][:128]
    before = np.linalg.norm(agent.act(probe, bearing=TRAINING_BEARING) - best_a, axis=1).mean()
    # 300 actor updates each: TD3+BC steps its actor every policy_freq (2) updates. At 150 it was still on its
    # way on the unicycle bandit (0.44 -> 0.57 at 300 steps, 0.06 at 600).
    steps = 300 * (cfg.policy_freq if algo == "td3bc" else 1)
    agent, hist = train(algo, arrays, rewards, cfg, steps=steps, log_every=50, eval_every=0)
    after = np.linalg.norm(agent.act(probe, bearing=TRAINING_BEARING) - best_a, axis=1).mean()
    losses = [v for rec in hist["train"] for k, v in rec.items() if k != "step"]
    assert all(math.isfinite(v) for v in losses)
    # IQL's target is the advantage-weighted behaviour policy, a softened optimum: not all the way
    assert after < 0.7 * before, (before, after)
    first, last = hist["train"][0], hist["train"][-1]
    q_key = {"iql": "q_loss", "cql": "qf1_loss", "td3bc": "critic_loss"}[algo]
    assert last[q_key] < first[q_key]  # the critic fits the one-step returns


# ============================================================================
# Action bounds
# ============================================================================
@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_actions_stay_in_kinematic_bounds(algo: str, kinematics: str) -> None:
    low, high = action_bounds(kinematics)  # type: ignore[arg-type]
    arrays = random_dataset(256, kinematics)
    agent, _ = train(algo, arrays, arrays["rewards"], tiny(algo, kinematics=kinematics), steps=5, eval_every=0)
    obs = np.concatenate([arrays["observations"][:32], 1e3 * arrays["observations"][:32]])  # saturating inputs too
    for deterministic in (True, False):
        a = agent.act(obs, deterministic=deterministic, bearing=TRAINING_BEARING)
        assert a.shape == (64, 2) and a.dtype == np.float32
        assert np.all(a >= low) and np.all(a <= high)
    single = agent.act(obs[0], bearing=TRAINING_BEARING)
    assert single.shape == (2,)


# ============================================================================
# Determinism and checkpoints
# ============================================================================
@pytest.mark.parametrize("algo", ALGOS)
def test_same_seed_same_parameters_different_seed_differs(algo: str) -> None:
    arrays = random_dataset(256)

    def run(seed: int) -> torch.Tensor:
        agent, _ = train(algo, arrays, arrays["rewards"], tiny(algo, seed=seed), steps=6, eval_every=0)
        return flat_params(agent)

    a, b, c = run(3), run(3), run(4)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)


@pytest.mark.parametrize("algo", ALGOS)
def test_checkpoint_round_trip_gives_identical_actions_and_training(algo: str, tmp_path: Path) -> None:
    arrays = random_dataset(256)
    cfg = tiny(algo, normalize_obs=True, kinematics="unicycle", seed=5)
    agent, _ = train(algo, arrays, arrays["rewards"], cfg, steps=4, eval_every=0)
    path = save_checkpoint(tmp_path / f"{algo}.pt", agent, extra={"step": 4})
    loaded = load_checkpoint(path)
    assert type(loaded) is type(agent) and loaded.cfg == agent.cfg and loaded.total_it == 4
    torch.testing.assert_close(loaded.normalizer.mean, agent.normalizer.mean, rtol=0, atol=0)
    obs = arrays["observations"][:16]
    assert np.array_equal(loaded.act(obs, bearing=TRAINING_BEARING), agent.act(obs, bearing=TRAINING_BEARING))
    # the full training state travels: both continue identically
    batch = make_buffer(arrays, arrays["rewards"], cfg).sample(cfg.batch_size)
    assert agent.update(batch) == loaded.update(batch)
    assert torch.equal(flat_params(agent), flat_params(loaded))


# ============================================================================
# Loss pieces on hand-computed values
# ============================================================================
def test_iql_expectile_loss_hand_values() -> None:
    u = torch.tensor([-1.0, 2.0])
    # weights |0.7 - 1(u<0)| = 0.3, 0.7 ; mean(0.3*1, 0.7*4) = 1.55
    assert expectile_loss(u, 0.7).item() == pytest.approx(1.55)
    assert expectile_loss(u, 0.5).item() == pytest.approx(0.5 * (1 + 4) / 2)


def test_iql_advantage_weights_hand_values() -> None:
    adv = torch.tensor([0.0, 1.0, -1.0, 10.0], requires_grad=True)
    w = advantage_weights(adv, beta=3.0, max_weight=100.0)
    expected = torch.tensor([1.0, math.exp(3.0), math.exp(-3.0), 100.0])
    torch.testing.assert_close(w, expected)
    assert not w.requires_grad


def test_iql_update_pushes_v_to_the_upper_expectile() -> None:
    """With Q fixed, V's expectile loss is minimised above the mean of Q_target(s, a) (tau 0.7 > 0.5)."""
    u = torch.linspace(-1, 1, 101)
    best = min(((expectile_loss(u - c, 0.7).item(), c) for c in np.linspace(-1, 1, 201)))[1]
    assert best > 0.1


def test_td3bc_lambda_normalisation() -> None:
    q = torch.tensor([1.0, -3.0], requires_grad=True)
    lam = td3bc_lambda(q, 2.5)
    assert lam.item() == pytest.approx(2.5 / 2.0)
    assert not lam.requires_grad


def test_cql_penalty_positive_on_out_of_distribution_actions() -> None:
    b, n = 4, 10
    q_data = torch.zeros(b)
    q_ood = torch.full((b, n), 5.0)  # sampled (OOD) actions valued above the data action
    logp = torch.zeros(b, n)
    penalty = cql_logsumexp(q_ood, q_ood, q_ood, q_data, logp, logp, action_dim=2) - q_data
    assert torch.all(penalty > 0)
    # value: logsumexp of 3n equal entries = 5 + log(3n) (+ log 4 from the uniform density 0.5^2)
    lse = torch.logsumexp(torch.tensor([5.0 - 2 * math.log(0.5)] * n + [5.0] * (2 * n)), 0)
    torch.testing.assert_close(penalty, torch.full((b,), lse.item()))


def test_cql_pushes_q_of_unseen_actions_below_the_data_action() -> None:
    rng = np.random.default_rng(0)
    arrays = random_dataset(1024)
    arrays["actions"] = np.clip(0.5 + 0.05 * rng.normal(size=(1024, 2)), -1, 1).astype(np.float32)
    arrays["terminals"] = np.ones(1024, bool)
    rewards = np.zeros(1024, np.float32)  # every action is equally good in the data
    cfg = tiny("cql", policy_lr=1e-3, qf_lr=1e-3, seed=1)
    agent, hist = train("cql", arrays, rewards, cfg, steps=150, log_every=50, eval_every=0)
    assert hist["train"][0]["cql_qf1_diff"] > 0
    obs = agent.normalizer(torch.as_tensor(arrays["observations"][:64]))
    with torch.no_grad():
        data_a = torch.full((64, 2), 0.5)
        ood_a = torch.tensor([-0.9, -0.9]).expand(64, 2)
        assert (agent.qf(obs, ood_a) < agent.qf(obs, data_a)).float().mean() > 0.9


@pytest.mark.parametrize("variant", [dict(cql_lagrange=True, cql_target_action_gap=0.8),
                                     dict(cql_max_target_backup=True, backup_entropy=True),
                                     dict(cql_importance_sample=False, use_automatic_entropy_tuning=False),
                                     dict(bc_steps=3, shared_critic_encoder=True, orthogonal_init=False)])
def test_cql_variants_run_finite(variant: dict) -> None:
    arrays = random_dataset(256)
    agent, hist = train("cql", arrays, arrays["rewards"], tiny("cql", **variant), steps=6, log_every=3, eval_every=0)
    assert all(math.isfinite(v) for rec in hist["train"] for v in rec.values())
    if variant.get("cql_lagrange"):
        assert agent.log_alpha_prime.item() != 1.0  # the Lagrange multiplier is trained


# ============================================================================
# The trainer
# ============================================================================
def test_train_calls_progress_and_evaluate_with_a_policy() -> None:
    arrays = random_dataset(256)
    seen: list[tuple[int, dict]] = []
    evals: list[int] = []

    def evaluate(policy, step: int) -> dict:
        evals.append(step)
        a = policy.act(synthetic_input(arrays["observations"][:3]))
        assert a.shape == (3, 2)
        return {"success": 0.5}

    agent, hist = train("iql", arrays, arrays["rewards"], tiny("iql"), steps=10,
                        progress=lambda s, r: seen.append((s, r)), evaluate=evaluate, eval_every=4, log_every=5)
    assert evals == [4, 8, 10]
    assert [r["step"] for r in hist["train"]] == [5, 10]
    assert hist["eval"][0] == {"step": 4, "success": 0.5}
    assert any("eval" in r for _, r in seen) and any("q_loss" in r for _, r in seen)
    assert agent.cfg.max_steps == 10  # the cosine schedule spans the run actually made


def test_should_stop_ends_training_before_the_next_step() -> None:
    from adapters.learning.stop import TrainingStopped

    arrays = random_dataset(256)
    steps_done: list[int] = []
    with pytest.raises(TrainingStopped, match="before step 6 of 10"):
        train("iql", arrays, arrays["rewards"], tiny("iql"), steps=10, log_every=1,
              progress=lambda s, r: steps_done.append(s), should_stop=lambda: len(steps_done) >= 5)
    assert steps_done == [1, 2, 3, 4, 5]


def test_best_policy_keeps_the_state_of_the_best_evaluation() -> None:
    arrays = random_dataset(256)
    probe, bearing = arrays["observations"][:16], np.full(16, TRAINING_BEARING)
    scores = iter([{"success": 0.4, "collision": 0.6}, {"skipped": 1.0}, {"success": 0.7, "collision": 0.3},
                   {"success": 0.7, "collision": 0.2}, {"success": 0.5, "collision": 0.5}])
    acted: dict[int, np.ndarray] = {}

    def evaluate(policy, step: int) -> dict:
        acted[step] = policy.act(synthetic_input(probe))
        return next(scores)

    cfg = tiny("iql", actor_lr=3e-2)  # large steps, so the states of nearby evaluations act differently
    best = BestPolicy()
    agent, _ = train("iql", arrays, arrays["rewards"], cfg, steps=10, evaluate=evaluate, eval_every=2, best=best)
    # evaluations at 2, 4, 6, 8, 10: 0.4, skipped, 0.7/0.3, 0.7/0.2 (fewer collisions wins), 0.5
    assert best.step == 8 and best.record["success"] == 0.7 and best.record["collision"] == 0.2
    assert not np.allclose(acted[8], acted[10])
    np.testing.assert_array_equal(agent.act(probe, bearing=bearing), acted[10])  # the returned agent is the last state
    kept = make_agent("iql", cfg)
    kept.load_state_dict(best.state)
    np.testing.assert_array_equal(kept.act(probe, bearing=bearing), acted[8])   # the copy is the step-8 state
    assert not BestPolicy().offer(1, {"skipped": 1.0}, agent)
    ties = BestPolicy()
    assert ties.offer(1, {"success": 0.5}, agent) and ties.offer(2, {"success": 0.5}, agent) and ties.step == 2


def test_timeouts_can_be_bootstrapped() -> None:
    arrays = random_dataset(512)
    assert arrays["timeouts"].any()
    ref = make_buffer(arrays, arrays["rewards"], tiny("iql"))
    boot = make_buffer(arrays, arrays["rewards"], tiny("iql", timeouts_as_terminal=False))
    assert ref.dones.sum() == arrays["terminals"].sum()
    assert boot.dones.sum() == (arrays["terminals"] & ~arrays["timeouts"]).sum()


def test_wrong_config_type_is_refused() -> None:
    with pytest.raises(TypeError):
        make_agent("iql", make_config("cql"))
    with pytest.raises(ValueError):
        make_config("sac")


# ============================================================================
# Equivalence with plain CORL-structured updates (the shortcuts are exact)
# ============================================================================
def _adam(module, lr):
    return torch.optim.Adam(module.parameters(), lr=lr)


def _step(opt, loss):
    opt.zero_grad()
    loss.backward()
    opt.step()


def _polyak(target, source, tau):
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters()):
            t.copy_((1 - tau) * t + tau * s)


def _close(a, b) -> None:
    for (name, p), q in zip(a.named_parameters(), b.parameters()):
        torch.testing.assert_close(p, q, atol=2e-5, rtol=1e-4, msg=name)


def test_iql_update_matches_a_plain_corl_style_update() -> None:
    import copy

    from torch.distributions import Normal

    from adapters.learning.offline_rl.iql import IQL

    arrays = random_dataset(256)
    cfg = tiny("iql", fused_adam=False, max_steps=50, action_frame="world")  # dataset actions as they are
    agent = IQL(cfg)
    actor, qf, vf = (copy.deepcopy(m) for m in (agent.actor, agent.qf, agent.vf))
    q_target = copy.deepcopy(qf)
    a_opt, q_opt, v_opt = _adam(actor, cfg.actor_lr), _adam(qf, cfg.qf_lr), _adam(vf, cfg.vf_lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(a_opt, cfg.max_steps)
    buffer = make_buffer(arrays, arrays["rewards"], cfg)
    for _ in range(4):
        b = buffer.sample(cfg.batch_size)
        agent.update(b)
        with torch.no_grad():
            next_v = vf(b.next_obs)
            target_q = torch.min(*q_target.both(b.obs, b.actions))
        v = vf(b.obs)
        adv = target_q - v
        _step(v_opt, torch.mean(torch.abs(cfg.expectile - (adv < 0).float()) * adv ** 2))
        targets = b.rewards + (1.0 - b.dones) * cfg.gamma * next_v
        q1, q2 = qf.both(b.obs, b.actions)
        _step(q_opt, (torch.nn.functional.mse_loss(q1, targets) + torch.nn.functional.mse_loss(q2, targets)) / 2)
        _polyak(q_target, qf, cfg.tau)
        w = torch.exp(cfg.beta * adv.detach()).clamp(max=cfg.exp_adv_max)
        dist = Normal(actor.mean(b.obs), torch.exp(actor.log_std.clamp(-20.0, 2.0)))
        _step(a_opt, torch.mean(w * -dist.log_prob(b.actions).sum(-1)))
        sched.step()
    _close(agent.actor, actor)
    _close(agent.qf, qf)
    _close(agent.vf, vf)
    _close(agent.q_target, q_target)


def test_td3bc_update_matches_a_plain_corl_style_update() -> None:
    import copy

    import torch.nn.functional as F

    from adapters.learning.offline_rl.td3bc import TD3BC

    arrays = random_dataset(256)
    cfg = tiny("td3bc", fused_adam=False, policy_noise=0.0, action_frame="world")  # no noise: the plain update can replay it exactly
    agent = TD3BC(cfg)
    actor, qf = copy.deepcopy(agent.actor), copy.deepcopy(agent.qf)
    actor_t, qf_t = copy.deepcopy(actor), copy.deepcopy(qf)
    a_opt, q_opt = _adam(actor, cfg.actor_lr), _adam(qf, cfg.critic_lr)
    buffer = make_buffer(arrays, arrays["rewards"], cfg)
    for it in range(1, 5):
        b = buffer.sample(cfg.batch_size)
        agent.update(b)
        with torch.no_grad():
            next_a = actor_t(b.next_obs).clamp(-1, 1)
            target = b.rewards + (1 - b.dones) * cfg.gamma * torch.min(*qf_t.both(b.next_obs, next_a))
        q1, q2 = qf.both(b.obs, b.actions)
        _step(q_opt, F.mse_loss(q1, target) + F.mse_loss(q2, target))
        if it % cfg.policy_freq == 0:
            pi = actor(b.obs)
            q = qf.q1(qf.encoders[0](b.obs), pi)  # full critic forward, encoder with grad
            lmbda = cfg.alpha / q.abs().mean().detach()
            _step(a_opt, -lmbda * q.mean() + F.mse_loss(pi, b.actions))
            _polyak(qf_t, qf, cfg.tau)
            _polyak(actor_t, actor, cfg.tau)
    _close(agent.actor, actor)
    _close(agent.qf, qf)
    _close(agent.q_target, qf_t)
    _close(agent.actor_target, actor_t)


# ============================================================================
# A diverging critic is named in the history
# ============================================================================
def test_q_value_bound_is_the_largest_discounted_return() -> None:
    from adapters.learning.offline_rl.train import q_value_bound

    cfg = tiny("td3bc", gamma=0.9, reward_scale=0.5, reward_bias=-1.0)
    # scaled rewards: -1.5, -1, 4 -> the largest |r| is 4, so no policy's |Q| passes 4 / (1 - 0.9) = 40
    assert q_value_bound(np.array([-1.0, 0.0, 10.0]), cfg) == pytest.approx(40.0)


@pytest.mark.parametrize("algo", ALGOS)
def test_train_marks_the_steps_whose_mean_q_passes_the_bound(algo: str) -> None:
    arrays = random_dataset(256, seed=0)
    # Rewards of 1e-6 allow |Q| of 1e-4 at most; the freshly initialised critic already says more, so every record is
    # marked. Rewards of 100 allow 10,000, which a short run's critic does not reach, so none is.
    _, small = train(algo, arrays, np.full(256, 1e-6, np.float32), tiny(algo), steps=40, log_every=20)
    assert [r.get("q_over_bound") for r in small["train"]] == [pytest.approx(1e-4)] * 2
    _, large = train(algo, arrays, np.full(256, 100.0, np.float32), tiny(algo), steps=40, log_every=20)
    assert not any("q_over_bound" in r for r in large["train"])
