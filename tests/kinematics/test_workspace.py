"""The workspace analysis and its ``ur10rl-workspace`` entry point, on tiny samples."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from dh_reference import closed_form_det
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

import ur10rl.cli.workspace as cli
from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.workspace import WorkspaceConfig, best_metrics, run_analysis, sample_joint_space
from ur10rl.paths import conf_dir

TINY = [
    "joint_samples=3000",
    "xz.step=0.2",
    "shell.n_azimuth=7",
    "shell.n_elevation=5",
    "self_motion.n_q5=4",
    "self_motion.n_phi=8",
]


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose(config_name="workspace", overrides=overrides)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("workspace")
    settings = cli.settings(_compose(TINY))
    assert isinstance(settings, WorkspaceConfig)
    return out, run_analysis(settings, out)


def test_outputs_are_well_formed(tiny_run):
    out, summary = tiny_run
    for name in ("workspace.npz", "summary.json", "summary.md"):
        assert (out / name).stat().st_size > 0
    for name in ("workspace_xz_manipulability.png", "workspace_xz_condition.png", "workspace_shell.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "summary.json").read_text()) == summary
    data = np.load(out / "workspace.npz")
    nz, nx = len(data["xz_z"]), len(data["xz_x"])
    assert data["xz_mu_best"].shape == (nz, nx) and data["joint_q"].shape == (3000, 6)
    assert data["shell_mu_best"].shape == (3, 5, 7)
    for table in summary["joint_space_percentiles"].values():
        values = list(table.values())
        assert values == sorted(values)
    prop = summary["proposal"]
    assert all(0.0 <= c <= 1.0 for c in prop["coverage"].values())
    assert prop["ik_thresholds"]["set"] in prop["coverage"]
    assert "Proposed IK thresholds" in (out / "summary.md").read_text()


def test_fuzzy_terms_partition_and_hedges(tiny_run):
    def member(x, a, b, c):
        up = np.ones_like(x) if b == a else np.clip((x - a) / (b - a), 0, 1)
        down = np.ones_like(x) if c == b else np.clip((c - x) / (c - b), 0, 1)
        return np.where(x <= b, up, down)

    for spec in tiny_run[1]["proposal"]["fuzzy"].values():
        lo, hi = spec["range"]
        xs = np.linspace(lo, hi, 501)
        m = [member(xs, *t) for t in spec["terms"].values()]
        assert np.allclose(m[1] + m[2] + m[3], 1.0)  # the base terms: a Ruspini partition
        assert (m[0] <= m[1] + 1e-12).all() and (m[4] <= m[3] + 1e-12).all()  # hedges inside their base term
        assert lo < spec["terms"][list(spec["terms"])[2]][1] < hi


def test_best_metrics_are_at_least_those_of_the_source_configuration():
    kin = load_kinematics("ur10", dtype=torch.float64)
    table = sample_joint_space(kin, 60, seed=3)
    settings = cli.settings(_compose(TINY))
    res = best_metrics(kin, table["pos"], settings.self_motion, {}, settings.ik, chunk=100000)
    mu_source = np.abs([closed_form_det(q) for q in table["q"]])
    usable = ~res["in_column"]
    assert res["reachable"].all()
    assert (res["mu_best"][usable] >= 0.98 * mu_source[usable]).all()


def test_unknown_keys_and_bad_values_are_rejected():
    with pytest.raises(ConfigCompositionException, match="joint_sample"):
        _compose(["joint_sample=10"])
    with pytest.raises(ConfigCompositionException, match="ur11"):
        _compose(["robot=ur11"])
    with pytest.raises(SystemExit, match="q_min"):
        cli.settings(_compose(["robot.limits.q_min=[1.0,2.0]"]))
    with pytest.raises(SystemExit, match="joint_samples"):
        cli.settings(_compose(["joint_samples=0"]))
    with pytest.raises(SystemExit, match="num_guesses"):
        cli.settings(_compose(["ik.num_guesses=0"]))


def test_every_config_composes():
    cfg = _compose([])
    assert OmegaConf.select(cfg, "ik.mu_th") is not None
    assert cli.settings(cfg).ik.num_guesses >= 1
    assert cli.settings(cfg).model().name == "ur10"
    assert cli.settings(_compose(["robot=ur10e"])).model().name == "ur10e"


def test_console_entry_point(tmp_path):
    cmd = [sys.executable, "-m", "ur10rl.cli.workspace", *TINY, "plots=false", f"hydra.run.dir={tmp_path}"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert math.isfinite(summary["proposal"]["ik_thresholds"]["mu_th"])
    bad_cmd = [*cmd[:3], "coverage_min=2", f"hydra.run.dir={tmp_path / 'bad'}"]
    bad = subprocess.run(bad_cmd, capture_output=True, text=True, timeout=300)
    lines = [line for line in bad.stderr.splitlines() if line.strip()]
    assert bad.returncode != 0 and lines == [
        "ur10rl-workspace: invalid value for coverage_min (see conf/workspace.yaml)"
    ]
