"""An independent reference for the tests: the standard DH chain in NumPy, straight from REFERENCE §1."""

from __future__ import annotations

import numpy as np

# REFERENCE §1 (Universal Robots' published values); alpha shared by both models.
DH = {
    "ur10": {"d": [0.1273, 0, 0, 0.163941, 0.1157, 0.0922], "a": [0, -0.612, -0.5723, 0, 0, 0]},
    "ur10e": {"d": [0.1807, 0, 0, 0.17415, 0.11985, 0.11655], "a": [0, -0.6127, -0.57155, 0, 0, 0]},
}
ALPHA = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """A = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]]
    )


def dh_frames(q: np.ndarray, robot: str = "ur10") -> list[np.ndarray]:
    """DH frames 0..6 (frame 6 = tool0) in the Base frame for one configuration q (6,)."""
    p = DH[robot]
    frames = [np.eye(4)]
    for i in range(6):
        frames.append(frames[-1] @ dh_matrix(q[i], p["d"][i], p["a"][i], ALPHA[i]))
    return frames


def dh_fk(q: np.ndarray, robot: str = "ur10") -> np.ndarray:
    return dh_frames(q, robot)[-1]


def closed_form_det(q: np.ndarray, robot: str = "ur10") -> float:
    """det J = a2·a3·s3·s5·(a2·c2 + a3·c23 + d5·s234) (REFERENCE §2)."""
    p = DH[robot]
    a2, a3, d5 = p["a"][1], p["a"][2], p["d"][4]
    shoulder = a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2]) + d5 * np.sin(q[1] + q[2] + q[3])
    return a2 * a3 * np.sin(q[2]) * np.sin(q[4]) * shoulder


def shoulder_singular_q(q2: float = -np.pi / 2, q3: float = 0.1, robot: str = "ur10") -> np.ndarray:
    """A configuration on the shoulder locus a2·c2 + a3·c23 + d5·s234 = 0 (q1, q5, q6 free)."""
    p = DH[robot]
    a2, a3, d5 = p["a"][1], p["a"][2], p["d"][4]
    s234 = -(a2 * np.cos(q2) + a3 * np.cos(q2 + q3)) / d5
    q234 = np.arcsin(s234)
    return np.array([0.3, q2, q3, q234 - q2 - q3, 1.2, 0.4])
