"""Safety layer: the 45-rule fuzzy assessment (Algorithm 2), Algorithm 5's emergency response and
the action safety filter that sits between every policy and every robot.

    from ur10rl.safety import FuzzySafety, SafetyFilter, emergency_response
    fuzzy = FuzzySafety.default()                      # conf/safety/fuzzy45.yaml
    out = fuzzy(mu, kappa, qd, hard=False)             # activations (*B, 6), score (*B,), label (*B,)
    r = emergency_response(mu, kappa, qd)              # .response (Response), .scale, .rate_hz
    safety_filter = SafetyFilter.default("ur10", dt=0.05)
    qd_safe, info = safety_filter(q, qd_cmd)           # (B, 6) rad/s, reasons for logging

Everything evaluated per step (hard fuzzy mode, ``emergency_response``, ``SafetyFilter.forward``) is
TorchScript-scriptable. Design and the monotonicity analysis: docs/safety.md.
"""

from __future__ import annotations

from ur10rl.safety.config import SafetyConfig, load_safety_config
from ur10rl.safety.emergency import EmergencyResult, EmergencyThresholds, Response, emergency_response
from ur10rl.safety.filter import SafetyFilter
from ur10rl.safety.fuzzy import FuzzyOutput, FuzzySafety
from ur10rl.safety.rules import CLASSES, RuleBase, RuleBaseError

__all__ = [
    "CLASSES",
    "EmergencyResult",
    "EmergencyThresholds",
    "FuzzyOutput",
    "FuzzySafety",
    "Response",
    "RuleBase",
    "RuleBaseError",
    "SafetyConfig",
    "SafetyFilter",
    "emergency_response",
    "load_safety_config",
]
