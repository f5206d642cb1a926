"""The torch capsule model: agrees with PyBullet, with hand-worked and library distances, in every mode.

Independent sources: PyBullet on the committed URDF (contacts and closest points), coal (hpp-fcl)
capsule distances, distances worked out by hand, the NumPy DH chain of dh_reference.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from dh_reference import dh_frames, dh_matrix

from ur10rl.kinematics import ROBOT_NAMES, load_robot_model
from ur10rl.kinematics.collision import CONTACT_M, CapsuleCollision, segment_distance
from ur10rl.kinematics.geometry import (
    MOUNTING_SURFACE_LINKS,
    MOVING_LINKS,
    SELF_COLLISION_PAIRS,
    link_capsules,
)


def _world(pybullet, model):
    from ur10rl.envs.collision import add_mounting_plane

    client = pybullet.connect(pybullet.DIRECT)
    flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
    body = pybullet.loadURDF(str(model.urdf), useFixedBase=True, flags=flags, physicsClientId=client)
    plane = add_mounting_plane(pybullet, client)
    info = [
        pybullet.getJointInfo(body, j, physicsClientId=client) for j in range(pybullet.getNumJoints(body))
    ]
    links = {i[12].decode(): i[0] for i in info} | {"base_link": -1}
    joints = [next(i[0] for i in info if i[1].decode() == name) for name in model.joints]
    return client, body, plane, links, joints


@pytest.fixture(scope="module", params=ROBOT_NAMES)
def pybullet_sample(request):
    """3000 configurations uniform within the limits and what PyBullet says about each."""
    pybullet = pytest.importorskip("pybullet")
    from ur10rl.envs.collision import arm_contacts

    model = load_robot_model(request.param)
    client, body, plane, links, joints = _world(pybullet, model)
    q = np.random.default_rng(0).uniform(model.q_min, model.q_max, size=(3000, 6))
    contact = np.zeros(len(q), dtype=bool)
    pairs = {pair: np.full(len(q), np.nan) for pair in SELF_COLLISION_PAIRS}
    ground = {link: np.full(len(q), np.nan) for link in MOUNTING_SURFACE_LINKS}
    positive = [0.0, 0.0]  # the largest distance of a reported contact: self, plane (m)
    try:
        for k, qk in enumerate(q):
            for j, angle in zip(joints, qk, strict=True):
                pybullet.resetJointState(body, j, angle, physicsClientId=client)
            pybullet.performCollisionDetection(physicsClientId=client)
            contact[k] = arm_contacts(pybullet, client, body, plane)
            reported = pybullet.getContactPoints(bodyA=body, bodyB=body, physicsClientId=client)
            positive[0] = max([positive[0]] + [c[8] for c in reported])
            reported = pybullet.getContactPoints(bodyA=body, bodyB=plane, physicsClientId=client)
            positive[1] = max([positive[1]] + [c[8] for c in reported if c[3] >= 0])
            for (a, b), out in pairs.items():
                pts = pybullet.getClosestPoints(
                    body, body, 0.05, linkIndexA=links[a], linkIndexB=links[b], physicsClientId=client
                )
                out[k] = min((p[8] for p in pts), default=np.nan)
            for link, out in ground.items():
                pts = pybullet.getClosestPoints(
                    body, plane, 0.05, linkIndexA=links[link], physicsClientId=client
                )
                out[k] = min((p[8] for p in pts), default=np.nan)
    finally:
        pybullet.disconnect(client)
    return model, torch.from_numpy(q), contact, pairs, ground, positive


def test_contact_verdict_agrees_with_pybullet(pybullet_sample):
    model, q, contact, _, _, positive = pybullet_sample
    ours = CapsuleCollision(model).collides(q, CONTACT_M).numpy()
    share = float((ours == contact).mean())
    msg = (
        f"{model.name}: agree on {share:.2%} of {len(q)}; PyBullet {contact.mean():.1%} colliding, "
        f"torch {ours.mean():.1%}; the farthest apart PyBullet reported a contact: "
        f"{positive[0] * 1e3:.1f} mm (self), {positive[1] * 1e3:.1f} mm (plane)"
    )
    assert share >= 0.995, msg
    # the static pairs (1 cm and more apart at every configuration) never count as contacts there
    assert min(d for *_, d in CapsuleCollision(model).static_pairs) > max(CONTACT_M, positive[0]), msg
    print(msg)


def test_distances_agree_with_pybullet_near_contact(pybullet_sample):
    model, q, _, pairs, ground, _ = pybullet_sample
    full = CapsuleCollision(model, include_static_pairs=True)
    dist, height = full.pair_distances(q).numpy(), full.ground_clearance(q).numpy()
    errors, deep = [], [0.0]
    for pair, theirs in pairs.items():
        ours = dist[:, [k for k, p in enumerate(full.pair_links) if p == pair]].min(1)
        near = np.abs(theirs) < 0.05  # NaN (nothing within 5 cm) is not near
        errors.append(np.abs(ours - theirs)[near])
        deep.append(np.nanmax(np.abs(ours - theirs)[theirs <= -0.05], initial=0.0))
    for link, theirs in ground.items():
        ours = height[:, [k for k, g in enumerate(full.ground_links) if g == link]].min(1)
        near = np.abs(theirs) < 0.05
        errors.append(np.abs(ours - theirs)[near])
    err = np.concatenate(errors)
    msg = (
        f"{model.name}: {err.size} link pairs within 5 cm in PyBullet, max |error| {err.max() * 1e3:.2f} mm "
        f"(deeper penetrations, where PyBullet's compound shapes measure depth per child shape: "
        f"{max(deep) * 1e3:.1f} mm)"
    )
    assert err.size > 5000 and err.max() <= 0.005, msg
    print(msg)


# ---------------------------------------------------------------- golden values


@pytest.mark.parametrize(
    ("p0", "p1", "q0", "q1", "want"),
    [
        ((0, 0, 0), (0, 0, 0), (3, 4, 0), (3, 4, 0), 5.0),  # two points
        ((-1, 0, 0), (1, 0, 0), (0, -1, 0.3), (0, 1, 0.3), 0.3),  # crossing, 0.3 apart in z
        ((0, 0, 0), (2, 0, 0), (1, 1, 0), (3, 1, 0), 1.0),  # parallel, overlapping
        ((0, 0, 0), (1, 0, 0), (3, 0, 0), (4, 0, 0), 2.0),  # collinear, end to end
        ((0, 0, 0), (1, 0, 0), (2, 1, 0), (3, 1, 0), math.sqrt(2)),  # parallel, apart: end to end
        ((2, 1, 0), (2, 1, 0), (0, 0, 0), (1, 0, 0), math.sqrt(2)),  # a point beyond a segment's end
        ((0, 0, 0), (1, 0, 0), (0.5, 2, 0), (0.5, 2, 0), 2.0),  # a segment and a point beside it
        ((0, 0, 0), (1, 0, 0), (2, -1, 1), (2, 1, 1), math.sqrt(2)),  # skew: (1,0,0) to (2,0,1)
        ((0, 0, 0), (1, 0, 0), (1, 0, 0), (1, 2, 0), 0.0),  # touching at an end
    ],
)
def test_segment_distance_by_hand(p0, p1, q0, q1, want):
    t = lambda v: torch.tensor(v, dtype=torch.float64)  # noqa: E731
    assert float(segment_distance(t(p0), t(p1), t(q0), t(q1))) == pytest.approx(want, abs=1e-9)
    assert float(segment_distance(t(q0), t(q1), t(p0), t(p1))) == pytest.approx(want, abs=1e-9)


def test_capsule_distances_match_coal():
    coal = pytest.importorskip("coal")
    rng = np.random.default_rng(2)
    ends = rng.uniform(-0.5, 0.5, size=(400, 4, 3))
    ends[:50, 1] = ends[:50, 0]  # spheres
    ends[50:100, 3] = ends[50:100, 2] + (ends[50:100, 1] - ends[50:100, 0]) * 0.7  # parallel
    radii = rng.uniform(0.02, 0.1, size=(400, 2))
    ours = segment_distance(*torch.from_numpy(ends).unbind(1)).numpy() - radii.sum(1)

    def shape(p0, p1, r):
        length = np.linalg.norm(p1 - p0)
        z = (p1 - p0) / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        rot = np.stack([x, np.cross(z, x), z], 1)
        return coal.Capsule(r, length), coal.Transform3s(rot, (p0 + p1) / 2)

    theirs = []
    for (p0, p1, q0, q1), (ra, rb) in zip(ends, radii, strict=True):
        (sa, ta), (sb, tb) = shape(p0, p1, ra), shape(q0, q1, rb)
        theirs.append(coal.distance(sa, ta, sb, tb, coal.DistanceRequest(), coal.DistanceResult()))
    apart = ours > 0
    assert apart.sum() > 100
    assert np.abs(ours - np.array(theirs))[apart].max() < 1e-9


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_end_points_follow_the_dh_chain(robot):
    model = load_robot_model(robot)
    coll = CapsuleCollision(model)
    caps = [cap for link_caps in link_capsules(model).values() for cap in link_caps]
    q = np.random.default_rng(4).uniform(model.q_min, model.q_max, size=(8, 6))
    ends = coll.end_points(torch.from_numpy(q)).numpy()
    for k, qk in enumerate(q):
        frames = dh_frames(qk, robot)
        # base_link: the Base frame turned by pi; link i+1: DH frame i turned by q_{i+1}, moved d_{i+1}
        link = {"base_link": np.diag([-1.0, -1.0, 1.0, 1.0])}
        link |= {
            name: frames[i] @ dh_matrix(qk[i], model.d[i], 0.0, 0.0) for i, name in enumerate(MOVING_LINKS)
        }
        for c, (cap, name) in enumerate(zip(caps, coll.capsule_links, strict=True)):
            for e, p in enumerate((cap.p0, cap.p1)):
                assert np.allclose(ends[k, c, e], (link[name] @ [*p, 1.0])[:3], atol=1e-12), (name, e)


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_distances_worked_out_by_hand(robot):
    model = load_robot_model(robot)
    g, d1, a2, d6 = model.geometry, model.d[0], model.a[1], model.d[5]
    coll = CapsuleCollision(model)
    static = {(a, b): d for a, b, d in coll.static_pairs}
    # the base column under the shoulder housing: base_gap; wrist 1's housing to the flange sphere:
    # the sphere's centre lies d6 - r_w off wrist 1's segment axis, 2 r_w past its end
    r_w = g["wrist_radius"]
    assert set(static) == {("base_link", "shoulder_link"), ("wrist_1_link", "wrist_3_link")}
    assert static["base_link", "shoulder_link"] == pytest.approx(g["base_gap"], abs=1e-12)
    want = math.hypot(2 * r_w, d6 - r_w) - 2 * r_w
    assert static["wrist_1_link", "wrist_3_link"] == pytest.approx(want, abs=1e-12)
    # home: the arm stands upright; the upper arm tube starts at the shoulder's height d1 and
    # ends at the elbow, d1 + |a2|, where the elbow housing hangs
    home = torch.tensor(model.poses["home"], dtype=torch.float64)
    assert coll.ground_links[:2] == ["upper_arm_link", "upper_arm_link"]  # the tube, the elbow housing
    tube, elbow = coll.ground_clearance(home)[:2].tolist()
    assert tube == pytest.approx(d1 - g["upper_arm_radius"], abs=1e-12)
    assert elbow == pytest.approx(d1 - a2 - g["upper_arm_radius"], abs=1e-12)


# ---------------------------------------------------------------- modes


@pytest.fixture(scope="module")
def ur10():
    return CapsuleCollision(load_robot_model("ur10"))


def _configs(n: int, dtype=torch.float64, seed: int = 1) -> torch.Tensor:
    model = load_robot_model("ur10")
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor(model.q_min, dtype=dtype), torch.tensor(model.q_max, dtype=dtype)
    return lo + torch.rand(n, 6, generator=g, dtype=dtype) * (hi - lo)


def test_batched_equals_looped(ur10):
    q = _configs(35).reshape(5, 7, 6)
    for method in (ur10.pair_distances, ur10.ground_clearance, ur10.clearance, ur10.end_points):
        batched = method(q)
        looped = torch.stack([torch.stack([method(q[i, j]) for j in range(7)]) for i in range(5)])
        assert batched.shape == looped.shape and torch.allclose(batched, looped, rtol=0, atol=1e-12)
    assert ur10.clearance(q[0, 0]).shape == () and ur10.collides(q).shape == (5, 7)


def test_chunks_equal_one_pass():
    model = load_robot_model("ur10")
    q = _configs(1000)
    one = CapsuleCollision(model, chunk_size=4096).pair_distances(q)
    assert torch.allclose(CapsuleCollision(model, chunk_size=128).pair_distances(q), one, rtol=0, atol=1e-12)


def test_float32_tracks_float64(ur10):
    q = _configs(2000)
    d64 = torch.cat([ur10.pair_distances(q), ur10.ground_clearance(q)], -1)
    f32 = CapsuleCollision(load_robot_model("ur10")).float()
    d32 = torch.cat([f32.pair_distances(q.float()), f32.ground_clearance(q.float())], -1)
    assert d32.dtype == torch.float32 and f32.radius_sum.dtype == torch.float32  # buffers follow .to()
    assert (d32.double() - d64).abs().max() < 2e-6  # m; float32 resolves ~1e-7 of the 1.3 m arm
    # any float dtype whatever the module's: the float64 module computes float32 input in float32
    mixed = ur10.pair_distances(q.float())
    assert mixed.dtype == torch.float32 and torch.allclose(mixed, d32[:, : mixed.shape[1]], atol=1e-6)


def test_torchscript_equals_eager(ur10):
    scripted = torch.jit.script(ur10)
    q = _configs(300)
    for name in ("pair_distances", "ground_clearance", "clearance", "end_points"):
        assert torch.allclose(getattr(scripted, name)(q), getattr(ur10, name)(q), rtol=0, atol=1e-12), name
    assert torch.equal(scripted.collides(q, 0.02), ur10.collides(q, 0.02))
    assert scripted.pair_links == ur10.pair_links


@pytest.mark.parametrize("share", [0.0, 0.05, 0.5, 1.0])
def test_least_separation_is_the_masked_minimum(ur10, share):
    # the filter computes only the (row, separation) pairs that could come close: the least of those
    # must be what all separations, masked, give (inf where a row selects none), scripted as well
    q = _configs(40 * 5, seed=3).reshape(40, 5, 6)
    g = torch.Generator().manual_seed(int(share * 100))
    which = torch.rand(40, ur10.separation_reach.shape[0], generator=g) < share
    full = ur10.separations(q)  # (40, 5, S)
    want = torch.where(which.unsqueeze(1), full, torch.full_like(full, float("inf"))).amin(-1).amin(-1)
    scripted = torch.jit.script(ur10)
    for module in (ur10, scripted):
        got = module.least_separation(q, which)
        assert got.shape == (40,)
        assert torch.equal(torch.isinf(got), ~which.any(-1))
        finite = ~torch.isinf(want)
        assert torch.allclose(got[finite], want[finite], rtol=0, atol=1e-12)
    assert ur10.least_separation(q[:0], which[:0]).shape == (0,)
    # the safety filter probes in float32 (its slack: 2e-6 m): the float64 module computes it so
    got32 = ur10.least_separation(q.float(), which)
    assert got32.dtype == torch.float32 and torch.equal(torch.isinf(got32), ~which.any(-1))
    assert bool(((got32.double()[finite] - want[finite]).abs() < 2e-6).all())


def test_gradients_finite_with_parallel_segments(ur10):
    # home: q3 = q5 = 0, the tubes and housings are parallel or in line; the fold: the shoulder
    # housing and the forearm's wrist housing (both along joint axes 2 and 3) are always parallel
    model = load_robot_model("ur10")
    fold = [0.3, -1.2, 2.98, 0.4, 0.0, 0.0]
    q = torch.tensor(
        [model.poses["home"], model.poses["ready"], fold], dtype=torch.float64, requires_grad=True
    )
    (ur10.pair_distances(q).sum() + ur10.clearance(q).sum()).backward()
    assert q.grad is not None and bool(torch.isfinite(q.grad).all())
    # and they are the derivatives: central differences at a generic configuration
    q0 = _configs(1, seed=7)[0].requires_grad_(True)
    ur10.clearance(q0).backward()
    eye = torch.eye(6, dtype=torch.float64) * 1e-6
    numeric = torch.stack([(ur10.clearance(q0 + h) - ur10.clearance(q0 - h)) / 2e-6 for h in eye])
    assert torch.allclose(q0.grad, numeric.detach(), atol=1e-6)


def test_nan_is_never_free(ur10):
    q = torch.full((2, 6), float("nan"), dtype=torch.float64)
    assert bool(ur10.collides(q).all())


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("pose", ["ready", "home"])
def test_named_poses_are_collision_free(robot, pose):
    pybullet = pytest.importorskip("pybullet")
    from ur10rl.envs.collision import arm_contacts

    model = load_robot_model(robot)
    q = torch.tensor(model.poses[pose], dtype=torch.float64)
    assert float(CapsuleCollision(model).clearance(q)) > 0.02
    client, body, plane, _, joints = _world(pybullet, model)
    try:
        for j, angle in zip(joints, q.tolist(), strict=True):
            pybullet.resetJointState(body, j, angle, physicsClientId=client)
        pybullet.performCollisionDetection(physicsClientId=client)
        assert not arm_contacts(pybullet, client, body, plane)
    finally:
        pybullet.disconnect(client)


def test_the_mounting_surface_alone_is_a_contact():
    """The straight arm tilted 0.5 rad below the horizon: the elbow is under the plane, nothing else."""
    pybullet = pytest.importorskip("pybullet")
    from ur10rl.envs.collision import arm_contacts

    model = load_robot_model("ur10")
    q = torch.tensor([0.0, 0.5, 0.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    coll = CapsuleCollision(model)
    assert float(coll.pair_distances(q).min()) > 0.0 and float(coll.ground_clearance(q).min()) < -0.1
    client, body, plane, _, joints = _world(pybullet, model)
    try:
        for j, angle in zip(joints, q.tolist(), strict=True):
            pybullet.resetJointState(body, j, angle, physicsClientId=client)
        pybullet.performCollisionDetection(physicsClientId=client)
        assert pybullet.getContactPoints(bodyA=body, bodyB=body, physicsClientId=client) == ()
        assert arm_contacts(pybullet, client, body, plane)
    finally:
        pybullet.disconnect(client)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_reach_bounds_how_fast_any_clearance_changes(name):
    # the filter skips its capsule probes where clearance - reach . |dq| stays above the margin: the
    # bound must hold for any motion, checked on random configurations and random small moves of
    # each joint alone and of all at once (pair distances and heights, static pairs included)
    model = load_robot_model(name)
    coll = CapsuleCollision(model, include_static_pairs=True).double()
    reach = coll.reach.reshape(-1)
    g = torch.Generator().manual_seed(3)
    lo, hi = torch.tensor(model.q_min, dtype=torch.float64), torch.tensor(model.q_max, dtype=torch.float64)
    q = lo + (hi - lo) * torch.rand(4000, 6, generator=g, dtype=torch.float64)
    dq = 0.05 * (torch.rand(4000, 6, generator=g, dtype=torch.float64) * 2 - 1)
    single = torch.zeros_like(dq)
    single[torch.arange(4000), torch.randint(0, 6, (4000,), generator=g)] = 0.05
    for step in (dq, single):
        before = torch.cat([coll.pair_distances(q), coll.ground_clearance(q)], -1)
        after = torch.cat([coll.pair_distances(q + step), coll.ground_clearance(q + step)], -1)
        bound = (step.abs() * reach).sum(-1, keepdim=True)
        excess = ((after - before).abs() - bound).max()
        assert float(excess) <= 1e-9, f"a clearance moved {float(excess):.2e} m more than reach allows"
    assert float(reach[0]) == 0.0  # joint 1 turns about the base column's axis: no clearance changes
