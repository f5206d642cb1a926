"""``FuzzySafety``: the paper's Algorithm 2 as a batched ``nn.Module``, hard and soft.

Hard mode is Algorithm 2 exactly: triangular memberships (scikit-fuzzy's ``trimf``), min over a
rule's conditions, times its weight, max per class, score = sum(A_i s_i) / sum(A_i), label = argmax A
with ties to the more severe class (classes are stored most severe first and the first maximum
wins). Where no rule fires the result is ``critical`` with critical's score.

Soft mode replaces every min / max by a smooth, monotone counterpart with temperature ``tau``
(membership units) and tends to hard mode as ``tau -> 0`` (the gap is about 2 tau in score):

* membership: the tent 1 - max(-(x - b) / (b - a), (x - b) / (c - b)) clipped at 0 by
  ``tau * softplus(. / tau)`` instead of ``relu`` (so it has a gradient outside (a, c) too);
* t-norm: -tau log(mean_k exp(-m_k / tau)) over the rule's own conditions, in [min, mean];
* aggregation: tau log(mean_r exp(s_r / tau)) over the class's rules, in [max - tau log R, max].

The term parameters (a, b, c) are learnable; ``abc = cummax(abc_raw)`` keeps a <= b <= c.

Inputs are batched (*B,): manipulability (unscaled J, m^3 rad^-3 in effect), condition number and the
joint speed, either the mean |qd| (*B,) in rad/s or the joint velocities (*B, n) it is taken from.
Non-finite inputs (NaN, +-inf) are read as the worst value of their variable, so a NaN never rates
a state safe. The module computes in its own dtype and device (``dtype`` at construction, ``.to``).

No ``from __future__ import annotations`` here: TorchScript cannot resolve the ``FuzzyOutput``
NamedTuple from a postponed (string) annotation.
"""

import math
from pathlib import Path
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ur10rl.safety.rules import CLASSES, TERMS, VARIABLES, RuleBase

__all__ = ["FuzzyOutput", "FuzzySafety"]


class FuzzyOutput(NamedTuple):
    """Result of one evaluation.

    Attributes:
        activations: (*B, 6) class activations A, most severe class first (``CLASSES`` order).
        score: (*B,) safety score in [0, 1] (0 = emergency stop, 1 = optimal).
        label: (*B,) int64 index into ``CLASSES``.
    """

    activations: Tensor
    score: Tensor
    label: Tensor


class FuzzySafety(nn.Module):
    """The fuzzy safety layer of a ``RuleBase``.

    Args:
        rule_base: validated rules and terms (``RuleBase.load("conf/safety/fuzzy45.yaml")``).
        temperature: default soft-mode temperature tau, in membership units.
        min_width: soft mode's floor on b - a and c - b (scaled units), so slopes stay finite.
        dtype: of the parameters and buffers, built from the file's numbers (``.double()`` on a
            float32 module would keep float32's rounding of them).
    """

    num_terms: int
    num_classes: int
    critical_index: int
    steep: float
    chunk: int
    fast_tau: float

    def __init__(
        self,
        rule_base: RuleBase,
        temperature: float = 0.05,
        min_width: float = 1.0e-3,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        if not temperature > 0.0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        self.rule_base = rule_base
        self.temperature = float(temperature)
        self.min_width = float(min_width)
        self.steep = 1.0e30  # hard-mode slope of a vertical edge (a == b): finite, so 0 * slope = 0
        self.chunk = 4096  # batch columns per pass: the (rules, chunk) intermediates stay in cache
        self.fast_tau = 0.02  # from here on soft mode needs no overflow shifts (exp(1 / 0.02) = 5e21)
        self.num_classes = len(CLASSES)
        self.critical_index = CLASSES.index("critical")

        def buffer(name: str, value: Tensor) -> None:
            self.register_buffer(name, value, persistent=False)

        # Terms in VARIABLES x TERMS order, then the constant "any" term (slopes 0, membership 1) that
        # fills the unused condition slots of a rule.
        names = [(v, t) for v in VARIABLES for t in TERMS[v]]
        self.term_names = names
        self.num_terms = len(names)
        self.abc_raw = nn.Parameter(
            torch.tensor([rule_base.variables[v].terms[t] for v, t in names], dtype=dtype)
        )
        buffer("term_var", torch.tensor([VARIABLES.index(v) for v, _ in names] + [0]))
        buffer("real_term", (torch.arange(self.num_terms + 1) < self.num_terms).to(dtype).unsqueeze(1))

        # Inputs: range (scaled units), log10 or not, a raw-unit floor below the range for a finite log
        # and gradient, and the value a non-finite input is read as (the dangerous end).
        ranges = [rule_base.variables[v].range for v in VARIABLES]
        log10 = [rule_base.variables[v].scale == "log10" for v in VARIABLES]
        floor = [0.5 * 10.0 ** r[0] if s else 1.0e-30 for r, s in zip(ranges, log10, strict=True)]
        buffer("lo", torch.tensor([[r[0]] for r in ranges], dtype=dtype))
        buffer("hi", torch.tensor([[r[1]] for r in ranges], dtype=dtype))
        buffer("log_scale", torch.tensor([[s] for s in log10]))
        buffer("log_floor", torch.tensor([[f] for f in floor], dtype=dtype))
        buffer("nan_fill", torch.tensor([[0.0], [math.inf], [math.inf]], dtype=dtype))

        # Rules in file order: three condition slots (term index, num_terms = "any"), weight, class.
        rules = rule_base.rules
        self.rule_ids = [r.id for r in rules]
        index = torch.full((3, len(rules)), self.num_terms, dtype=torch.long)
        for j, rule in enumerate(rules):
            for var, term in rule.conditions.items():
                index[VARIABLES.index(var), j] = names.index((var, term))
        buffer("cond_index", index.reshape(-1))
        buffer("cond_mask", (index < self.num_terms).to(dtype).unsqueeze(-1))
        buffer("cond_count", (index < self.num_terms).sum(0).to(dtype).unsqueeze(-1))
        buffer("weight", torch.tensor([r.weight for r in rules], dtype=dtype).unsqueeze(-1))
        buffer("rule_class", torch.tensor([CLASSES.index(r.conclusion) for r in rules]))
        counts = [sum(r.conclusion == c for r in rules) for c in CLASSES]
        buffer("class_count", torch.tensor(counts, dtype=dtype).clamp(min=1.0).unsqueeze(-1))
        buffer("class_scores", torch.tensor([rule_base.classes[c] for c in CLASSES], dtype=dtype))

    @classmethod
    def from_yaml(
        cls, path: str | Path, temperature: float = 0.05, dtype: torch.dtype = torch.float32
    ) -> "FuzzySafety":
        """Build from a rule file such as ``conf/safety/fuzzy45.yaml``."""
        return cls(RuleBase.load(path), temperature=temperature, dtype=dtype)

    @classmethod
    def from_config(cls, cfg, dtype: torch.dtype = torch.float32) -> "FuzzySafety":
        """Build from the ``fuzzy`` node of a safety config (``conf/safety/default.yaml``)."""
        from ur10rl.safety.config import FuzzyConfig, as_config

        fuzzy = as_config(cfg, FuzzyConfig)
        return cls.from_yaml(fuzzy.rules_path(), temperature=fuzzy.temperature, dtype=dtype)

    @classmethod
    def default(cls, dtype: torch.dtype = torch.float32) -> "FuzzySafety":
        """The layer of ``conf/safety/default.yaml`` (the 45 rules of ``fuzzy45.yaml``)."""
        from ur10rl.safety.config import load_safety_config

        return cls.from_config(load_safety_config().fuzzy, dtype=dtype)

    @torch.jit.export
    def abc(self) -> Tensor:
        """Term parameters (T, 3) with a <= b <= c, in scaled units (``term_names`` order)."""
        return torch.cummax(self.abc_raw, 1)[0]

    def _scaled(self, x: Tensor) -> Tensor:
        """(3, N) raw inputs -> scaled and clamped to each variable's range."""
        x = torch.where(x.abs() < float("inf"), x, self.nan_fill)  # NaN and +-inf -> the worst value
        x = torch.where(self.log_scale, torch.log10(torch.maximum(x, self.log_floor)), x)
        return torch.clamp(x, min=self.lo, max=self.hi)

    def _slopes(self, hard: bool) -> tuple[Tensor, Tensor, Tensor]:
        """Peaks b and inverse widths 1 / (b - a), 1 / (c - b), each (T + 1, 1), the "any" row 0.

        Hard mode gives a vertical edge (a == b) the slope 1e30: finite, so 0 * slope = 0 and the
        membership at x == b is exactly 1, as in ``trimf``. Soft mode floors widths at ``min_width``.
        """
        abc = self.abc()
        floor = 1.0 / self.steep if hard else self.min_width
        inv = 1.0 / torch.clamp(abc[:, 1:] - abc[:, :2], min=floor)
        table = torch.cat([torch.cat([abc[:, 1:2], inv], 1), torch.zeros_like(abc[:1])], 0)
        return table[:, 0:1], table[:, 1:2], table[:, 2:3]

    def _memberships(
        self, x: Tensor, slopes: tuple[Tensor, Tensor, Tensor], hard: bool, tau: float
    ) -> Tensor:
        """(3, N) scaled inputs -> (T + 1, N) term memberships, the last row the "any" term."""
        b, left, right = slopes
        d = x.index_select(0, self.term_var) - b
        tent = 1.0 - torch.maximum(-d * left, d * right)
        return torch.relu(tent) if hard else tau * F.softplus(tent / tau)

    def _activations(self, m: Tensor, hard: bool, tau: float) -> Tensor:
        """(T + 1, N) memberships -> (6, N) class activations (max, or log-mean-exp, per class)."""
        n = m.shape[1]
        n_rules = self.rule_class.shape[0]
        per_class = self.rule_class.unsqueeze(1).expand(n_rules, n)
        zeros = torch.zeros(self.num_classes, n, dtype=m.dtype, device=m.device)
        if hard:
            g = m.index_select(0, self.cond_index).reshape(3, n_rules, n)
            return zeros.scatter_reduce_(0, per_class, g.amin(0) * self.weight, "amax")  # strengths >= 0
        inv_tau = 1.0 / tau
        if tau >= self.fast_tau:
            # exp(-m / tau) once per term ("any" row set to 0); safe from overflow for tau >= fast_tau
            e = torch.exp(-m * inv_tau) * self.real_term
            g = e.index_select(0, self.cond_index).reshape(3, n_rules, n).sum(0)
            s = -tau * torch.log(g / self.cond_count) * self.weight
            top = torch.zeros_like(zeros)
            sums = zeros.index_add_(0, self.rule_class, torch.exp(s * inv_tau))
        else:
            # small tau: shift by the rule's minimum (t-norm) and by the class maximum (aggregation)
            g = m.index_select(0, self.cond_index).reshape(3, n_rules, n)
            low = (g + 1.0e3 * (1.0 - self.cond_mask)).amin(0)
            e = (self.cond_mask * torch.exp((low - g) * inv_tau)).sum(0)
            s = (low - tau * torch.log(e / self.cond_count)) * self.weight
            top = zeros.clone().scatter_reduce_(0, per_class, s, "amax")
            sums = zeros.index_add_(
                0, self.rule_class, torch.exp((s - top.index_select(0, self.rule_class)) * inv_tau)
            )
        # a class with rules has sums >= 1 (its largest term is exp(0) or more); one without gets 0
        return top + tau * torch.log(torch.clamp(sums, min=1.0) / self.class_count)

    def forward(
        self,
        manipulability: Tensor,
        condition_number: Tensor,
        joint_velocity: Tensor,
        hard: bool = True,
        temperature: float | None = None,
    ) -> FuzzyOutput:
        """Evaluate the rule base.

        Args:
            manipulability: (*B,) Yoshikawa's mu = |det J|.
            condition_number: (*B,) kappa = sigma_max / sigma_min.
            joint_velocity: (*B,) mean |qd| in rad/s, or (*B, n) joint velocities (rad/s) to average.
            hard: Algorithm 2 exactly (True) or the differentiable soft mode (False).
            temperature: soft-mode tau; None uses the module's default.

        Returns:
            ``FuzzyOutput`` with activations (*B, 6), score (*B,), label (*B,), in the module's dtype.
        """
        if joint_velocity.dim() == manipulability.dim() + 1:
            joint_velocity = joint_velocity.abs().mean(-1)
        mu, kappa, speed = torch.broadcast_tensors(manipulability, condition_number, joint_velocity)
        batch = list(mu.shape)
        x = torch.stack([mu.reshape(-1), kappa.reshape(-1), speed.reshape(-1)], 0).to(self.abc_raw.dtype)
        tau = self.temperature if temperature is None else temperature
        x = self._scaled(x)
        slopes = self._slopes(hard)
        n = x.shape[1]
        if n <= self.chunk:
            acts = self._activations(self._memberships(x, slopes, hard, tau), hard, tau)
        else:
            parts: list[Tensor] = []
            for i in range(0, n, self.chunk):
                m = self._memberships(x[:, i : i + self.chunk], slopes, hard, tau)
                parts.append(self._activations(m, hard, tau))
            acts = torch.cat(parts, 1)
        total = acts.sum(0)
        fired = total > 0.0
        score = torch.matmul(self.class_scores, acts) / torch.clamp(total, min=1.0e-30)
        score = torch.where(fired, score, self.class_scores[self.critical_index])
        # max(0).indices is the first maximum, like argmax, and several times faster over dim 0
        label = torch.where(fired, acts.max(0)[1], self.critical_index)
        act_shape = list(batch)
        act_shape.append(self.num_classes)
        return FuzzyOutput(acts.t().reshape(act_shape), score.reshape(batch), label.reshape(batch))
