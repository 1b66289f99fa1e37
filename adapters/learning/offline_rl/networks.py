"""Actor, critic and value networks: an encoder followed by an MLP head.

All networks work in the *normalised* action space [-1, 1]^A (see
``common.ActionSpace``); mapping to the robot's bounds happens only in
``act()``. Heads follow CORL's layer sizes (256 wide, 2 hidden layers for
IQL/TD3+BC, 3 for CQL) on top of whichever encoder the config picks.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

EncoderFactory = Callable[[], nn.Module]
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


# ============================================================================
# Building blocks
# ============================================================================
def mlp(dims: list[int], out_act: nn.Module | None = None) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers.append(nn.ReLU())
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


def init_last_small(seq: nn.Sequential, orthogonal: bool) -> None:
    """CORL's CQL init: hidden layers orthogonal(sqrt 2) when asked, last layer gain 1e-2, zero biases."""
    linears = [m for m in seq if isinstance(m, nn.Linear)]
    if orthogonal:
        for lin in linears[:-1]:
            nn.init.orthogonal_(lin.weight, gain=math.sqrt(2.0))
            nn.init.zeros_(lin.bias)
        nn.init.orthogonal_(linears[-1].weight, gain=1e-2)
    else:
        nn.init.xavier_uniform_(linears[-1].weight, gain=1e-2)
    nn.init.zeros_(linears[-1].bias)


class QHead(nn.Module):
    """Q(z, a) = MLP([z, a]) with the first layer split into its z and a parts.

    ``W [z, a] + b == W_z z + W_a a + b``: the split lets CQL evaluate many
    actions per state while projecting each state's features only once, and
    accepts actions of shape (B, A) or (B, n, A) against z of shape (B, Z).
    Initialised from one nn.Linear(Z + A, hidden), so the distribution of the
    initial weights is that of the unsplit layer.

    ``layer_norm``: a LayerNorm after every hidden ReLU, as ReBRAC's critics
    (Tarasov et al. 2023, TD3+BC with LayerNorm critics). The last layer then
    reads features of norm fixed by the LayerNorm's own weights, so Q cannot
    grow without bound however far an action or state lies from the data
    (Ball et al. 2023); a critic queried at the policy's actions, as TD3+BC's
    is, extrapolates exactly there.
    """

    def __init__(self, z_dim: int, action_dim: int, hidden: int = 256, hidden_layers: int = 2,
                 layer_norm: bool = False) -> None:
        super().__init__()
        first = nn.Linear(z_dim + action_dim, hidden)
        self.w_obs = nn.Parameter(first.weight.detach()[:, :z_dim].clone())
        self.w_act = nn.Parameter(first.weight.detach()[:, z_dim:].clone())
        self.bias = nn.Parameter(first.bias.detach().clone())

        def activation() -> list[nn.Module]:
            return [nn.ReLU(), nn.LayerNorm(hidden)] if layer_norm else [nn.ReLU()]

        rest: list[nn.Module] = activation()
        for _ in range(hidden_layers - 1):
            rest += [nn.Linear(hidden, hidden), *activation()]
        rest.append(nn.Linear(hidden, 1))
        self.rest = nn.Sequential(*rest)

    def init_orthogonal(self) -> None:
        full = torch.empty(self.w_obs.shape[0], self.w_obs.shape[1] + self.w_act.shape[1])
        nn.init.orthogonal_(full, gain=math.sqrt(2.0))
        with torch.no_grad():
            self.w_obs.copy_(full[:, : self.w_obs.shape[1]])
            self.w_act.copy_(full[:, self.w_obs.shape[1]:])
            self.bias.zero_()
        init_last_small(self.rest, orthogonal=True)

    def forward(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        h = F.linear(z, self.w_obs, self.bias)
        if a.dim() == 3:
            h = h.unsqueeze(1)
        return self.rest(h + F.linear(a, self.w_act)).squeeze(-1)


# ============================================================================
# Critics
# ============================================================================
class TwinQ(nn.Module):
    """Two Q heads; one encoder shared by both (reference IQL) or one each (CORL's independent critics)."""

    def __init__(self, make_enc: EncoderFactory, action_dim: int, hidden: int = 256, hidden_layers: int = 2,
                 shared_encoder: bool = True, layer_norm: bool = False) -> None:
        super().__init__()
        self.shared = shared_encoder
        self.encoders = nn.ModuleList([make_enc()] if shared_encoder else [make_enc(), make_enc()])
        z_dim = self.encoders[0].out_dim
        self.q1 = QHead(z_dim, action_dim, hidden, hidden_layers, layer_norm)
        self.q2 = QHead(z_dim, action_dim, hidden, hidden_layers, layer_norm)

    def encode(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z1 = self.encoders[0](obs)
        return z1, (z1 if self.shared else self.encoders[1](obs))

    def heads(self, z1: torch.Tensor, z2: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(z1, a), self.q2(z2, a)

    def both(self, obs: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.heads(*self.encode(obs), a)

    def forward(self, obs: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return torch.min(*self.both(obs, a))


class ValueNet(nn.Module):
    """V(s): encoder + MLP to a scalar."""

    def __init__(self, encoder: nn.Module, hidden: int = 256, hidden_layers: int = 2) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = mlp([encoder.out_dim, *[hidden] * hidden_layers, 1])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(obs)).squeeze(-1)


# ============================================================================
# Actors
# ============================================================================
class GaussianActor(nn.Module):
    """IQL's actor: N(tanh(MLP(z)), exp(log_std)), log_std a free vector clamped to [min, max]."""

    def __init__(self, encoder: nn.Module, action_dim: int, hidden: int = 256, hidden_layers: int = 2,
                 log_std_min: float = -20.0, log_std_max: float = 2.0) -> None:
        super().__init__()
        self.encoder = encoder
        self.net = mlp([encoder.out_dim, *[hidden] * hidden_layers, action_dim], out_act=nn.Tanh())
        self.log_std = nn.Parameter(torch.zeros(action_dim))
        self.log_std_min, self.log_std_max = log_std_min, log_std_max

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.encoder(obs))

    def clamped_log_std(self) -> torch.Tensor:
        return self.log_std.clamp(self.log_std_min, self.log_std_max)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Sum over action dimensions of the Normal log-density of ``actions``: (B,)."""
        mu, log_std = self.mean(obs), self.clamped_log_std()
        return gaussian_log_prob(actions, mu, log_std)


def gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(x; mean, exp(log_std)) summed over the last dimension (what torch's Normal gives)."""
    return (-0.5 * ((x - mean) * torch.exp(-log_std)) ** 2 - log_std - _LOG_SQRT_2PI).sum(-1)


class TanhGaussianActor(nn.Module):
    """SAC/CQL actor: a = tanh(u), u ~ N(mean(z), std(z)), both from one MLP.

    As in CORL, log_std = multiplier * raw + offset with learnable scalars
    (initial 1 and -1), clamped to [log_std_min, log_std_max].
    """

    def __init__(self, encoder: nn.Module, action_dim: int, hidden: int = 256, hidden_layers: int = 3,
                 log_std_multiplier: float = 1.0, log_std_offset: float = -1.0,
                 log_std_min: float = -20.0, log_std_max: float = 2.0) -> None:
        super().__init__()
        self.encoder = encoder
        self.action_dim = action_dim
        self.net = mlp([encoder.out_dim, *[hidden] * hidden_layers, 2 * action_dim])
        init_last_small(self.net, orthogonal=False)
        self.log_std_multiplier = nn.Parameter(torch.tensor(float(log_std_multiplier)))
        self.log_std_offset = nn.Parameter(torch.tensor(float(log_std_offset)))
        self.log_std_min, self.log_std_max = log_std_min, log_std_max

    def dist_params(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw = self.net(self.encoder(obs)).split(self.action_dim, dim=-1)
        log_std = (self.log_std_multiplier * raw + self.log_std_offset).clamp(self.log_std_min, self.log_std_max)
        return mean, log_std

    @staticmethod
    def sample(mean: torch.Tensor, log_std: torch.Tensor, generator: torch.Generator | None,
               n: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample and its log-density; n samples per state give (B, n, A) and (B, n)."""
        if n is not None:
            mean, log_std = mean.unsqueeze(1), log_std.unsqueeze(1)
            shape = (mean.shape[0], n, mean.shape[-1])
        else:
            shape = tuple(mean.shape)
        eps = torch.randn(shape, generator=generator, device=mean.device, dtype=mean.dtype)
        u = mean + torch.exp(log_std) * eps
        return torch.tanh(u), tanh_gaussian_log_prob(u, eps, log_std)

    @staticmethod
    def log_prob_of(actions: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
        """Log-density of given (dataset) actions; they are clipped just inside (-1, 1) before atanh."""
        a = actions.clamp(-1.0 + 1e-6, 1.0 - 1e-6)
        u = torch.atanh(a)
        return tanh_gaussian_log_prob(u, (u - mean) * torch.exp(-log_std), log_std)


def tanh_gaussian_log_prob(u: torch.Tensor, eps: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log p(tanh(u)) for u = mean + std*eps, summed over the last dimension.

    log|d tanh/du| = log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)),
    the numerically stable form torch's TanhTransform also uses.
    """
    normal = -0.5 * eps ** 2 - log_std - _LOG_SQRT_2PI
    log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return (normal - log_det).sum(-1)


class DeterministicActor(nn.Module):
    """TD3+BC's actor: tanh(MLP(z))."""

    def __init__(self, encoder: nn.Module, action_dim: int, hidden: int = 256, hidden_layers: int = 2) -> None:
        super().__init__()
        self.encoder = encoder
        self.net = mlp([encoder.out_dim, *[hidden] * hidden_layers, action_dim], out_act=nn.Tanh())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.encoder(obs))
