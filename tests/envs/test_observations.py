"""The observation table: every slice is the quantity its name says, scripted equals eager, the docs
show the table the code uses."""

from __future__ import annotations

import math
from pathlib import Path

import torch

from ur10rl.envs.observations import (
    OBSERVATION_FEATURES,
    OBSERVATION_LAYOUT,
    OBSERVATION_SIZE,
    Observation,
    layout_markdown,
)
from ur10rl.kinematics import load_kinematics

ROOT = Path(__file__).resolve().parents[2]


def _inputs(n: int = 257, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * kin.q_max
    state = kin.evaluate(q)
    m, tcp = state.metrics, state.pose[..., :3, 3]

    def rand(*shape):
        return torch.rand(*shape, generator=g, dtype=torch.float64)

    return {
        "q": q, "qd": rand(n, 6) * 2 - 1, "target": rand(n, 3) * 2 - 1, "tcp": tcp,
        "manipulability": m.manipulability, "condition_number": m.condition_number, "sigma_min": m.sigma_min,
        "fuzzy_score": rand(n), "q_max": kin.q_max, "qd_max": kin.qd_max, "acceleration": 2 + 8 * rand(n),
        "qd_cmd": rand(n, 6) * 2 - 1, "clearance": rand(n) * 0.4 - 0.05,
        "mu_grad": kin.module.manipulability_and_grad(q)[1],
    }  # fmt: skip


def _slices(obs: torch.Tensor) -> dict[str, torch.Tensor]:
    out, offset = {}, 0
    for name, size in OBSERVATION_LAYOUT:
        out[name] = obs[:, offset : offset + size].double()
        offset += size
    return out


def test_each_slice_is_the_quantity_it_names():
    x = _inputs()
    obs = Observation()(**x)
    assert obs.shape == (257, OBSERVATION_SIZE) and obs.dtype == torch.float32
    s = _slices(obs)
    to_target = x["target"] - x["tcp"]
    d = to_target.norm(dim=-1, keepdim=True)

    def close(name, value):
        assert torch.allclose(s[name], value.reshape(s[name].shape), rtol=1e-6, atol=1e-6), name

    close("q_frac", x["q"] / x["q_max"])
    close("sin_q", x["q"].sin())
    close("cos_q", x["q"].cos())
    close("qd_frac", x["qd"] / x["qd_max"])
    close("cmd_frac", x["qd_cmd"] / x["qd_max"])
    close("target", x["target"])
    close("tcp", x["tcp"])
    close("to_target", to_target)
    close("distance", d)
    close("direction", to_target / (d + 1e-3))
    close("log_distance", (d + 1e-3).log10() / 3)
    close("log_mu", x["manipulability"].clamp_min(1e-6).log10() / 3)
    close("log_kappa", x["condition_number"].log10() / 3)
    close("sigma_min", x["sigma_min"])
    close("fuzzy_score", x["fuzzy_score"])
    close("log_accel", x["acceleration"].log10())
    close("clearance", 4 * x["clearance"].clamp(max=0.25))
    # mu_rise: a unit vector along grad mu (finite differences of the closed-form mu agree)
    rise = s["mu_rise"]
    assert bool(((rise.norm(dim=-1) - 1).abs() < 1e-5).all())
    kin = load_kinematics("ur10", dtype=torch.float64)
    h = 1e-6
    fd = torch.stack(
        [(kin.module.manipulability(x["q"] + h * e) - kin.module.manipulability(x["q"] - h * e)) / (2 * h)
         for e in torch.eye(6, dtype=torch.float64)], -1,
    )  # fmt: skip
    close("mu_rise", fd / fd.norm(dim=-1, keepdim=True))
    # the bearing is the sine and cosine of the base turn; the turn ends at the target's azimuth
    turn = s["base_turn"][:, 0] * math.pi
    close("bearing", torch.stack([turn.sin(), turn.cos()], -1))
    azimuth = torch.atan2(x["tcp"][:, 1], x["tcp"][:, 0]) + turn
    gap = torch.remainder(azimuth - torch.atan2(x["target"][:, 1], x["target"][:, 0]) + math.pi, 2 * math.pi)
    assert bool(((gap - math.pi).abs() < 1e-5).all())
    assert bool(((x["q"][:, 0] + turn).abs() <= x["q_max"][0] + 1e-5).all())


def test_layout_is_the_table_and_every_feature_has_its_size():
    assert OBSERVATION_LAYOUT == tuple((name, size) for name, size, _ in OBSERVATION_FEATURES)
    assert len({name for name, _ in OBSERVATION_LAYOUT}) == len(OBSERVATION_LAYOUT)
    assert OBSERVATION_SIZE == sum(size for _, size in OBSERVATION_LAYOUT)
    x = _inputs(5)
    obs = Observation()(**x)
    assert obs.shape[-1] == OBSERVATION_SIZE  # a feature returning another width would show here


def test_scripted_observation_equals_eager():
    x = _inputs(64, seed=1)
    scripted = torch.jit.script(Observation())
    assert torch.allclose(scripted(**x), Observation()(**x), rtol=0, atol=1e-6)


def test_the_docs_show_the_table_the_code_uses():
    text = (ROOT / "docs" / "training.md").read_text()
    start, end = "<!-- observation-table -->\n", "\n<!-- /observation-table -->"
    assert start in text and end in text
    shown = text.split(start, 1)[1].split(end, 1)[0]
    assert shown == layout_markdown(), (
        "docs/training.md's observation table is stale: paste "
        "`python -c 'from ur10rl.envs.observations import layout_markdown; print(layout_markdown())'`"
    )
