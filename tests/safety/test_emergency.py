"""Algorithm 5: a boundary table from the paper's text, non-finite inputs, shapes, TorchScript."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from ur10rl.safety import EmergencyThresholds, Response, emergency_response, load_safety_config
from ur10rl.safety.config import EmergencyConfig

N, W, C, E = Response.NORMAL, Response.WARNING, Response.CRITICAL_WARNING, Response.EMERGENCY_STOP
below = lambda x: math.nextafter(x, -math.inf)  # noqa: E731
above = lambda x: math.nextafter(x, math.inf)  # noqa: E731

# (mu, kappa, max |qd| rad/s, expected): the paper's thresholds written out, strict inequalities.
TABLE = [
    (0.2, 10.0, 0.0, N),
    (0.05, 50.0, 0.0, N),  # mu = 0.05 and kappa = 50 exactly are not warnings
    (below(0.05), 10.0, 0.0, W),
    (0.2, above(50.0), 0.0, W),
    (0.01, 100.0, 3.0, W),  # neither critical test holds, so speed does not matter
    (below(0.01), 10.0, 0.0, C),
    (0.2, above(100.0), 0.5, C),  # 0.5 rad/s exactly is not "> 0.5"
    (below(0.01), 10.0, above(0.5), E),
    (0.2, above(100.0), 0.6, E),
    (0.005, 10.0, 0.0, C),  # mu = 0.005 exactly is not an emergency stop
    (below(0.005), 10.0, 0.0, E),
    (0.2, 500.0, 0.0, C),  # kappa = 500 exactly is critical, not a stop
    (0.2, above(500.0), 0.0, E),
    (0.0, 1e6, 0.0, E),
]


def test_thresholds_are_the_papers():
    th = EmergencyThresholds.from_config(load_safety_config().emergency)
    assert (th.mu_stop, th.kappa_stop, th.mu_critical, th.kappa_critical) == (0.005, 500.0, 0.01, 100.0)
    assert (th.mu_warning, th.kappa_warning, th.qd_stop) == (0.05, 50.0, 0.5)
    assert (th.scale_critical, th.scale_warning, th.rate_normal_hz, th.rate_warning_hz) == (
        0.1,
        0.5,
        10.0,
        20.0,
    )


def test_thresholds_are_the_config_fields_as_floats():
    cfg = load_safety_config().emergency
    th = EmergencyThresholds.from_config(cfg)
    assert th._fields == tuple(f.name for f in dataclasses.fields(EmergencyConfig))
    assert th == tuple(float(getattr(cfg, name)) for name in th._fields)
    assert all(type(x) is float for x in th)
    assert EmergencyThresholds.default() == th
    assert EmergencyThresholds.from_config(dataclasses.asdict(cfg)) == th  # a mapping, validated
    with pytest.raises(ValueError, match="mu_stop <= mu_critical"):
        EmergencyThresholds.from_config(dataclasses.asdict(cfg) | {"mu_stop": 1.0})


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_boundary_table(dtype):
    mu, kappa, speed, expected = (list(col) for col in zip(*TABLE, strict=True))
    if dtype == torch.float32:  # float32 rounds the nextafter() neighbours back onto the threshold
        exact = lambda x: torch.tensor(x, dtype=dtype).item() == x  # noqa: E731
        rows = zip(mu, kappa, speed, strict=True)
        keep = [i for i, row in enumerate(rows) if all(exact(x) for x in row)]
        mu, kappa, speed, expected = ([col[i] for i in keep] for col in (mu, kappa, speed, expected))
    qd = torch.zeros(len(mu), 6, dtype=dtype)
    qd[:, 3] = torch.tensor(speed, dtype=dtype)
    qd[:, 1] = -0.5 * qd[:, 3]
    out = emergency_response(torch.tensor(mu, dtype=dtype), torch.tensor(kappa, dtype=dtype), qd)
    assert out.response.tolist() == [int(r) for r in expected]
    scale = {N: 1.0, W: 0.5, C: 0.1, E: 0.0}
    rate = {N: 10.0, W: 20.0, C: 20.0, E: 20.0}
    assert out.scale.tolist() == pytest.approx([scale[r] for r in expected])
    assert out.rate_hz.tolist() == [rate[r] for r in expected]
    assert out.scale.dtype == dtype


def test_speed_uses_the_largest_joint_and_accepts_a_precomputed_max():
    mu, kappa = torch.full((2,), 0.009), torch.full((2,), 10.0)
    qd = torch.tensor([[0.1, -0.6, 0.0, 0.0, 0.0, 0.0], [0.4, 0.4, 0.4, 0.4, 0.4, 0.4]])
    assert emergency_response(mu, kappa, qd).response.tolist() == [E, C]
    assert emergency_response(mu, kappa, torch.tensor([0.6, 0.4])).response.tolist() == [E, C]


def test_nonfinite_inputs_stop():
    nan, inf = math.nan, math.inf
    mu = torch.tensor([nan, 0.2, 0.2, 0.2, inf])
    kappa = torch.tensor([10.0, nan, 10.0, 10.0, 10.0])
    qd = torch.zeros(5, 6)
    qd[2, 0], qd[3, 5] = nan, -inf
    assert emergency_response(mu, kappa, qd).response.tolist() == [E] * 5


def test_batched_shapes():
    mu = torch.rand(3, 4) * 0.1
    kappa = 10 + 600 * torch.rand(3, 4)
    qd = torch.randn(3, 4, 6)
    out = emergency_response(mu, kappa, qd)
    assert out.response.shape == out.scale.shape == out.rate_hz.shape == (3, 4)
    flat = emergency_response(mu.reshape(-1), kappa.reshape(-1), qd.reshape(12, 6))
    assert torch.equal(flat.response, out.response.reshape(-1))


def test_scripted_equals_eager():
    scripted = torch.jit.script(emergency_response)
    th = EmergencyThresholds.from_config(load_safety_config().emergency)
    mu = torch.rand(200) * 0.06
    kappa = 10 ** (torch.rand(200) * 3)
    qd = torch.randn(200, 6)
    a, b = emergency_response(mu, kappa, qd), scripted(mu, kappa, qd, th)
    assert torch.equal(a.response, b.response)
    assert torch.equal(a.scale, b.scale)
    assert torch.equal(a.rate_hz, b.rate_hz)


def test_response_is_ordered_by_severity():
    assert [int(r) for r in (N, W, C, E)] == [0, 1, 2, 3]
    assert Response(3) is Response.EMERGENCY_STOP
