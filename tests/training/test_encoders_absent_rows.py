"""The set encoders leave absent rows (radius 0) out: a policy sees a set of any size up to its rows."""
from __future__ import annotations

import pytest
import torch

from adapters.learning.offline_rl.encoders import DeepSetsEncoder, STEncoder, masked_mean
from splc_domain.control import PED_RADIUS_FEATURE

pytestmark = pytest.mark.training


def _batch(b: int = 5, peds: int = 6, absent_from: int = 4) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(b, peds, 13, generator=g)
    obs[:, :, PED_RADIUS_FEATURE] = 0.3
    obs[1:, absent_from:, PED_RADIUS_FEATURE] = 0.0   # row 0 keeps every pedestrian
    obs[1:, absent_from:, 6:10] = 7.0                  # what an absent row holds does not matter
    return obs.reshape(b, -1)


@pytest.mark.parametrize("cls", [DeepSetsEncoder, STEncoder])
def test_absent_rows_change_nothing_but_the_set(cls) -> None:
    torch.manual_seed(0)
    enc = cls().eval()
    obs = _batch()
    code = enc(obs)
    junk = obs.clone().view(5, 6, 13)
    junk[1:, 4:, 6:10] = -3.0
    assert torch.allclose(enc(junk.reshape(5, -1)), code, atol=1e-5)
    # the same weights on only the four present rows: a 4-row encoder gives the same code
    small = cls(num_peds=4).eval()
    small.load_state_dict(enc.state_dict())
    four = obs.view(5, 6, 13)[:, :4].reshape(5, -1)
    assert torch.allclose(small(four)[1:], code[1:], atol=1e-5)


@pytest.mark.parametrize("cls", [DeepSetsEncoder, STEncoder])
def test_with_every_row_present_the_code_is_the_plain_mean(cls) -> None:
    torch.manual_seed(0)
    enc = cls().eval()
    obs = _batch(absent_from=6)
    first = enc(obs)
    obs.view(5, 6, 13)[0, 5, PED_RADIUS_FEATURE] = 0.0   # one absent row in one sample: the masked path
    mixed = enc(obs)  # the whole batch takes the masked path: the full rows' codes agree to rounding
    assert torch.allclose(mixed[1:], first[1:], atol=1e-6)


def test_masked_mean_of_no_row_is_zero() -> None:
    x = torch.ones(2, 3, 4)
    present = torch.tensor([[True, False, False], [False, False, False]])
    assert torch.equal(masked_mean(x, present), torch.tensor([[1.0] * 4, [0.0] * 4]))
