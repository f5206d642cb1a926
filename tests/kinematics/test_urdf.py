"""The committed URDFs are the generator's output, standard URDF (urdfdom reads every shape), load in
PyBullet, and agree with the kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from dh_reference import dh_fk, dh_frames, dh_matrix

from ur10rl.kinematics import ROBOT_NAMES, load_kinematics, load_robot_model
from ur10rl.kinematics.geometry import link_capsules
from ur10rl.kinematics.urdf import LINKS, make_urdf

pybullet = pytest.importorskip("pybullet")


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_committed_urdf_equals_generator_output(robot):
    model = load_robot_model(robot)
    assert model.urdf.read_text() == make_urdf(model), "run: python scripts/make_urdf.py"


@pytest.fixture(params=ROBOT_NAMES)
def world(request):
    client = pybullet.connect(pybullet.DIRECT)
    model = load_robot_model(request.param)
    flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
    body = pybullet.loadURDF(str(model.urdf), useFixedBase=True, flags=flags, physicsClientId=client)
    names = {
        pybullet.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
        for j in range(pybullet.getNumJoints(body, physicsClientId=client))
    }
    yield request.param, client, body, names
    pybullet.disconnect(client)


def _set(client, body, names, model, q):
    for name, angle in zip(model.joints, q, strict=True):
        joint = next(
            j
            for j in range(pybullet.getNumJoints(body, physicsClientId=client))
            if pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode() == name
        )
        pybullet.resetJointState(body, joint, float(angle), physicsClientId=client)


def _link_pose_base(client, body, index):
    """A link frame's pose in the controller Base frame (base_link turned by pi about z)."""
    state = pybullet.getLinkState(body, index, computeForwardKinematics=True, physicsClientId=client)
    rot = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, state[4]
    return np.diag([-1.0, -1.0, 1.0, 1.0]) @ pose


def test_joint_limits_and_fixed_base(world):
    robot, client, body, names = world
    model = load_robot_model(robot)
    for i, name in enumerate(model.joints):
        info = next(
            pybullet.getJointInfo(body, j, physicsClientId=client)
            for j in range(len(names))
            if pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode() == name
        )
        assert info[2] == pybullet.JOINT_REVOLUTE
        assert (info[8], info[9]) == pytest.approx((model.q_min[i], model.q_max[i]))
        assert info[10] == pytest.approx(model.effort[i]) and info[11] == pytest.approx(model.qd_max[i])
    # a fixed base has no dynamics (PyBullet reports mass 0); the moving links carry the arm's mass
    moving = sum(pybullet.getDynamicsInfo(body, j, physicsClientId=client)[0] for j in range(len(names)))
    want = sum(v["mass"] for k, v in model.inertial.items() if k != "base")
    assert moving == pytest.approx(want, abs=1e-4)


def test_pybullet_link_poses_match_kinematics(world):
    robot, client, body, names = world
    model = load_robot_model(robot)
    kin = load_kinematics(robot, dtype=torch.float64)
    rng = np.random.default_rng(31)
    for _ in range(10):
        q = rng.uniform(model.q_min, model.q_max)
        _set(client, body, names, model, q)
        frames = dh_frames(q, robot)
        for i, link in enumerate(LINKS):
            # link i+1 frame = DH frame i, turned by q_{i+1} about z and moved d_{i+1} along it
            want = frames[i] @ dh_matrix(q[i], model.d[i], 0.0, 0.0)
            assert np.allclose(_link_pose_base(client, body, names[link]), want, atol=1e-6), link
        tool0 = kin.forward(torch.tensor(q)).numpy()
        assert np.allclose(_link_pose_base(client, body, names["tool0"]), tool0, atol=1e-6)
        assert np.allclose(_link_pose_base(client, body, names["base"]), np.eye(4), atol=1e-12)


@pytest.mark.parametrize("pose", ["ready", "home"])
def test_named_poses_are_free_of_self_collision(world, pose):
    robot, client, body, names = world
    model = load_robot_model(robot)
    _set(client, body, names, model, model.poses[pose])
    pybullet.performCollisionDetection(physicsClientId=client)
    contacts = pybullet.getContactPoints(bodyA=body, bodyB=body, physicsClientId=client)
    assert contacts == (), [(c[3], c[4], c[8]) for c in contacts]


def test_folded_elbow_collides():
    """The geometry is not empty: folding the forearm back onto the upper arm is a self-collision."""
    client = pybullet.connect(pybullet.DIRECT)
    try:
        model = load_robot_model("ur10")
        flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        body = pybullet.loadURDF(str(model.urdf), useFixedBase=True, flags=flags, physicsClientId=client)
        names = {
            pybullet.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
            for j in range(pybullet.getNumJoints(body, physicsClientId=client))
        }
        _set(client, body, names, model, [0.0, -math.pi / 2, 3.1, 0.0, math.pi / 2, 0.0])
        pybullet.performCollisionDetection(physicsClientId=client)
        assert len(pybullet.getContactPoints(bodyA=body, bodyB=body, physicsClientId=client)) > 0
    finally:
        pybullet.disconnect(client)


def _expected_shapes(model):
    """(link, kind, radius, length, centre, axis) of every shape the URDF should hold, link frames, m."""
    shapes = []
    for link, caps in link_capsules(model).items():
        spheres = []
        for cap in caps:
            p0, p1 = np.array(cap.p0), np.array(cap.p1)
            if not cap.is_sphere:
                length = float(np.linalg.norm(p1 - p0))
                shapes.append((link, "Cylinder", cap.radius, length, (p0 + p1) / 2, (p1 - p0) / length))
            for end in (p0,) if cap.is_sphere else (p0, p1):
                if not any(np.allclose(end, c) and r == cap.radius for c, r in spheres):
                    spheres.append((end, cap.radius))
                    shapes.append((link, "Sphere", cap.radius, 0.0, end, None))
    return shapes


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("kind", ["COLLISION", "VISUAL"])
def test_a_standard_urdf_parser_reads_every_shape(robot, kind):
    """urdfdom (through Pinocchio) reads the chain and every capsule as a cylinder and end spheres.

    urdfdom only logs a shape it cannot read (``<capsule>``) and drops it, so the test counts them.
    """
    model = load_robot_model(robot)
    assert "<capsule" not in model.urdf.read_text(), "<capsule> is not in the URDF spec"
    pin = pytest.importorskip("pinocchio")
    pm = pin.buildModelFromUrdf(str(model.urdf))
    assert [pm.names[i] for i in range(1, pm.njoints)] == list(model.joints)
    geom = pin.buildGeomFromUrdf(pm, str(model.urdf), getattr(pin.GeometryType, kind))
    want = _expected_shapes(model)
    got = []
    for obj in geom.geometryObjects:
        shape, pose = obj.geometry, obj.placement  # placement: in the link frame (the parent joint's)
        length = 2 * shape.halfLength if type(shape).__name__ == "Cylinder" else 0.0
        got.append((pm.frames[obj.parentFrame].name, type(shape).__name__, shape.radius, length, pose))
    assert len(got) == len(want), (len(got), len(want))
    for link, name, radius, length, centre, axis in want:
        match = [
            g
            for g in got
            if g[:2] == (link, name)
            and abs(g[2] - radius) < 1e-12
            and abs(g[3] - length) < 1e-12
            and np.allclose(g[4].translation, centre, atol=1e-12)
            and (axis is None or np.allclose(g[4].rotation[:, 2], axis, atol=1e-12))
        ]
        assert len(match) == 1, (link, name, centre)
    # the chain: tool0 from Pinocchio's model of the URDF vs the DH formula (base_link = Base turned by pi)
    data = pm.createData()
    for q in np.random.default_rng(5).uniform(model.q_min, model.q_max, size=(5, 6)):
        pin.forwardKinematics(pm, data, q)
        pin.updateFramePlacements(pm, data)
        tool0 = data.oMf[pm.getFrameId("tool0")].homogeneous
        assert np.allclose(np.diag([-1.0, -1.0, 1.0, 1.0]) @ tool0, dh_fk(q, robot), atol=1e-9)
