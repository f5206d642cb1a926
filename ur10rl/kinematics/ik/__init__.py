"""Inverse kinematics: the paper's Algorithm 1 and what it is built from.

    from ur10rl.kinematics.ik import solve_ik
    res = solve_ik(kin, pos)            # pos (*B, 3) m, controller Base frame; res.q[res.ok]

``solve`` (Algorithm 1, batched Levenberg-Marquardt from several starts, verification, selection),
``analytic`` (the UR's closed-form solutions: starts for ``solve``, and ``ik_position`` / ``ik_pose``),
``config`` (``conf/ik/*.yaml``: thresholds, seeding, iterations), ``reference`` (SciPy's least squares
from the same starts: the benchmark and test reference).
"""

from __future__ import annotations

from ur10rl.kinematics.ik.analytic import base_column
from ur10rl.kinematics.ik.solve import (
    IKCandidates,
    IKConfig,
    IKProblem,
    IKReason,
    IKResult,
    IKSeeding,
    ik_candidates,
    ik_problem,
    ik_settings,
    initial_guesses,
    load_ik_config,
    select_best,
    solve_ik,
    verify_candidates,
)

__all__ = [
    "IKCandidates", "IKConfig", "IKProblem", "IKReason", "IKResult", "IKSeeding", "base_column",
    "ik_candidates", "ik_problem", "ik_settings", "initial_guesses", "load_ik_config", "select_best",
    "solve_ik", "verify_candidates",
]  # fmt: skip
