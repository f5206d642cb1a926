"""Robot configs load, and bad ones fail with an error that names the problem."""

from __future__ import annotations

import copy
import math

import pytest
import yaml

from ur10rl.kinematics import ROBOT_NAMES, load_robot_model
from ur10rl.kinematics.model import RobotModel
from ur10rl.paths import conf_dir


def raw(name: str = "ur10") -> dict:
    return yaml.safe_load((conf_dir() / "robot" / f"{name}.yaml").read_text())


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_configs_load_with_reference_limits(name):
    m = load_robot_model(name)
    assert m.name == name and m.urdf.exists()
    # REFERENCE §1: +-2pi, elbow +-pi; 120 deg/s base and shoulder, 180 deg/s elsewhere
    assert m.q_max == pytest.approx(
        [2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi]
    )
    assert m.q_min == pytest.approx([-v for v in m.q_max])
    assert m.qd_max == pytest.approx([math.radians(v) for v in (120, 120, 180, 180, 180, 180)])
    assert set(m.poses) >= {"ready", "home"}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r["dh"].pop("d"), "missing 'd'"),
        (lambda r: r["dh"].update(a=[0.0] * 5), r"dh.a: expected a list of 6"),
        (lambda r: r["limits"].update(q_min=[7.0] * 6), "joint 1 has q_min"),
        (lambda r: r["limits"].update(qd_max=[1.0, 1.0, 1.0, 1.0, 1.0, -1.0]), "qd_max"),
        (lambda r: r["limits"].update(effort=[1.0, float("nan"), 1, 1, 1, 1]), "non-finite"),
        (lambda r: r.update(controller="cb2"), "controller"),
        (lambda r: r.pop("urdf"), "missing 'urdf'"),
    ],
)
def test_bad_configs_name_the_problem(edit, message):
    broken = copy.deepcopy(raw())
    edit(broken)
    with pytest.raises(ValueError, match=message):
        RobotModel.from_dict(broken)


def test_robot_yaml_by_path(tmp_path):
    path = tmp_path / "my_ur10.yaml"
    path.write_text(yaml.safe_dump(raw()))
    assert load_robot_model(path).d == load_robot_model("ur10").d
