"""The rule file: schema validation, the paper's rules 1-23, the weight policy, the breakpoints."""

from __future__ import annotations

import copy
import math

import pytest
import yaml

from ur10rl.paths import conf_dir
from ur10rl.safety.config import load_safety_config
from ur10rl.safety.rules import CLASSES, TERMS, VARIABLES, RuleBase, RuleBaseError

RULES = conf_dir() / "safety" / "fuzzy45.yaml"

MU, KAPPA, V = "manipulability", "condition_number", "joint_velocity"
# The paper's Appendix, transcribed by hand: (id, conditions, conclusion, weight, description).
PAPER_RULES = [
    (1, {MU: "very_low", KAPPA: "critical"}, "emergency_stop", 1.0, "Critical singularity detected"),
    (2, {MU: "very_low", KAPPA: "poor"}, "critical", 0.9, "Very dangerous configuration"),
    (3, {MU: "low", KAPPA: "critical"}, "critical", 0.9, "High singularity risk"),
    (4, {MU: "very_low"}, "critical", 0.9, "Extremely low manipulability"),
    (5, {KAPPA: "critical"}, "critical", 0.9, "Critical condition number"),
    (6, {V: "very_fast", MU: "low"}, "warning", 0.8, "Fast motion near singularity"),
    (7, {V: "fast", KAPPA: "poor"}, "warning", 0.7, "Fast motion with poor conditioning"),
    (8, {V: "very_fast"}, "warning", 0.5, "High velocity requires caution"),
    (9, {MU: "very_low", V: "fast"}, "emergency_stop", 1.0, "Immediate stop required"),
    (10, {KAPPA: "critical", V: "fast"}, "emergency_stop", 1.0, "Critical conditioning with high speed"),
    (11, {MU: "low", KAPPA: "fair"}, "warning", 0.7, "Moderate singularity proximity"),
    (12, {MU: "medium", KAPPA: "poor"}, "caution", 0.6, "Acceptable but sub-optimal"),
    (13, {MU: "low", V: "very_slow"}, "caution", 0.6, "Low manipulability compensated by slow motion"),
    (14, {MU: "medium", KAPPA: "fair", V: "slow"}, "caution", 0.6, "Balanced but cautious operation"),
    (15, {MU: "high", KAPPA: "good"}, "safe", 0.8, "Good robot configuration"),
    (16, {V: "very_slow", MU: "medium"}, "safe", 0.7, "Slow motion provides safety margin"),
    (17, {V: "slow", KAPPA: "good"}, "safe", 0.6, "Controlled motion with good conditioning"),
    (18, {MU: "high", V: "medium"}, "safe", 0.7, "Good manipulability with moderate speed"),
    (19, {MU: "medium", KAPPA: "good", V: "medium"}, "safe", 0.8, "Well-balanced operation"),
    (20, {MU: "low", KAPPA: "good", V: "slow"}, "caution", 0.7, "Compensated low manipulability"),
    (21, {MU: "very_high", KAPPA: "excellent"}, "optimal", 1.0, "Optimal robot configuration"),
    (
        22,
        {MU: "very_high", KAPPA: "excellent", V: "medium"},
        "optimal",
        1.0,
        "Perfect operational conditions",
    ),
    (23, {MU: "high", KAPPA: "good", V: "slow"}, "optimal", 0.9, "Excellent safe operation"),
]
# The paper's weight policy (Appendix F); it names no range for "safe".
POLICY = {
    "emergency_stop": (1.0, 1.0),
    "critical": (0.8, 0.9),
    "warning": (0.6, 0.7),
    "caution": (0.6, 0.7),
    "optimal": (0.9, 1.0),
}


@pytest.fixture(scope="module")
def raw():
    with open(RULES) as f:
        return yaml.safe_load(f)


@pytest.fixture(scope="module")
def rule_base():
    return RuleBase.load(RULES)


def test_file_has_45_rules_with_unique_ids(rule_base):
    assert [r.id for r in rule_base.rules] == list(range(1, 46))
    assert tuple(rule_base.classes) == CLASSES
    assert list(rule_base.classes.values()) == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]


def test_rules_1_to_23_are_the_papers(rule_base):
    for (rid, cond, then, weight, text), rule in zip(PAPER_RULES, rule_base.rules[:23], strict=True):
        assert rule.id == rid
        assert rule.conditions == cond, rid
        assert list(rule.conditions) == list(cond), f"rule {rid}: conditions not in the paper's order"
        assert rule.conclusion == then, rid
        assert rule.weight == weight, rid
        assert rule.description == text, rid


def test_rules_24_to_45_follow_the_weight_policy(rule_base):
    for rule in rule_base.rules[23:]:
        lo, hi = POLICY.get(rule.conclusion, (0.0, 1.0))
        assert lo <= rule.weight <= hi, f"rule {rule.id}: {rule.conclusion} weight {rule.weight}"
        assert rule.description
    antecedents = [tuple(sorted(r.conditions.items())) for r in rule_base.rules]
    assert len(set(antecedents)) == len(antecedents), "two rules share an antecedent"


def test_breakpoints_sit_on_algorithm_5_thresholds(rule_base):
    """The range ends, medium peaks and hedge ramps are Algorithm 5's numbers (docs/safety.md)."""
    th = load_safety_config().emergency
    mu, kappa = rule_base.variables[MU], rule_base.variables[KAPPA]
    assert mu.scale == kappa.scale == "log10"
    close = lambda x, y: math.isclose(x, math.log10(y), abs_tol=1e-4)  # noqa: E731
    assert close(mu.range[0], th.mu_stop) and close(kappa.range[1], th.kappa_stop)
    assert close(mu.terms["very_low"][2], th.mu_critical) and close(
        kappa.terms["critical"][0], th.kappa_critical
    )
    assert close(mu.terms["medium"][1], th.mu_warning) and close(kappa.terms["fair"][1], th.kappa_warning)
    assert close(mu.terms["low"][2], th.mu_warning) and close(kappa.terms["good"][2], th.kappa_warning)
    assert rule_base.variables[V].terms["very_fast"][0] == th.qd_stop


def test_base_terms_form_a_ruspini_partition(rule_base):
    """low + medium + high = 1 on the whole range (likewise good/fair/poor, slow/medium/fast), and each
    'very' term lies inside its base term."""
    import numpy as np
    from skfuzzy import trimf

    base = {MU: ("low", "medium", "high"), KAPPA: ("good", "fair", "poor"), V: ("slow", "medium", "fast")}
    hedge = {
        MU: (("very_low", "low"), ("very_high", "high")),
        KAPPA: (("excellent", "good"), ("critical", "poor")),
        V: (("very_slow", "slow"), ("very_fast", "fast")),
    }
    for var in VARIABLES:
        v = rule_base.variables[var]
        x = np.linspace(*v.range, 2001)
        total = sum(trimf(x, v.terms[t]) for t in base[var])
        assert np.allclose(total, 1.0, atol=1e-12), var
        for inner, outer in hedge[var]:
            assert np.all(trimf(x, v.terms[inner]) <= trimf(x, v.terms[outer]) + 1e-12), (var, inner)


def _broken(raw, edit):
    bad = copy.deepcopy(raw)
    edit(bad)
    return bad


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r["variables"].update(torque=r["variables"][MU]), "unknown variable 'torque'"),
        (lambda r: r["rules"][4]["if"].update(torque="high"), "rule 5: unknown variable 'torque'"),
        (lambda r: r["rules"][11]["if"].update(manipulability="mediun"), "rule 12: unknown term 'mediun'"),
        (lambda r: r["variables"][KAPPA]["terms"].update(awful=[0, 1, 2]), "unknown term 'awful'"),
        (lambda r: r["rules"][7].update(then="panic"), "rule 8: unknown class 'panic'"),
        (
            lambda r: r["variables"][MU]["terms"].update(low=[-1.0, -2.0, -0.5]),
            "terms.low: a <= b <= c violated",
        ),
        (lambda r: r["rules"][30].update(id=7), "rule 7: duplicate id"),
        (lambda r: r["rules"][2].update(weight=0.0), "rule 3: weight 0.0 outside (0, 1]"),
        (lambda r: r["rules"][2].update(weight=1.2), "rule 3: weight 1.2 outside (0, 1]"),
        (lambda r: r["variables"][V].update(scale="log2"), "joint_velocity.scale"),
        (lambda r: r["variables"][V].update(range=[1.0, 0.0]), "joint_velocity.range"),
        (lambda r: r["rules"][0].update(description=""), "rule 1: description"),
        (lambda r: r.update(classes={"safe": 0.8}), "'classes' must list"),
    ],
)
def test_loader_errors_name_the_culprit(raw, edit, message):
    with pytest.raises(RuleBaseError) as err:
        RuleBase.from_dict(_broken(raw, edit), where="fuzzy45.yaml")
    assert message in str(err.value)
    assert str(err.value).startswith("fuzzy45.yaml")


def test_terms_are_the_schemas(rule_base):
    for var in VARIABLES:
        assert tuple(rule_base.variables[var].terms) == TERMS[var]


def test_every_combination_of_base_terms_has_a_rule(rule_base):
    """Coverage proof: the base terms of each input sum to 1, so at any input one of them is >= 0.5; a
    rule that uses only that combination's base terms then fires at >= 0.5 x its weight."""
    import itertools

    base = {MU: ("low", "medium", "high"), KAPPA: ("good", "fair", "poor"), V: ("slow", "medium", "fast")}
    for combo in itertools.product(*base.values()):
        cell = dict(zip(base, combo, strict=True))
        assert any(all(cell[v] == t for v, t in r.conditions.items()) for r in rule_base.rules), cell
