"""One source for every setting: the YAML in conf/. A schema dataclass's default equals the value its
YAML file gives, so code that builds a dataclass directly gets what ``ur10rl-train`` / ``ur10rl-eval``
run with, and the two can never drift apart.

Each YAML file is loaded with OmegaConf (``defaults`` and ``hydra`` dropped, interpolations resolved);
a file with config groups in its ``defaults`` list is composed from the group members that list names.
Every key the YAML sets is checked, recursively through nested dataclasses:

- a field with a default: the default equals the YAML value;
- a field without one (``MISSING``, or a required field): nothing to compare, the YAML is the only
  source; a nested dataclass without a default is still walked, so none of its fields may grow a
  default that disagrees. A config group of the composed file is the exception: its own pair below
  checks its dataclass against the group member (``conf/train.yaml`` may change a member's values,
  e.g. ``curriculum.window``, only where ``TrainConfig`` has no default for the group).

Alternatives are not the defaults and differ on purpose: conf/robot/ur10e.yaml, conf/task/paper_xz.yaml,
conf/curriculum/paper.yaml, conf/experiment/smoke.yaml, conf/logger/{wandb,mlflow,tensorboard}.yaml,
conf/env/pybullet.yaml, conf/collector/ray.yaml. Only the default member of each group (the one
``conf/train.yaml``'s ``defaults`` list names) is compared in full. An alternative is compared only on
the keys the default member does not set (conf/env/pybullet.yaml's ``num_workers``...,
conf/logger/wandb.yaml's ``online``...): the dataclass defaults of those keys come from that
alternative alone.

``task.weights`` (the reward weights) is left out: it is covered by tests/envs/test_rewards.py.
"""

from __future__ import annotations

import dataclasses
import enum
from pathlib import Path
from typing import Any, get_type_hints

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import MISSING, OmegaConf

from ur10rl.cli.export import ExportConfig
from ur10rl.envs.config import EnvConfig, TaskConfig
from ur10rl.evaluation.config import EvalConfig
from ur10rl.kinematics.ik.config import IKConfig
from ur10rl.kinematics.workspace import WorkspaceConfig
from ur10rl.paths import conf_dir
from ur10rl.rl.config import LoggerConfig, TrainConfig
from ur10rl.rl.curriculum import CurriculumConfig
from ur10rl.rl.distributed import CollectorConfig
from ur10rl.rl.ppo import PPOConfig
from ur10rl.robot.config import BackendConfig, MonitorConfig
from ur10rl.safety.config import SafetyConfig

CONF = conf_dir()


def _load(rel: str) -> dict[str, Any]:
    """A YAML file of conf/ as plain data, without its ``defaults`` list and ``hydra`` section."""
    node = OmegaConf.load(CONF / rel)
    for key in ("defaults", "hydra"):
        node.pop(key, None)
    return OmegaConf.to_container(node, resolve=True)


def _groups(rel: str) -> dict[str, str]:
    """The group members a primary config's ``defaults`` list names: {group: member}."""
    out = {}
    for entry in OmegaConf.to_container(OmegaConf.load(CONF / rel)).get("defaults", []):
        if isinstance(entry, dict):
            ((group, member),) = entry.items()
            if member is not None and not group.startswith(("optional ", "override ")):
                out[group] = member
    return out


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return MISSING


def _plain(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, enum.Enum):
        return x.value
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    return x


def _drift(default: Any, value: Any, path: str, skip: frozenset[str]) -> list[str]:
    """Where a default (a dataclass instance, or a plain value) disagrees with the YAML value."""
    if dataclasses.is_dataclass(default) and isinstance(value, dict):
        out = []
        for key, v in value.items():
            where = f"{path}.{key}"
            if where in skip:
                continue
            if not hasattr(default, key):
                out.append(f"{where}: in the YAML, not a field of {type(default).__name__}")
                continue
            out += _drift(getattr(default, key), v, where, skip)
        return out
    d = _plain(default)
    return [] if d == value else [f"{path}: dataclass default {_short(d)}, YAML {_short(value)}"]


def _short(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 120 else text[:117] + "..."


def drift(
    cls: type,
    data: dict[str, Any],
    path: str = "",
    skip: frozenset[str] = frozenset(),
    groups: frozenset[str] = frozenset(),
) -> list[str]:
    """Every key of ``data`` (a YAML file's values) whose ``cls`` default disagrees with it, and every
    key ``cls`` does not have. ``groups``: the config groups of a composed file (their members are
    checked by their own pairs where ``cls`` has no default for them)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = get_type_hints(cls)
    out = []
    for key, value in data.items():
        where = f"{path}.{key}" if path else key
        if where in skip:
            continue
        if key not in fields:
            out.append(f"{where}: in the YAML, not a field of {cls.__name__}")
            continue
        default = _default(fields[key])
        if default is not MISSING:
            out += _drift(default, value, where, skip)
        elif key not in groups and dataclasses.is_dataclass(hints[key]) and isinstance(value, dict):
            out += drift(hints[key], value, where, skip)
    return out


@dataclasses.dataclass(frozen=True)
class Pair:
    """A schema and the YAML file in conf/ that gives its values."""

    schema: type
    yaml: str
    skip: frozenset[str] = frozenset()  # keys left out (dotted paths)
    beside: str | None = None  # an alternative member: only the keys this default member does not set

    def values(self) -> tuple[dict[str, Any], frozenset[str]]:
        """The YAML's values and the config groups composed into them."""
        if self.beside is not None:
            base = _load(self.beside)
            return {k: v for k, v in _load(self.yaml).items() if k not in base}, frozenset()
        groups = _groups(self.yaml)
        if not groups:
            return _load(self.yaml), frozenset()
        parts = [{group: _load(f"{group}/{member}.yaml")} for group, member in groups.items()]
        merged = OmegaConf.merge(*parts, _load(self.yaml))  # the file itself last: its _self_ is
        return OmegaConf.to_container(merged, resolve=True), frozenset(groups)

    def drift(self) -> list[str]:
        data, groups = self.values()
        assert data, f"conf/{self.yaml} sets nothing to compare"
        return drift(self.schema, data, skip=self.skip, groups=groups)


# BackendConfig serves both backends: its only defaults are None, for the fields one backend does not
# use; the other's YAML sets them (test_backend_defaults_are_none_where_...).
BACKEND_ONLY = {
    "ursim": frozenset({"host", "power_on", "stop_script_on_close"}),
    "pybullet": frozenset({"substeps", "gui"}),
}

PAIRS = [
    Pair(TrainConfig, "train.yaml", skip=frozenset({"task.weights"})),
    Pair(EnvConfig, "env/kinematic.yaml"),
    Pair(EnvConfig, "env/pybullet.yaml", beside="env/kinematic.yaml"),
    Pair(TaskConfig, "task/reach3d.yaml", skip=frozenset({"weights"})),
    Pair(SafetyConfig, "safety/default.yaml"),
    Pair(PPOConfig, "algo/ppo.yaml"),
    Pair(CurriculumConfig, "curriculum/none.yaml"),
    Pair(LoggerConfig, "logger/csv.yaml"),
    Pair(CollectorConfig, "collector/local.yaml"),
    Pair(CollectorConfig, "collector/ray.yaml", beside="collector/local.yaml"),
    Pair(LoggerConfig, "logger/wandb.yaml", beside="logger/csv.yaml"),
    Pair(LoggerConfig, "logger/mlflow.yaml", beside="logger/csv.yaml"),
    Pair(EvalConfig, "evaluation/eval.yaml"),
    Pair(IKConfig, "ik/default.yaml"),
    Pair(WorkspaceConfig, "workspace.yaml"),
    Pair(ExportConfig, "export.yaml"),
    Pair(MonitorConfig, "monitor/default.yaml"),
    Pair(BackendConfig, "backend/ursim.yaml", skip=BACKEND_ONLY["ursim"]),
    Pair(BackendConfig, "backend/pybullet.yaml", skip=BACKEND_ONLY["pybullet"]),
]


@pytest.mark.parametrize("pair", PAIRS, ids=[f"{p.schema.__name__}-{p.yaml}" for p in PAIRS])
def test_dataclass_defaults_are_the_yaml_values(pair):
    problems = pair.drift()
    assert not problems, f"{pair.schema.__name__} vs conf/{pair.yaml}:\n  " + "\n  ".join(problems)


def test_the_check_finds_a_drift():
    train = PAIRS[0]
    data, groups = train.values()
    data = data | {"total_frames": data["total_frames"] + 1, "env": data["env"] | {"num_envs": 3}}
    data["algo"] = data["algo"] | {"hidden": [64]}
    data["eval"] = 1
    problems = drift(TrainConfig, data, skip=train.skip, groups=groups)
    assert [p.split(":")[0] for p in problems] == ["env.num_envs", "algo.hidden", "total_frames", "eval"]
    # a default grown inside a dataclass that has none (as SafetyConfig's sections) is found too
    inner = dataclasses.make_dataclass("Braking", [("clearance", float, dataclasses.field(default=0.5))])
    outer = dataclasses.make_dataclass("Safety", [("braking", inner)])
    assert drift(outer, {"braking": {"clearance": 0.01}}) == [
        "braking.clearance: dataclass default 0.5, YAML 0.01"
    ]


def _within(part: Any, whole: Any) -> bool:
    """Every key of ``part`` is in ``whole`` with the same value (recursively)."""
    if isinstance(part, dict):
        return isinstance(whole, dict) and all(k in whole and _within(v, whole[k]) for k, v in part.items())
    return part == whole


@pytest.mark.parametrize("primary", ["train", "workspace"])
def test_the_composition_here_is_hydras(primary):
    """The values compared above are those Hydra composes for ``ur10rl-train`` / ``ur10rl-workspace``."""
    import ur10rl.cli.workspace  # noqa: F401  (registers workspace_schema)
    from ur10rl.rl.config import register_schemas

    register_schemas()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose(primary)
    finally:
        GlobalHydra.instance().clear()
    hydra = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    ours, _ = Pair(object, f"{primary}.yaml").values()
    assert _within(ours, hydra)


def test_backend_defaults_are_none_where_the_other_backend_does_not_use_the_field():
    defaulted = {f.name: _default(f) for f in dataclasses.fields(BackendConfig) if _default(f) is not MISSING}
    assert defaulted == dict.fromkeys(BACKEND_ONLY["ursim"] | BACKEND_ONLY["pybullet"])
    for backend, own in BACKEND_ONLY.items():
        keys = set(_load(f"backend/{backend}.yaml"))
        assert own <= keys and not (set(defaulted) - own) & keys, backend


def test_the_paper_curriculum_is_paper_yaml():
    paper = CurriculumConfig.paper()
    assert _plain(paper.stages) == _load("curriculum/paper.yaml")["stages"]
    assert (paper.name, paper.window) == (
        _load("curriculum/paper.yaml")["name"],
        _load("curriculum/paper.yaml")["window"],
    )
