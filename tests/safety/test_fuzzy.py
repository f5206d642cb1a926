"""FuzzySafety: hard mode against independent evaluations (scikit-fuzzy), soft mode, scripting."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest
import torch
import yaml
from skfuzzy import trimf

from ur10rl.kinematics import load_kinematics
from ur10rl.paths import conf_dir
from ur10rl.safety import CLASSES, FuzzySafety, RuleBase
from ur10rl.safety.rules import TERMS

RULES = conf_dir() / "safety" / "fuzzy45.yaml"
VARS = ("manipulability", "condition_number", "joint_velocity")


@pytest.fixture(scope="module")
def spec():
    """The rule file as plain data, read independently of ur10rl.safety.rules."""
    with open(RULES) as f:
        return yaml.safe_load(f)


@pytest.fixture(scope="module")
def fuzzy():
    return FuzzySafety.from_yaml(RULES, dtype=torch.float64)


def reference(spec, mu, kappa, speed):
    """Algorithm 2 in plain numpy, one input at a time, memberships from scikit-fuzzy's trimf."""
    classes = list(spec["classes"])
    scores = np.array([spec["classes"][c] for c in classes])
    acts, out_score, labels = [], [], []
    for x in zip(mu, kappa, speed, strict=True):
        m = {}
        for var, value in zip(VARS, x, strict=True):
            v = spec["variables"][var]
            z = math.log10(max(value, 1e-300)) if v["scale"] == "log10" else value
            z = min(max(z, v["range"][0]), v["range"][1])
            m[var] = {t: float(trimf(np.array([z]), abc)[0]) for t, abc in v["terms"].items()}
        a = np.zeros(len(classes))
        for rule in spec["rules"]:
            strength = 1.0
            for var, term in rule["if"].items():
                strength = min(strength, m[var][term])
            i = classes.index(rule["then"])
            a[i] = max(a[i], strength * rule["weight"])
        total = a.sum()
        acts.append(a)
        out_score.append((a * scores).sum() / total if total > 0 else spec["classes"]["critical"])
        best = a.max()
        labels.append(
            next(i for i in range(len(a)) if a[i] == best) if total > 0 else classes.index("critical")
        )
    return np.array(acts), np.array(out_score), np.array(labels)


def random_inputs(n, seed):
    rng = np.random.default_rng(seed)
    mu = 10 ** rng.uniform(-4.5, 0.0, n)  # beyond both ends of the range
    kappa = 10 ** rng.uniform(0.4, 4.0, n)
    speed = rng.uniform(0.0, 1.4, n)
    return mu, kappa, speed


def test_hard_mode_matches_independent_trimf_evaluation(spec, fuzzy):
    mu, kappa, speed = random_inputs(3000, seed=1)
    a_ref, s_ref, l_ref = reference(spec, mu, kappa, speed)
    out = fuzzy(*(torch.from_numpy(x) for x in (mu, kappa, speed)))
    assert np.allclose(out.activations.detach().numpy(), a_ref, atol=1e-9)
    assert np.allclose(out.score.detach().numpy(), s_ref, atol=1e-9)
    tie = np.sort(a_ref, 1)[:, -1] - np.sort(a_ref, 1)[:, -2] < 1e-9  # exact ties are decided by ordering
    assert np.array_equal(out.label.numpy()[~tie], l_ref[~tie])


def test_float32_module_agrees(spec):
    mu, kappa, speed = random_inputs(500, seed=2)
    _, s_ref, _ = reference(spec, mu, kappa, speed)
    out = FuzzySafety.from_yaml(RULES)(*(torch.tensor(x, dtype=torch.float32) for x in (mu, kappa, speed)))
    assert out.score.dtype == torch.float32
    assert np.allclose(out.score.detach().numpy(), s_ref, atol=2e-6)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # inside skfuzzy.control
def test_class_activations_match_scikit_fuzzy_control_system(spec, fuzzy):
    """Rule firing (fmin AND, weight, fmax accumulation) checked against skfuzzy.control itself."""
    from ur10rl.safety.reference import skfuzzy_control_system

    sim, out = skfuzzy_control_system(spec, samples=401)
    mu, kappa, speed = random_inputs(25, seed=3)
    ours = fuzzy(*(torch.from_numpy(x) for x in (mu, kappa, speed))).activations.detach().numpy()
    for i in range(len(mu)):
        x = {}
        for var, value in zip(VARS, (mu[i], kappa[i], speed[i]), strict=True):
            v = spec["variables"][var]
            z = math.log10(value) if v["scale"] == "log10" else value
            x[var] = min(max(z, v["range"][0]), v["range"][1])
            sim.input[var] = x[var]
        sim.compute()
        theirs = [out[c].membership_value[sim] or 0.0 for c in CLASSES]
        assert np.allclose(ours[i], theirs, atol=1e-9), (x, ours[i], theirs)


def test_some_rule_fires_everywhere(fuzzy):
    rb = fuzzy.rule_base
    axes = []
    for var in VARS:
        v = rb.variables[var]
        z = np.linspace(v.range[0] - 0.5, v.range[1] + 0.5, 61)
        axes.append(torch.from_numpy(10**z if v.scale == "log10" else np.maximum(z, 0.0)))
    with torch.no_grad():
        acts = fuzzy(*torch.meshgrid(*axes, indexing="ij")).activations
    assert bool((acts.sum(-1) > 0).all())
    # and at every breakpoint combination, where edge rounding would bite
    pts = [torch.tensor(sorted({p for abc in rb.variables[v].terms.values() for p in abc})) for v in VARS]
    raw = [10**p if rb.variables[v].scale == "log10" else p for p, v in zip(pts, VARS, strict=True)]
    acts = fuzzy(*torch.meshgrid(*raw, indexing="ij")).activations
    assert bool((acts.sum(-1) > 0).all())


def tiny_rule_base(rules):
    """Every term the same triangle over [0, 1]: only the rules differ."""
    variables = {}
    for var, terms in TERMS.items():
        variables[var] = {
            "scale": "linear",
            "range": [0.0, 1.0],
            "terms": {t: [0.0, 0.5, 1.0] for t in terms},
        }
    classes = dict(zip(CLASSES, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0], strict=True))
    return RuleBase.from_dict({"variables": variables, "classes": classes, "rules": rules})


def test_ties_go_to_the_more_severe_class_and_no_fire_is_critical():
    rules = [
        {"id": 1, "if": {"manipulability": "low"}, "then": "safe", "weight": 0.5, "description": "a"},
        {"id": 2, "if": {"condition_number": "good"}, "then": "warning", "weight": 0.5, "description": "b"},
    ]
    f = FuzzySafety(tiny_rule_base(rules))
    out = f(torch.tensor([0.5, 0.0]), torch.tensor([0.5, 0.0]), torch.tensor([0.5, 0.5]))
    assert out.label.tolist() == [CLASSES.index("warning"), CLASSES.index("critical")]
    assert out.score.tolist() == pytest.approx([0.6, 0.2])
    assert out.activations[1].sum().item() == 0.0


def test_nonfinite_inputs_count_as_the_worst_value(fuzzy):
    worst_value = (0.0, 1e9, 10.0)  # manipulability, condition number, speed
    worst = fuzzy(*(torch.tensor([x]) for x in worst_value))
    for args in [(math.nan, 20.0, 0.1), (0.1, math.nan, 0.1), (0.1, 20.0, math.nan), (math.inf, 20.0, 0.1)]:
        out = fuzzy(*(torch.tensor([x], dtype=torch.float64) for x in args))
        replaced = [x if math.isfinite(x) else w for x, w in zip(args, worst_value, strict=True)]
        ok = fuzzy(*(torch.tensor([x], dtype=torch.float64) for x in replaced))
        assert torch.isfinite(out.score).all()
        assert torch.allclose(out.score, ok.score)
    assert worst.label.item() == CLASSES.index("emergency_stop")


def test_batch_shapes_and_joint_velocity_vectors(fuzzy):
    mu = torch.rand(4, 3, dtype=torch.float64) * 0.3
    kappa = 5 + 100 * torch.rand(4, 3, dtype=torch.float64)
    qd = torch.randn(4, 3, 6, dtype=torch.float64)
    out = fuzzy(mu, kappa, qd)
    assert out.activations.shape == (4, 3, 6) and out.score.shape == (4, 3) and out.label.shape == (4, 3)
    same = fuzzy(mu.reshape(-1), kappa.reshape(-1), qd.abs().mean(-1).reshape(-1))
    assert torch.equal(out.score.reshape(-1), same.score)
    assert fuzzy(torch.tensor(0.2), torch.tensor(6.0), torch.tensor(0.0)).score.shape == ()


def test_soft_mode_tends_to_hard_mode(spec, fuzzy):
    mu, kappa, speed = (torch.from_numpy(x) for x in random_inputs(4000, seed=4))
    hard = fuzzy(mu, kappa, speed).score
    errors = []
    for tau in (0.1, 0.01, 1e-3, 1e-4):
        soft = fuzzy(mu, kappa, speed, hard=False, temperature=tau).score
        errors.append((soft - hard).abs().max().item())
    assert all(b < a for a, b in pairwise(errors)), errors
    assert errors[-1] < 1e-3


def test_soft_fast_and_shifted_paths_agree(fuzzy):
    mu, kappa, speed = (torch.from_numpy(x) for x in random_inputs(2000, seed=5))
    fast = fuzzy(mu, kappa, speed, hard=False, temperature=0.05)
    old, fuzzy.fast_tau = fuzzy.fast_tau, 10.0
    try:
        shifted = fuzzy(mu, kappa, speed, hard=False, temperature=0.05)
    finally:
        fuzzy.fast_tau = old
    assert torch.allclose(fast.activations, shifted.activations, atol=1e-12)


def test_soft_mode_gradients_are_finite_and_reach_the_terms():
    f = FuzzySafety.default(dtype=torch.float64)
    mu, kappa, speed = (torch.from_numpy(x).requires_grad_() for x in random_inputs(256, seed=6))
    extremes = [
        torch.tensor([0.0, 1e-12, 0.36]),
        torch.tensor([1e6, 5.0, math.inf]),
        torch.tensor([0.0, 3.0, 0.2]),
    ]
    for inputs in ((mu, kappa, speed), [x.double().requires_grad_() for x in extremes]):
        f.zero_grad()
        out = f(*inputs, hard=False)
        out.score.sum().backward()
        for x in inputs:
            assert torch.isfinite(x.grad).all()
        assert torch.isfinite(f.abc_raw.grad).all()
    assert f.abc_raw.grad.abs().sum() > 0
    assert mu.grad.abs().sum() > 0 and kappa.grad.abs().sum() > 0 and speed.grad.abs().sum() > 0


def test_learnable_terms_stay_ordered():
    f = FuzzySafety.default()
    with torch.no_grad():
        f.abc_raw.add_(torch.randn_like(f.abc_raw))
    abc = f.abc()
    assert bool((abc[:, 0] <= abc[:, 1]).all() and (abc[:, 1] <= abc[:, 2]).all())
    out = f(torch.rand(100) * 0.3, 5 + 100 * torch.rand(100), torch.rand(100), hard=False)
    assert torch.isfinite(out.score).all()


def test_scripted_module_equals_eager(fuzzy):
    scripted = torch.jit.script(fuzzy)
    mu, kappa, speed = (torch.from_numpy(x) for x in random_inputs(300, seed=7))
    for hard in (True, False):
        a, b = fuzzy(mu, kappa, speed, hard), scripted(mu, kappa, speed, hard)
        assert torch.equal(a.label, b.label)
        assert torch.allclose(a.score, b.score, atol=1e-12)


def test_chunked_evaluation_equals_one_pass(fuzzy):
    mu, kappa, speed = (torch.from_numpy(x) for x in random_inputs(fuzzy.chunk * 2 + 17, seed=8))
    chunked = fuzzy(mu, kappa, speed)
    old, fuzzy.chunk = fuzzy.chunk, 10**9
    try:
        whole = fuzzy(mu, kappa, speed)
    finally:
        fuzzy.chunk = old
    assert torch.equal(chunked.activations, whole.activations)


def test_known_configurations():
    """A regular pose at rest rates safe or better; the doubly singular UR home pose is an emergency stop."""
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = torch.tensor([kin.model.poses["ready"], kin.model.poses["home"]], dtype=torch.float64)
    m = kin.metrics(q)
    out = FuzzySafety.default()(m.manipulability, m.condition_number, torch.zeros(2, 6, dtype=torch.float64))
    assert out.label[0].item() >= CLASSES.index("safe")
    assert out.label[1].item() == CLASSES.index("emergency_stop")
    assert out.score[0] > 0.8 > 0.5 > out.score[1]
