"""Workspace singularity analysis: what thresholds on mu, kappa and sigma_min cost in reach.

The paper sets its thresholds "through extensive workspace analysis"; this module is that analysis.

* Joint space: configurations uniform within the joint limits give the distribution of the metrics
  the arm meets as it moves (percentiles).
* Cartesian space: for each target position, the best metrics of any configuration reaching it. A
  position leaves a 2-D self-motion (q5, phi = q2 + q3 + q4) x 4 branches, and the metrics depend on
  (q2..q5) only (q1 turns the Jacobian, q6 does not move tool0), so ``ik_position`` on a (q5, phi) grid
  gives them exactly up to the grid. The best mu is also taken from ``solve_ik`` (which climbs mu in
  the null space): a cross-check of the solver. By the symmetry about axis 1 the best metrics depend
  on (radius, z) only, so the XZ plane (y = 0) shows all of it; spheres about the shoulder (the 3-D
  shell maps, computed on their own points) confirm the symmetry.
* Proposals: the IK thresholds (the strictest candidate set that keeps ``coverage_min`` of the
  reachable volume solvable) and fuzzy breakpoints (``propose``).

Frames: the controller Base frame; m, rad; metrics of the unscaled tool0 Jacobian.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ur10rl.kinematics.chain import Kinematics, load_kinematics
from ur10rl.kinematics.ik import IKConfig, IKReason, solve_ik
from ur10rl.kinematics.ik.analytic import ik_position
from ur10rl.kinematics.metrics import KAPPA_MAX
from ur10rl.kinematics.model import RobotModel

__all__ = ["ThresholdSet", "WorkspaceConfig", "best_metrics", "propose", "run_analysis"]
__all__ += ["sample_joint_space", "sigma_thresholds"]

METRICS = ("manipulability", "condition_number", "sigma_min")


@dataclass
class PlaneGrid:
    """The XZ plane (y = 0): cell centres ``step`` apart in [x_min, x_max] x [z_min, z_max] (m)."""

    x_min: float
    x_max: float
    z_min: float
    z_max: float
    step: float


@dataclass
class ShellGrid:
    """Spheres of the given radii (m) about the shoulder point (0, 0, d1), sampled in azimuth x elevation."""

    radii: list[float]
    n_azimuth: int
    n_elevation: int


@dataclass
class SelfMotionGrid:
    """Samples of a position target's free angles q5 and phi = q2 + q3 + q4, each over a full turn."""

    n_q5: int
    n_phi: int


@dataclass
class ThresholdSet:
    """A named acceptance set: mu >= mu and kappa <= kappa (its sigma_min threshold is derived)."""

    name: str
    mu: float
    kappa: float


@dataclass
class FuzzyAnchors:
    """Joint-space percentiles that set the data ends of the fuzzy terms (see ``propose``)."""

    mu_top: float
    mu_very_high: float
    kappa_bottom: float
    kappa_excellent: float


@dataclass
class WorkspaceConfig:
    """Schema of ``conf/workspace.yaml`` (that file gives the values and their reasons)."""

    robot: dict[str, Any]  # the conf/robot group (ur10 | ur10e), a RobotModel description
    seed: int
    joint_samples: int
    percentiles: list[float]
    self_motion: SelfMotionGrid
    xz: PlaneGrid
    shell: ShellGrid
    candidates: list[ThresholdSet]
    coverage_min: float
    fuzzy: FuzzyAnchors
    chunk: int
    plots: bool
    ik: IKConfig

    def __post_init__(self) -> None:
        """Validation only (no mutation): one ValueError naming every bad field."""
        xz, sh = self.xz, self.shell
        checks = {
            "joint_samples": self.joint_samples >= 2,
            "percentiles": len(self.percentiles) > 0 and all(0.0 <= p <= 100.0 for p in self.percentiles),
            "self_motion": self.self_motion.n_q5 >= 1 and self.self_motion.n_phi >= 1,
            "xz": xz.step > 0 and xz.x_max - xz.x_min > xz.step and xz.z_max - xz.z_min > xz.step,
            "shell": len(sh.radii) > 0 and min(sh.radii) > 0 and min(sh.n_azimuth, sh.n_elevation) >= 2,
            "candidates": {"emergency", "critical", "warning"} <= {c.name for c in self.candidates},
            "coverage_min": 0.0 <= self.coverage_min <= 1.0,
            "chunk": self.chunk >= 1,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"invalid value for {', '.join(bad)} (see conf/workspace.yaml)")
        self.ik.validated()
        self.model()

    def model(self) -> RobotModel:
        """The robot model of the ``robot`` group (ValueError naming what is wrong with it)."""
        return RobotModel.from_dict(dict(self.robot), where="robot")


def _quantiles(x: np.ndarray, ps: list[float]) -> dict[str, float]:
    x = x[np.isfinite(x)]
    return {f"p{p:g}": float(np.percentile(x, p)) for p in ps} if x.size else {}


def sample_joint_space(kin: Kinematics, n: int, seed: int) -> dict[str, np.ndarray]:
    """n configurations uniform within the joint limits: q (n, 6) rad, tool0 pos (n, 3) m, metrics (n,)."""
    u = torch.rand(n, 6, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    q = kin.q_min.double().cpu() + u * (kin.q_max - kin.q_min).double().cpu()
    m = kin.metrics(q)
    table = {"q": q, "pos": kin.forward(q)[:, :3, 3]} | {k: getattr(m, k) for k in METRICS}
    return {k: v.cpu().numpy() for k, v in table.items()}


def _floor2(x: float) -> float:
    """x rounded down to 2 significant digits (proposals are read by people)."""
    if x <= 0:
        return 0.0
    scale = 10.0 ** (math.floor(math.log10(x)) - 1)
    return float(f"{math.floor(x / scale + 1e-9) * scale:.2g}")


def sigma_thresholds(table: dict[str, np.ndarray], candidates: list[ThresholdSet]) -> dict[str, float]:
    """sigma_min threshold per candidate: (min sigma_max over the joint sample) / kappa, rounded down.

    The Jacobian is square, so sigma_min >= sigma_max / kappa: this is the largest sigma_min threshold
    that removes nothing the kappa threshold keeps; Algorithm 1's third check, kept consistent.
    """
    kappa, smin = table["condition_number"], table["sigma_min"]
    sigma_max_low = float((kappa * smin)[kappa < KAPPA_MAX].min())
    return {c.name: _floor2(sigma_max_low / c.kappa) for c in candidates}


Sets = dict[str, tuple[float, float, float]]


def best_metrics(
    kin: Kinematics, points: np.ndarray, grid: SelfMotionGrid, sets: Sets, ik: IKConfig, chunk: int
) -> dict[str, np.ndarray]:
    """Best achievable metrics at target positions (P, 3) (m, Base frame).

    Args:
        sets: name -> (mu, kappa, sigma_min) thresholds, tested jointly.
        chunk: configurations per batch (memory).

    Returns:
        (P,) arrays: ``mu_best`` (the larger of ``mu_grid``, from the self-motion samples, and
        ``mu_ik``, from ``solve_ik`` with the thresholds off, NaN where it rejects the target),
        ``kappa_min``, ``sigma_best``, bool ``reachable`` and ``in_column``, and bool ``pass_<name>``:
        some configuration meets all three thresholds of the set at once.
    """
    q5 = torch.linspace(-math.pi, math.pi, grid.n_q5 + 1, dtype=torch.float64)[:-1]
    phi = torch.linspace(-math.pi, math.pi, grid.n_phi + 1, dtype=torch.float64)[:-1]
    q5, phi = (x.reshape(-1) for x in torch.meshgrid(q5, phi, indexing="ij"))
    pts = torch.as_tensor(points, dtype=torch.float64).reshape(-1, 3)
    out: dict[str, list[np.ndarray]] = {}
    for p in pts.split(max(1, chunk // (4 * q5.numel()))):
        sol = ik_position(kin, p, q5, phi)
        m, valid = kin.metrics(torch.nan_to_num(sol.q)), sol.valid
        cols = {
            "mu_grid": torch.where(valid, m.manipulability, -math.inf).amax(-1),
            "kappa_min": torch.where(valid, m.condition_number, math.inf).amin(-1),
            "sigma_best": torch.where(valid, m.sigma_min, -math.inf).amax(-1),
            "reachable": valid.any(-1),
        }
        for name, (mu, kappa, sigma) in sets.items():
            ok = (m.manipulability >= mu) & (m.condition_number <= kappa) & (m.sigma_min >= sigma)
            cols[f"pass_{name}"] = (valid & ok).any(-1)
        for k, v in cols.items():
            out.setdefault(k, []).append(v.numpy())
    res = {k: np.concatenate(v) for k, v in out.items()}
    for k in ("mu_grid", "kappa_min", "sigma_best"):
        res[k] = np.where(res["reachable"], res[k], np.nan)
    sol = solve_ik(kin, pts, config=ik, mu_th=0.0, kappa_th=math.inf, sigma_th=0.0)
    res["mu_ik"] = sol.manipulability.numpy()
    res["in_column"] = (sol.reason == IKReason.IN_BASE_COLUMN).numpy()
    res["mu_best"] = np.fmax(res["mu_grid"], res["mu_ik"])
    return res


def _log_terms(
    names: tuple[str, ...], lo: float, mid: float, hi: float, hedge_lo: float, hedge_hi: float
) -> dict:
    """Five triangles (a, b, c) in log10 units: base terms low | medium | high a Ruspini partition of
    [lo, hi] peaking at lo, mid, hi; the two hedges narrower shoulders, down to ``hedge_lo`` and up from
    ``hedge_hi``."""
    lo, mid, hi, hedge_lo, hedge_hi = (round(math.log10(v), 5) for v in (lo, mid, hi, hedge_lo, hedge_hi))
    rows = [[lo, lo, hedge_lo], [lo, lo, mid], [lo, mid, hi], [mid, hi, hi], [hedge_hi, hi, hi]]
    return {"scale": "log10", "range": [lo, hi], "terms": dict(zip(names, rows, strict=True))}


def propose(
    table: dict[str, np.ndarray], plane: dict[str, np.ndarray], x: np.ndarray, cfg: WorkspaceConfig
) -> dict:
    """IK thresholds and fuzzy breakpoints from the joint-space table and the XZ-plane metrics (x: cell x, m).

    Coverage of a candidate set: the share of the reachable volume outside the base column (XZ cells
    weighted by |x|, the volume of revolution) where some configuration meets the set. Proposed IK
    thresholds: the strictest candidate (the last in config order) with coverage >= ``coverage_min``.

    Fuzzy terms, on log10 of the metric (the thresholds are decades apart), in the layout of
    ``conf/safety/fuzzy45.yaml``: a base partition low | medium | high peaking at the range ends and
    at the ``warning`` threshold, plus a "very" hedge at each end. Algorithm 5 gives the ``emergency``
    range end and the ``critical`` hedge; the joint-space percentiles of ``cfg.fuzzy`` give the other
    range end and hedge (mu: the upper ones; kappa: the lower ones).
    """
    usable = plane["reachable"] & ~plane["in_column"]
    w = np.abs(x) * usable
    sigmas = sigma_thresholds(table, cfg.candidates)
    coverage = {
        c.name: float((w * plane[f"pass_{c.name}"]).sum() / max(w.sum(), 1e-12)) for c in cfg.candidates
    }
    ok = [c for c in cfg.candidates if coverage[c.name] >= cfg.coverage_min]
    chosen = ok[-1] if ok else cfg.candidates[0]
    by, fz = {c.name: c for c in cfg.candidates}, cfg.fuzzy
    mu_p = lambda p: float(np.percentile(table["manipulability"], p))  # noqa: E731
    kappa_p = lambda p: float(np.percentile(table["condition_number"], p))  # noqa: E731
    em, cr, wa = by["emergency"], by["critical"], by["warning"]
    mu_names = ("very_low", "low", "medium", "high", "very_high")
    kappa_names = ("excellent", "good", "fair", "poor", "critical")
    fuzzy = {
        "manipulability": _log_terms(mu_names, em.mu, wa.mu, mu_p(fz.mu_top), cr.mu, mu_p(fz.mu_very_high)),
        "condition_number": _log_terms(
            kappa_names, kappa_p(fz.kappa_bottom), wa.kappa, em.kappa, kappa_p(fz.kappa_excellent), cr.kappa
        ),
    }
    ik = {"set": chosen.name, "mu_th": chosen.mu, "kappa_th": chosen.kappa, "sigma_th": sigmas[chosen.name]}
    return {"coverage": coverage, "sigma_thresholds": sigmas, "ik_thresholds": ik, "fuzzy": fuzzy}


def _plane_points(grid: PlaneGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs = np.arange(grid.x_min + grid.step / 2, grid.x_max, grid.step)
    zs = np.arange(grid.z_min + grid.step / 2, grid.z_max, grid.step)
    xx, zz = np.meshgrid(xs, zs)
    return np.stack([xx.ravel(), np.zeros(xx.size), zz.ravel()], -1), xs, zs


def _shell_points(kin: Kinematics, shell: ShellGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (R, E, A, 3) on the spheres, azimuths (A,) and elevations (E,) in rad."""
    az = np.linspace(-np.pi, np.pi, shell.n_azimuth)
    el = np.linspace(-np.pi / 2, np.pi / 2, shell.n_elevation)
    aa, ee = np.meshgrid(az, el)
    unit = np.stack([np.cos(ee) * np.cos(aa), np.cos(ee) * np.sin(aa), np.sin(ee)], -1)
    pts = np.asarray(shell.radii)[:, None, None, None] * unit + np.array([0.0, 0.0, kin.model.d[0]])
    return pts, az, el


def run_analysis(cfg: WorkspaceConfig, out_dir: str | Path) -> dict:
    """The whole analysis; writes workspace.npz, summary.json, summary.md and the PNGs into ``out_dir``."""
    from ur10rl.kinematics.workspace_report import markdown_summary, plot_plane, plot_shell

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kin = load_kinematics(cfg.model(), dtype=torch.float64)
    table = sample_joint_space(kin, cfg.joint_samples, cfg.seed)
    sigmas = sigma_thresholds(table, cfg.candidates)
    sets = {c.name: (c.mu, c.kappa, sigmas[c.name]) for c in cfg.candidates}
    pts, xs, zs = _plane_points(cfg.xz)
    plane = best_metrics(kin, pts, cfg.self_motion, sets, cfg.ik, cfg.chunk)
    spts, az, el = _shell_points(kin, cfg.shell)
    shell = best_metrics(kin, spts, cfg.self_motion, sets, cfg.ik, cfg.chunk)
    usable = plane["reachable"] & ~plane["in_column"]
    both = usable & np.isfinite(plane["mu_ik"]) & (plane["mu_grid"] > 0)
    best_keys = ("mu_best", "kappa_min", "sigma_best")
    summary = {
        "robot": cfg.robot["name"],
        "joint_samples": cfg.joint_samples,
        "seed": cfg.seed,
        "joint_space_percentiles": {k: _quantiles(table[k], cfg.percentiles) for k in METRICS},
        "xz_best_percentiles": {k: _quantiles(plane[k][usable], cfg.percentiles) for k in best_keys},
        "xz_cells": {"total": len(pts), "reachable_outside_column": int(usable.sum())},
        "ik_over_grid_mu": _quantiles(plane["mu_ik"][both] / plane["mu_grid"][both], [0, 1, 50, 100]),
        "proposal": propose(table, plane, pts[:, 0], cfg),
    }
    arrays = {f"joint_{k}": v for k, v in table.items()} | {
        "xz_x": xs,
        "xz_z": zs,
        "shell_az": az,
        "shell_el": el,
    }
    arrays |= {f"xz_{k}": v.reshape(len(zs), len(xs)) for k, v in plane.items()}
    arrays |= {f"shell_{k}": v.reshape(spts.shape[:-1]) for k, v in shell.items()}
    np.savez_compressed(out / "workspace.npz", **arrays)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(markdown_summary(summary, cfg))
    if cfg.plots:
        import matplotlib

        matplotlib.use("Agg")
        plot_plane(arrays, kin, cfg, out)
        plot_shell(arrays, cfg, out)
    return summary
