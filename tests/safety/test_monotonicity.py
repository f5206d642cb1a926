"""The safety property of the hard score: a worse configuration is never rated (much) safer.

Exact monotonicity does not hold for Algorithm 2 (docs/safety.md, "Monotonicity"): max aggregation
makes a class's activation dip between two terms that conclude it, and the weighted average of six
class scores moves with every activation it mixes. The rule base keeps every such rise below
``MAX_RISE``: along any line in one input, the score never exceeds its running minimum, walked in the
dangerous direction, by more than MAX_RISE. These tests pin that bound and the analysis behind it.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from ur10rl.safety import CLASSES, FuzzySafety, RuleBase
from ur10rl.safety.rules import TERMS

#: The documented bound (docs/safety.md): a quarter of the distance between two class scores.
MAX_RISE = 0.05
VARS = ("manipulability", "condition_number", "joint_velocity")
DANGER_UP = {"manipulability": False, "condition_number": True, "joint_velocity": True}


@pytest.fixture(scope="module")
def fuzzy():
    return FuzzySafety.default(dtype=torch.float64)


def raw_axis(fuzzy, var, n, margin=0.25):
    """n points across the variable's range and a margin beyond it, plus every breakpoint, raw units."""
    v = fuzzy.rule_base.variables[var]
    lo, hi = v.range
    breakpoints = [p for abc in v.terms.values() for p in abc]
    z = np.union1d(np.linspace(lo - margin * (hi - lo), hi + margin * (hi - lo), n), breakpoints)
    return torch.from_numpy(10**z if v.scale == "log10" else np.maximum(z, 0.0))


def worst_rise(score: torch.Tensor, axis: int, danger_up: bool) -> float:
    """Largest score(x2) - min_{x1 safer than x2} score(x1) along ``axis``."""
    s = score.movedim(axis, -1)
    if not danger_up:
        s = s.flip(-1)
    return (s - torch.cummin(s, -1).values).max().item()


@pytest.mark.parametrize("axis", range(3))
def test_dense_grid_rise_is_bounded(fuzzy, axis):
    axes = [raw_axis(fuzzy, v, 41) for v in VARS]
    axes[axis] = raw_axis(fuzzy, VARS[axis], 161)
    with torch.no_grad():
        score = fuzzy(*torch.meshgrid(*axes, indexing="ij")).score
    rise = worst_rise(score, axis, DANGER_UP[VARS[axis]])
    assert rise <= MAX_RISE, f"{VARS[axis]}: rise {rise:.4f}"


def log_uniform(lo, hi):
    return st.floats(np.log10(lo), np.log10(hi)).map(lambda z: 10.0**z)


@settings(max_examples=150, deadline=None)
@given(
    mu=log_uniform(1e-4, 0.4),
    kappa=log_uniform(3.0, 3e3),
    speed=st.floats(0.0, 1.5),
    axis=st.integers(0, 2),
    t=st.floats(0.0, 1.0),
    u=st.floats(0.0, 1.0),
)
def test_random_pairs_never_rate_the_worse_state_safer_beyond_the_bound(fuzzy, mu, kappa, speed, axis, t, u):
    base = [mu, kappa, speed]
    spans = [(1e-4, 0.4), (3.0, 3e3), (0.0, 1.5)]
    lo, hi = spans[axis]
    if axis < 2:  # log-spaced inputs
        a, b = (lo * (hi / lo) ** w for w in sorted((t, u)))
    else:
        a, b = (lo + (hi - lo) * w for w in sorted((t, u)))
    pair = []
    for value in (a, b):
        x = list(base)
        x[axis] = value
        pair.append(fuzzy(*(torch.tensor([v], dtype=torch.float64) for v in x)).score.item())
    safer, worse = (pair[1], pair[0]) if axis == 0 else (pair[0], pair[1])
    assert worse <= safer + MAX_RISE


def test_extreme_states_are_ordered(fuzzy):
    """Best and worst corners, and the three single-input extremes, are exactly ordered."""
    best = fuzzy(torch.tensor(0.3), torch.tensor(5.0), torch.tensor(0.0)).score
    worst = fuzzy(torch.tensor(1e-4), torch.tensor(1e4), torch.tensor(2.0)).score
    one_bad_input = [(1e-4, 5.0, 0.0), (0.3, 1e4, 0.0), (0.3, 5.0, 2.0)]
    singles = [fuzzy(*(torch.tensor(x) for x in args)).score for args in one_bad_input]
    assert worst < min(singles) and max(singles) < best


def test_complete_monotone_table_is_not_monotone_under_algorithm_2():
    """The inference itself, not only the paper's rules: a complete 125-rule table whose class rises by
    one step per step of any input still yields a score that rises against the grain (docs/safety.md)."""
    peaks = [0.0, 0.25, 0.5, 0.75, 1.0]
    ruspini = [[peaks[max(i - 1, 0)], peaks[i], peaks[min(i + 1, 4)]] for i in range(5)]
    terms = TERMS
    variables = {
        var: {"scale": "linear", "range": [0.0, 1.0], "terms": dict(zip(TERMS[var], ruspini, strict=True))}
        for var in VARS
    }
    rules = []
    for i in range(5):
        for j in range(5):
            for k in range(5):
                safety = i + (4 - j) + (4 - k)  # 0 (worst) .. 12 (best)
                cond = dict(zip(VARS, (terms[VARS[0]][i], terms[VARS[1]][j], terms[VARS[2]][k]), strict=True))
                then = CLASSES[round(safety * 5 / 12)]
                rules.append(
                    {"id": len(rules) + 1, "if": cond, "then": then, "weight": 1.0, "description": "t"}
                )
    classes = dict(zip(CLASSES, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0], strict=True))
    table = RuleBase.from_dict({"variables": variables, "classes": classes, "rules": rules})
    f = FuzzySafety(table, dtype=torch.float64)
    x = torch.linspace(0.0, 1.0, 41, dtype=torch.float64)
    score = f(*torch.meshgrid(x, x, x, indexing="ij")).score
    rises = [worst_rise(score, 0, False), worst_rise(score, 1, True), worst_rise(score, 2, True)]
    assert min(rises) > 1e-3, rises


def test_rule_6_raises_the_score_at_the_worst_configuration(fuzzy):
    """Where emergency_stop (rule 1) and critical (rules 4, 5) are saturated, rule 6's warning grows with
    speed and pulls the average up: the one rise no weight in the paper's policy can cancel."""
    mu, kappa = torch.tensor([1e-4, 1e-4], dtype=torch.float64), torch.tensor([1e4, 1e4], dtype=torch.float64)
    out = fuzzy(mu, kappa, torch.tensor([0.6, 1.0], dtype=torch.float64))
    assert out.activations[:, 0].tolist() == [1.0, 1.0]
    assert out.label.tolist() == [0, 0]
    assert 0.0 < out.score[1] - out.score[0] <= MAX_RISE
