"""Singularity-aware IK (Algorithm 1): reach, verification, selection, bad input, modes.

Golden values come from tests/kinematics/dh_reference.py (NumPy DH chain, closed-form det J) and
from the closed-form IK, never from the solver under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from dh_reference import closed_form_det, dh_fk
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ur10rl.kinematics import IKReason, load_ik_config, load_kinematics, solve_ik
from ur10rl.kinematics.ik import ik_candidates
from ur10rl.kinematics.ik.analytic import base_column, ik_pose
from ur10rl.kinematics.ik.reference import solve_ik_scipy

MM = 1e-3


@pytest.fixture(scope="module")
def kin():
    return load_kinematics("ur10", dtype=torch.float64)


@pytest.fixture(scope="module")
def cfg():
    return load_ik_config()


def _targets(kin, cfg, n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """FK of random configurations that pass the thresholds, outside the base column: (q, pos)."""
    gen = torch.Generator().manual_seed(seed)
    q = (torch.rand(4 * n, 6, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi
    m = kin.metrics(q)
    pos = kin.forward(q)[:, :3, 3]
    radius, top = base_column(kin)
    outside = (pos[:, :2].norm(dim=-1) > radius + 0.01) | (pos[:, 2] > top + 0.01)
    keep = (
        (m.manipulability >= cfg.mu_th) & (m.condition_number <= cfg.kappa_th) & (m.sigma_min >= cfg.sigma_th)
    )
    keep &= outside
    return q[keep][:n], pos[keep][:n]


def _check_verified(kin, cfg, res, pos, rot=None):
    """What ok=True promises, checked with the independent DH chain."""
    q = res.q[res.ok].numpy()
    assert np.isfinite(q).all()
    for qi, p, r in zip(
        q, pos[res.ok].numpy(), (rot[res.ok] if rot is not None else [None] * len(q)), strict=True
    ):
        pose = dh_fk(qi)
        assert np.linalg.norm(pose[:3, 3] - p) <= cfg.tolerance
        if r is not None:
            assert np.abs(pose[:3, :3] - np.asarray(r)).max() < 1e-3
        assert abs(closed_form_det(qi)) >= cfg.mu_th * (1 - 1e-9)
    assert bool(((res.q[res.ok] >= kin.q_min) & (res.q[res.ok] <= kin.q_max)).all())
    assert bool((res.condition_number[res.ok] <= cfg.kappa_th).all())
    assert bool((res.sigma_min[res.ok] >= cfg.sigma_th).all())


def test_reachable_targets_are_solved_within_1mm(kin, cfg):
    _, pos = _targets(kin, cfg, 300, 0)
    res = solve_ik(kin, pos)
    assert res.q.shape == (300, 6) and res.ok.shape == (300,)
    assert bool(res.ok.all()), res.reason_names()
    assert float(res.position_error.max()) <= MM
    _check_verified(kin, cfg, res, pos)


@pytest.mark.parametrize("seeding", ["analytic", "guesses"])
def test_returned_solution_has_the_largest_mu_among_valid_candidates(kin, cfg, seeding):
    _, pos = _targets(kin, cfg, 40, 1)
    cand, _ = ik_candidates(kin, pos, seeding=seeding)
    res = solve_ik(kin, pos, seeding=seeding)
    for i in range(len(pos)):
        mus = []
        for qg in cand.q[i].numpy():  # validity decided here, independently of the solver's flags
            pose_ok = np.linalg.norm(dh_fk(qg)[:3, 3] - pos[i].numpy()) <= cfg.tolerance
            limits_ok = bool(
                ((torch.from_numpy(qg) >= kin.q_min) & (torch.from_numpy(qg) <= kin.q_max)).all()
            )
            m = kin.metrics(torch.from_numpy(qg))
            th_ok = float(m.condition_number) <= cfg.kappa_th and float(m.sigma_min) >= cfg.sigma_th
            mu = abs(closed_form_det(qg))
            if pose_ok and limits_ok and th_ok and mu >= cfg.mu_th:
                mus.append(mu)
        assert bool(res.ok[i]) == bool(mus)
        if mus:
            assert float(res.manipulability[i]) == pytest.approx(max(mus), rel=1e-9)
            assert abs(closed_form_det(res.q[i].numpy())) == pytest.approx(max(mus), rel=1e-9)


def test_pose_targets_agree_with_the_closed_form(kin, cfg):
    """With both the LM from fixed guesses and the closed form, the answer is a closed-form solution."""
    q, _ = _targets(kin, cfg, 60, 2)
    poses = kin.forward(q)
    res = solve_ik(kin, poses[:, :3, 3], orientation=poses[:, :3, :3], seeding="guesses")
    closed = ik_pose(kin, poses)
    assert float(res.ok.double().mean()) >= 0.9
    for i in torch.nonzero(res.ok).flatten().tolist():
        diff = (closed.q[i] - res.q[i] + math.pi) % (2 * math.pi) - math.pi
        assert float(torch.nan_to_num(diff.abs().amax(-1), nan=9.0).min()) < 1e-3  # tolerance 1e-4 m, rad
    # analytic seeding returns the closed-form solution with the largest mu that passes the thresholds
    res = solve_ik(kin, poses[:, :3, 3], orientation=poses[:, :3, :3])
    m = kin.metrics(torch.nan_to_num(closed.q))
    ok = closed.valid & (m.manipulability >= cfg.mu_th) & (m.condition_number <= cfg.kappa_th)
    ok &= m.sigma_min >= cfg.sigma_th
    best = torch.where(ok, m.manipulability, -1.0).amax(-1)
    assert bool(res.ok.all())
    assert torch.allclose(
        res.manipulability, best, rtol=1e-4
    )  # LM from the fallback starts: within tolerance
    _check_verified(kin, cfg, res, poses[:, :3, 3], poses[:, :3, :3])


def test_position_targets_reach_the_best_closed_form_mu(kin, cfg):
    """The null-space ascent gets at least as far as a dense closed-form sampling of the self-motion."""
    from ur10rl.kinematics.ik.analytic import ik_position

    _, pos = _targets(kin, cfg, 30, 3)
    a = torch.linspace(-math.pi, math.pi, 49, dtype=torch.float64)[:-1]
    q5, phi = (x.reshape(-1) for x in torch.meshgrid(a, a, indexing="ij"))
    sol = ik_position(kin, pos, q5, phi)
    dense = torch.where(sol.valid, kin.metrics(torch.nan_to_num(sol.q)).manipulability, 0.0).amax(-1)
    res = solve_ik(kin, pos, mu_th=0.0, kappa_th=math.inf, sigma_th=0.0)
    assert bool(res.ok.all())
    assert bool((res.manipulability >= 0.97 * dense).all())


def test_bad_targets_fail_alone(kin, cfg):
    _, good = _targets(kin, cfg, 4, 4)
    radius, top = base_column(kin)
    bad = torch.tensor(
        [
            [math.nan, 0.3, 0.5],
            [2.0, 0.0, 0.5],  # beyond reach
            [0.0, 0.0, 0.4],  # on axis 1: closer than d4 - d6
            [0.5 * radius, 0.5 * radius, 0.5 * top],  # in the base column
            [math.inf, 0.0, 0.0],
        ],
        dtype=torch.float64,
    )
    mixed = torch.cat([good[:2], bad, good[2:]])
    res = solve_ik(kin, mixed)
    alone = solve_ik(kin, good)
    codes = [IKReason.INVALID_INPUT, IKReason.OUT_OF_REACH, IKReason.OUT_OF_REACH, IKReason.IN_BASE_COLUMN]
    assert res.reason[2:7].tolist() == [*codes, IKReason.INVALID_INPUT]
    assert not bool(res.ok[2:7].any()) and bool(torch.isnan(res.q[2:7]).all())
    keep = torch.tensor([0, 1, 7, 8])
    assert bool(res.ok[keep].all())
    # rad; the two batch sizes can run different GEMM / LAPACK kernels (last-bit differences), while a
    # row the bad ones leaked into would be NaN or another solution
    torch.testing.assert_close(res.q[keep], alone.q, rtol=0.0, atol=1e-9)
    assert res.reason_names()[2] == "INVALID_INPUT"


def test_nan_seed_and_orientation_fail_only_their_row(kin, cfg):
    q, pos = _targets(kin, cfg, 3, 5)
    rot = kin.forward(q)[:, :3, :3].clone()
    rot[1, 0, 0] = math.nan
    res = solve_ik(kin, pos, orientation=rot)
    assert res.reason.tolist() == [IKReason.OK, IKReason.INVALID_INPUT, IKReason.OK]
    seed = q.clone()
    seed[0, 3] = math.nan
    res = solve_ik(kin, pos, q_seed=seed)
    assert res.reason.tolist() == [IKReason.INVALID_INPUT, IKReason.OK, IKReason.OK]


def test_thresholds_nobody_can_meet(kin, cfg):
    _, pos = _targets(kin, cfg, 5, 6)
    res = solve_ik(kin, pos, mu_th=0.5)  # above the UR10's largest manipulability, 0.3578
    assert not bool(res.ok.any())
    assert set(res.reason.tolist()) == {IKReason.BELOW_THRESHOLDS}
    assert bool((res.manipulability < 0.36).all())  # the best found, for diagnosis


def test_joint_limits_are_respected(kin, cfg):
    narrow = load_kinematics("ur10", dtype=torch.float64)
    narrow.q_min = narrow.q_min.clone()
    narrow.q_max = narrow.q_max.clone()
    narrow.q_min[0], narrow.q_max[0] = -0.5, 0.5  # base joint only +-0.5 rad
    _, pos = _targets(kin, cfg, 40, 7)
    res = solve_ik(narrow, pos)
    assert bool(((res.q[res.ok] >= narrow.q_min) & (res.q[res.ok] <= narrow.q_max)).all())
    assert 0 < int(res.ok.sum()) < 40
    assert set(res.reason[~res.ok].tolist()) <= {IKReason.JOINT_LIMITS, IKReason.NOT_CONVERGED}


def test_xz_mode_keeps_y_zero(kin, cfg):
    xz = torch.tensor([[0.8, 0.4], [-0.6, 0.9], [0.5, -0.3], [1.0, 0.2]], dtype=torch.float64)
    res = solve_ik(kin, xz, plane="xz")
    assert bool(res.ok.all())
    for q, (x, z) in zip(res.q.numpy(), xz.numpy(), strict=True):
        p = dh_fk(q)[:3, 3]
        assert abs(p[1]) <= cfg.tolerance
        assert np.linalg.norm(p - [x, 0.0, z]) <= cfg.tolerance
    off = torch.tensor([[0.8, 0.0, 0.4], [0.8, 0.05, 0.4]], dtype=torch.float64)
    assert solve_ik(kin, off, plane="xz").reason.tolist() == [IKReason.OK, IKReason.OFF_PLANE]


def test_rotation_vectors_and_batch_shapes(kin, cfg):
    q, pos = _targets(kin, cfg, 6, 8)
    rot = kin.forward(q)[:, :3, :3]
    rotvec = torch.from_numpy(Rotation.from_matrix(rot.numpy()).as_rotvec())
    res = solve_ik(kin, pos.reshape(2, 3, 3), orientation=rotvec.reshape(2, 3, 3))
    assert res.q.shape == (2, 3, 6) and res.ok.shape == (2, 3)
    assert bool(res.ok.all()) and float(res.orientation_error.max()) <= cfg.rot_tolerance
    _check_verified(kin, cfg, res.__class__(*(x.reshape(6, *x.shape[2:]) for x in res)), pos, rot)


def test_seed_picks_the_nearest_representative_and_float32(kin, cfg):
    q, pos = _targets(kin, cfg, 8, 9)
    seed = q + 2 * math.pi * torch.tensor([1.0, -1.0, 0.0, 1.0, -1.0, 1.0], dtype=torch.float64)
    seed = seed.clamp(kin.q_min, kin.q_max)
    res = solve_ik(kin, pos, orientation=kin.forward(q)[:, :3, :3], q_seed=seed)
    assert bool(res.ok.all())
    for shift in (-2 * math.pi, 2 * math.pi):  # no other representative inside the limits is nearer the seed
        other = res.q + shift
        inside = (other >= kin.q_min) & (other <= kin.q_max)
        assert bool(((other - seed).abs()[inside] >= (res.q - seed).abs()[inside] - 1e-9).all())
    kin32 = load_kinematics("ur10", dtype=torch.float32)
    res32 = solve_ik(kin32, pos.float())
    assert res32.q.dtype == torch.float32 and bool(res32.ok.all())
    _check_verified(kin, cfg, res32, pos)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"target_pos": [0.5, 0.0, 0.5]}, "target_pos"),
        ({"target_pos": torch.zeros(4, 2, dtype=torch.float64)}, "target_pos"),
        ({"target_pos": torch.zeros(4, 3, dtype=torch.int64)}, "target_pos"),
        ({"target_pos": torch.zeros(4, 3), "orientation": torch.zeros(4, 2, 3)}, "orientation"),
        ({"target_pos": torch.zeros(4, 3), "q_seed": torch.zeros(3, 6)}, "q_seed"),
        ({"target_pos": torch.zeros(4, 3), "plane": "xy"}, "plane"),
        ({"target_pos": torch.zeros(4, 3), "mu_threshold": 0.1}, "mu_threshold"),
        ({"target_pos": torch.zeros(4, 3), "num_guesses": 0}, "num_guesses"),
    ],
)
def test_whole_call_errors_name_the_argument(kin, kwargs, name):
    with pytest.raises(ValueError, match=name):
        solve_ik(kin, **kwargs)


@settings(max_examples=25, deadline=None)
@given(
    pts=st.lists(
        st.tuples(*[st.one_of(st.floats(-1.6, 1.6), st.just(math.nan), st.just(math.inf))] * 3),
        min_size=1,
        max_size=6,
    ),
    mu_th=st.floats(0.0, 0.2),
    kappa_th=st.floats(10.0, 1000.0),
)
def test_ok_is_never_a_wrong_answer(pts, mu_th, kappa_th):
    kin = load_kinematics("ur10", dtype=torch.float64)
    cfg = load_ik_config(mu_th=mu_th, kappa_th=kappa_th)
    pos = torch.tensor(pts, dtype=torch.float64)
    res = solve_ik(kin, pos, config=cfg)
    assert not bool(res.ok[~torch.isfinite(pos).all(-1)].any())
    _check_verified(kin, cfg, res, pos)
    assert bool(torch.isnan(res.q[~res.ok]).all())


def test_scipy_reference_path(kin, cfg):
    _, pos = _targets(kin, cfg, 4, 10)
    ref = solve_ik_scipy(kin, pos)
    res = solve_ik(kin, pos)
    assert bool(ref.ok.all()) and float(ref.position_error.max()) <= MM
    _check_verified(kin, cfg, ref, pos)
    # the batched solver climbs mu in the null space; the reference keeps what its guesses give
    assert bool((res.manipulability >= 0.99 * ref.manipulability).all())
    bad = solve_ik_scipy(kin, torch.tensor([[math.nan, 0.0, 0.0], [2.0, 0.0, 0.0]], dtype=torch.float64))
    assert bad.reason.tolist() == [IKReason.INVALID_INPUT, IKReason.OUT_OF_REACH]


def test_a_single_unbatched_target():
    kin = load_kinematics("ur10", dtype=torch.float64)
    res = solve_ik(kin, torch.tensor([0.5, 0.3, 0.4], dtype=torch.float64))
    assert res.q.shape == (6,) and res.ok.shape == () and bool(res.ok)
    assert torch.allclose(
        kin.forward(res.q)[:3, 3], torch.tensor([0.5, 0.3, 0.4], dtype=torch.float64), atol=1e-3
    )
