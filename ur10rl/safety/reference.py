"""The rule base as a scikit-fuzzy ``ControlSystem``: the independent twin the tests and the benchmark use.

scikit-fuzzy is a dev dependency (``.[dev]``); it is imported only when this is called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["skfuzzy_control_system"]


def skfuzzy_control_system(spec: dict[str, Any], samples: int = 201):
    """(ControlSystemSimulation, Consequent) of a parsed ``fuzzy45.yaml``; inputs in its scaled units.

    Each input's universe holds every term breakpoint plus ``samples`` points across its range, so
    scikit-fuzzy's interpolated memberships are exact at the breakpoints. The consequent has one
    narrow triangle per class; only its class memberships (rule firing) are meant to be compared.
    """
    from skfuzzy import control as ctrl
    from skfuzzy import trimf

    ants = {}
    for var, v in spec["variables"].items():
        points = {p for abc in v["terms"].values() for p in abc} | set(np.linspace(*v["range"], samples))
        ants[var] = ctrl.Antecedent(np.array(sorted(points)), var)
        for term, abc in v["terms"].items():
            ants[var][term] = trimf(ants[var].universe, abc)
    out = ctrl.Consequent(np.linspace(0.0, 1.0, 101), "safety")
    for name, s in spec["classes"].items():
        out[name] = trimf(out.universe, [max(s - 0.1, 0.0), s, min(s + 0.1, 1.0)])
    rules = []
    for r in spec["rules"]:
        terms = [ants[var][t] for var, t in r["if"].items()]
        antecedent = terms[0]
        for t in terms[1:]:
            antecedent = antecedent & t
        rules.append(ctrl.Rule(antecedent, out[r["then"]] % r["weight"]))
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules)), out
