"""The workspace analysis's report: the Markdown summary and the PNG maps (matplotlib, Agg, lazily)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ur10rl.kinematics.chain import Kinematics
from ur10rl.kinematics.ik import base_column

if TYPE_CHECKING:
    from ur10rl.kinematics.workspace import WorkspaceConfig

__all__ = ["markdown_summary", "plot_plane", "plot_shell"]


def markdown_summary(summary: dict, cfg: WorkspaceConfig) -> str:
    ps, prop = cfg.percentiles, summary["proposal"]
    head = ["| metric | " + " | ".join(f"p{p:g}" for p in ps) + " |", "|---" * (len(ps) + 1) + "|"]
    row = lambda name, q: f"| {name} | " + " | ".join(f"{q.get(f'p{p:g}', math.nan):.3g}" for p in ps) + " |"  # noqa: E731
    n = summary["joint_samples"]
    lines = [f"# Workspace analysis: {summary['robot']}", ""]
    lines += [f"Joint space: {n} configurations uniform within the limits (seed {cfg.seed}).", "", *head]
    lines += [row(k, v) for k, v in summary["joint_space_percentiles"].items()]
    lines += [
        "",
        "Best achievable per target over the reachable XZ cells outside the base column:",
        "",
        *head,
    ]
    lines += [row(k, v) for k, v in summary["xz_best_percentiles"].items()]
    lines += [
        "",
        "| candidate | mu >= | kappa <= | sigma_min >= | coverage of the reachable volume |",
        "|---" * 5 + "|",
    ]
    for c in cfg.candidates:
        sig, cov = prop["sigma_thresholds"][c.name], prop["coverage"][c.name]
        lines.append(f"| {c.name} | {c.mu:g} | {c.kappa:g} | {sig:g} | {100 * cov:.1f}% |")
    ik = prop["ik_thresholds"]
    th = f"mu_th {ik['mu_th']:g}, kappa_th {ik['kappa_th']:g}, sigma_th {ik['sigma_th']:g}"
    lines += [
        "",
        f"Proposed IK thresholds ({ik['set']}): {th}.",
        "",
        "Fuzzy terms (a, b, c), log10 units:",
        "",
    ]
    for key, spec in prop["fuzzy"].items():
        terms = ", ".join(f"{n} {tuple(v)}" for n, v in spec["terms"].items())
        lines.append(f"- {key}, range {spec['range']}: {terms}")
    return "\n".join(lines) + "\n"


def plot_plane(arrays: dict[str, np.ndarray], kin: Kinematics, cfg: WorkspaceConfig, out: Path) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.patches import Rectangle

    x, z, h = arrays["xz_x"], arrays["xz_z"], cfg.xz.step / 2
    extent = (x[0] - h, x[-1] + h, z[0] - h, z[-1] + h)
    radius, top = base_column(kin)
    note = (
        "dark rim: elbow singularity (arm stretched); dark axis: shoulder singularity; hatched: base column"
    )
    mu_levels, kappa_levels = sorted(c.mu for c in cfg.candidates), sorted(c.kappa for c in cfg.candidates)
    specs = [
        (
            "manipulability",
            "xz_mu_best",
            Normalize(0.0, 0.36),
            "viridis",
            "w",
            mu_levels,
            "best achievable mu",
        ),
        (
            "condition",
            "xz_kappa_min",
            LogNorm(4.0, 1e3),
            "magma_r",
            "k",
            kappa_levels,
            "lowest condition number",
        ),
    ]
    for tag, key, norm, cmap, ink, levels, label in specs:
        fig, ax = plt.subplots(figsize=(7.5, 6.5), dpi=110)
        im = ax.imshow(arrays[key], origin="lower", extent=extent, cmap=cmap, norm=norm)
        fig.colorbar(im, ax=ax, shrink=0.85, label=f"{label} (unscaled J)")
        cs = ax.contour(x, z, arrays[key], levels=levels, colors=ink, linewidths=0.8)
        ax.clabel(cs, fmt="%g", fontsize=8)
        col = Rectangle(
            (-radius, extent[2]), 2 * radius, top - extent[2], fill=False, hatch="//", ec=ink, lw=0.8
        )
        ax.add_patch(col)
        ax.plot([0], [kin.model.d[0]], "+", color=ink, ms=8)
        ax.set(xlabel="x (m, Base frame, y = 0)", ylabel="z (m)", aspect="equal")
        title = f"{cfg.robot['name']}: {label} per target, XZ plane (contours: candidate thresholds)"
        ax.set_title(f"{title}\n{note}", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / f"workspace_xz_{tag}.png")
        plt.close(fig)


def plot_shell(arrays: dict[str, np.ndarray], cfg: WorkspaceConfig, out: Path) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize

    ext = (-180.0, 180.0, -90.0, 90.0)
    rows = len(cfg.shell.radii)
    fig, axes = plt.subplots(rows, 2, figsize=(11, 2.9 * rows + 0.6), dpi=110, squeeze=False)
    for i, r in enumerate(cfg.shell.radii):
        for ax, key, norm, cmap, label in (
            (axes[i, 0], "shell_mu_best", Normalize(0.0, 0.36), "viridis", "best achievable mu"),
            (axes[i, 1], "shell_kappa_min", LogNorm(4.0, 1000.0), "magma_r", "lowest condition number"),
        ):
            im = ax.imshow(arrays[key][i], origin="lower", extent=ext, cmap=cmap, norm=norm, aspect="auto")
            fig.colorbar(im, ax=ax, label=label)
            ax.set(
                title=f"sphere r = {r:g} m about the shoulder",
                xlabel="azimuth (deg)",
                ylabel="elevation (deg)",
            )
    fig.suptitle(
        f"{cfg.robot['name']}: best metrics on 3-D shells (white: unreachable; poles: axis 1)", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(out / "workspace_shell.png")
    plt.close(fig)
