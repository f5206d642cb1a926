"""The fuzzy rule base as data: ``conf/safety/fuzzy45.yaml`` parsed and validated.

The file fixes the three inputs of the paper's Algorithm 2, their linguistic terms, the six output
classes (most severe first, each with the score Algorithm 2 line 16 averages) and the rules. This
module only reads and checks it; ``fuzzy.py`` evaluates it.

Semantics (fixed): an input is transformed by its ``scale`` (``linear`` or ``log10``), clamped to its
``range`` (scaled units), and each term is a triangular membership function over ``[a, b, c]`` in
scaled units, exactly scikit-fuzzy's ``trimf``. ``joint_velocity`` is the mean of |q̇| over the six
joints (rad/s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any

import yaml

__all__ = ["CLASSES", "SCALES", "TERMS", "VARIABLES", "FuzzyRule", "RuleBase", "RuleBaseError", "Variable"]

#: The inputs of Algorithm 2, in the order ``FuzzySafety`` takes them.
VARIABLES = ("manipulability", "condition_number", "joint_velocity")
#: The five linguistic terms of each input, ordered from low to high input values.
TERMS = {
    "manipulability": ("very_low", "low", "medium", "high", "very_high"),
    "condition_number": ("excellent", "good", "fair", "poor", "critical"),
    "joint_velocity": ("very_slow", "slow", "medium", "fast", "very_fast"),
}
#: The output classes, most severe first (the order of ``FuzzySafety``'s activations and labels).
CLASSES = ("emergency_stop", "critical", "warning", "caution", "safe", "optimal")
SCALES = ("linear", "log10")


class RuleBaseError(ValueError):
    """A rule file that does not follow the schema; the message names the file, rule or term."""


@dataclass(frozen=True)
class Variable:
    """One input: its scale, its clamping range and its terms, all in scaled units.

    Attributes:
        name: one of ``VARIABLES``.
        scale: ``"linear"`` or ``"log10"`` (applied before clamping).
        range: (lo, hi) in scaled units; inputs outside are clamped onto it.
        terms: term name -> (a, b, c) with a <= b <= c, in the order of ``TERMS[name]``.
    """

    name: str
    scale: str
    range: tuple[float, float]
    terms: dict[str, tuple[float, float, float]]


@dataclass(frozen=True)
class FuzzyRule:
    """IF all ``conditions`` (variable -> term) THEN ``conclusion`` with ``weight`` in (0, 1]."""

    id: int
    conditions: dict[str, str]
    conclusion: str
    weight: float
    description: str


@dataclass(frozen=True)
class RuleBase:
    """A validated rule base: variables, class scores (most severe first) and rules (file order)."""

    variables: dict[str, Variable]
    classes: dict[str, float]
    rules: tuple[FuzzyRule, ...]
    source: str = "<dict>"

    @classmethod
    def load(cls, path: str | Path) -> RuleBase:
        """Read and validate a rule YAML file."""
        path = Path(path)
        with open(path) as f:
            raw = yaml.safe_load(f)
        return cls.from_dict(raw, where=str(path))

    @classmethod
    def from_dict(cls, raw: Any, where: str = "<dict>") -> RuleBase:
        """Validate a parsed rule file; raises ``RuleBaseError`` naming what is wrong."""
        if not isinstance(raw, Mapping):
            raise RuleBaseError(f"{where}: expected a mapping with 'variables', 'classes' and 'rules'")
        _keys(raw, {"variables", "classes", "rules"}, where, required=True)
        variables = _variables(raw["variables"], where)
        classes = _classes(raw["classes"], where)
        rules = _rules(raw["rules"], variables, classes, where)
        return cls(variables, classes, rules, where)


def _keys(raw: Mapping, allowed: set[str], where: str, required: bool = False) -> None:
    unknown = sorted(set(map(str, raw)) - allowed)
    if unknown:
        raise RuleBaseError(f"{where}: unknown key(s) {unknown}; expected {sorted(allowed)}")
    if required:
        missing = sorted(allowed - set(map(str, raw)))
        if missing:
            raise RuleBaseError(f"{where}: missing key(s) {missing}")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RuleBaseError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _variables(raw: Any, where: str) -> dict[str, Variable]:
    if not isinstance(raw, Mapping):
        raise RuleBaseError(f"{where}: 'variables' must be a mapping of {list(VARIABLES)}")
    for name in raw:
        if name not in VARIABLES:
            raise RuleBaseError(f"{where}: unknown variable {name!r}; expected one of {list(VARIABLES)}")
    out = {}
    for name in VARIABLES:
        at = f"{where}: variables.{name}"
        if name not in raw:
            raise RuleBaseError(f"{where}: variable {name!r} is missing")
        spec = raw[name]
        if not isinstance(spec, Mapping):
            raise RuleBaseError(f"{at}: expected a mapping with scale, range and terms")
        _keys(spec, {"scale", "range", "terms"}, at, required=True)
        if spec["scale"] not in SCALES:
            raise RuleBaseError(f"{at}.scale: {spec['scale']!r} is not one of {list(SCALES)}")
        rng = spec["range"]
        if not isinstance(rng, list | tuple) or len(rng) != 2:
            raise RuleBaseError(f"{at}.range: expected [lo, hi], got {rng!r}")
        lo, hi = (_number(v, f"{at}.range") for v in rng)
        if not lo < hi:
            raise RuleBaseError(f"{at}.range: lo {lo} must be below hi {hi}")
        terms = spec["terms"]
        if not isinstance(terms, Mapping):
            raise RuleBaseError(f"{at}.terms: expected a mapping term -> [a, b, c]")
        for term in terms:
            if term not in TERMS[name]:
                raise RuleBaseError(f"{at}.terms: unknown term {term!r}; expected {list(TERMS[name])}")
        parsed = {}
        for term in TERMS[name]:
            if term not in terms:
                raise RuleBaseError(f"{at}.terms: term {term!r} is missing")
            abc = terms[term]
            if not isinstance(abc, list | tuple) or len(abc) != 3:
                raise RuleBaseError(f"{at}.terms.{term}: expected [a, b, c], got {abc!r}")
            a, b, c = (_number(v, f"{at}.terms.{term}") for v in abc)
            if not a <= b <= c:
                raise RuleBaseError(f"{at}.terms.{term}: a <= b <= c violated by [{a}, {b}, {c}]")
            if not a < c:
                raise RuleBaseError(
                    f"{at}.terms.{term}: a < c required (a spike is not a term), got [{a}, {b}, {c}]"
                )
            parsed[term] = (a, b, c)
        out[name] = Variable(name, str(spec["scale"]), (lo, hi), parsed)
    return out


def _classes(raw: Any, where: str) -> dict[str, float]:
    if not isinstance(raw, Mapping) or tuple(raw) != CLASSES:
        got = list(raw) if isinstance(raw, Mapping) else raw
        raise RuleBaseError(
            f"{where}: 'classes' must list {list(CLASSES)} in this order (most severe first), got {got}"
        )
    scores = {name: _number(raw[name], f"{where}: classes.{name}") for name in CLASSES}
    values = list(scores.values())
    if any(not 0.0 <= s <= 1.0 for s in values) or any(x >= y for x, y in pairwise(values)):
        raise RuleBaseError(
            f"{where}: class scores must rise strictly within [0, 1] from the most severe, got {scores}"
        )
    return scores


def _rules(
    raw: Any, variables: dict[str, Variable], classes: dict[str, float], where: str
) -> tuple[FuzzyRule, ...]:
    if not isinstance(raw, list) or not raw:
        raise RuleBaseError(f"{where}: 'rules' must be a non-empty list")
    seen: dict[int, int] = {}
    out = []
    for pos, spec in enumerate(raw):
        at = f"{where}: rules[{pos}]"
        if not isinstance(spec, Mapping):
            raise RuleBaseError(f"{at}: expected a mapping with id, if, then, weight, description")
        _keys(spec, {"id", "if", "then", "weight", "description"}, at, required=True)
        rid = spec["id"]
        if isinstance(rid, bool) or not isinstance(rid, int):
            raise RuleBaseError(f"{at}: id must be an integer, got {rid!r}")
        at = f"{where}: rule {rid}"
        if rid in seen:
            raise RuleBaseError(f"{at}: duplicate id (rules[{seen[rid]}] and rules[{pos}])")
        seen[rid] = pos
        cond = spec["if"]
        if not isinstance(cond, Mapping) or not cond:
            raise RuleBaseError(f"{at}: 'if' must map at least one variable to a term, got {cond!r}")
        for var, term in cond.items():
            if var not in variables:
                raise RuleBaseError(f"{at}: unknown variable {var!r}; expected one of {list(VARIABLES)}")
            if term not in variables[var].terms:
                raise RuleBaseError(f"{at}: unknown term {term!r} for {var}; expected {list(TERMS[var])}")
        if spec["then"] not in classes:
            raise RuleBaseError(f"{at}: unknown class {spec['then']!r}; expected one of {list(CLASSES)}")
        weight = _number(spec["weight"], f"{at}: weight")
        if not 0.0 < weight <= 1.0:
            raise RuleBaseError(f"{at}: weight {weight} outside (0, 1]")
        if not isinstance(spec["description"], str) or not spec["description"].strip():
            raise RuleBaseError(f"{at}: description must be a non-empty string")
        conditions = {str(k): str(v) for k, v in cond.items()}
        out.append(FuzzyRule(rid, conditions, str(spec["then"]), weight, spec["description"].strip()))
    return tuple(out)
