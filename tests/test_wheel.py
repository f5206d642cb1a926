"""The package outside a checkout: build the wheel, install it into a fresh venv, train there.

The fresh venv gets the wheel (``--no-deps``) and sees this venv's installed dependencies through a
``.pth`` line (the packages only: the editable install's hook is not loaded there, so ``ur10rl`` can
only come from the wheel). pybullet, ur_rtde, the trackers and Ray are blocked in it: the core
(``pip install ur10rl`` without extras) must train, evaluate and export on the kinematic env.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXTRAS_ONLY = ("pybullet", "rtde_control", "rtde_receive", "wandb", "mlflow", "tensorboard", "ray")
BLOCK = f"""import sys
for name in {EXTRAS_ONLY!r}:
    sys.modules[name] = None  # import fails, as where the extra is not installed
"""


def _source_copy(dest: Path) -> Path:
    """The files git tracks or would (a clone, plus new files not ignored): the build writes nothing here."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    )
    for rel in listed.stdout.decode().split("\0"):
        if rel and (ROOT / rel).is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest / rel)
    return dest


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout to know which files are the source")
    src = _source_copy(tmp_path_factory.mktemp("src"))
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", dist, src],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    (found,) = dist.glob("ur10rl-*.whl")
    return found


def test_the_wheel_carries_the_configs_the_urdfs_and_the_type_marker(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in ("conf/train.yaml", "conf/evaluation/eval.yaml", "conf/experiment/smoke.yaml"):
        assert f"ur10rl/_data/{rel}" in names, rel
    for urdf in (ROOT / "assets" / "urdf").glob("*.urdf"):
        assert f"ur10rl/_data/assets/urdf/{urdf.name}" in names
    assert "ur10rl/py.typed" in names
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    requires = [
        line
        for line in zipfile.ZipFile(wheel).read(meta).decode().splitlines()
        if line.startswith("Requires-Dist")
    ]
    core = [r for r in requires if "extra ==" not in r]
    for optional in ("pybullet", "ur_rtde", "wandb", "mlflow", "tensorboard", "onnx", "ray"):
        assert not any(optional in r for r in core), (optional, core)
        assert any(optional in r for r in requires), optional  # in an extra


@pytest.mark.slow
def test_the_wheel_trains_in_a_fresh_venv_outside_the_checkout(wheel, tmp_path):
    fresh = tmp_path / "venv"
    venv.create(fresh, with_pip=False)
    py = fresh / "bin" / "python"
    site = Path(subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())  # fmt: skip
    ours = sysconfig.get_paths()["purelib"]
    (site / "deps.pth").write_text(ours + "\n")
    (site / "sitecustomize.py").write_text(BLOCK)
    subprocess.run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "-q", wheel],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    env = {k: v for k, v in os.environ.items() if not k.startswith(("UR10RL_", "PYTHON"))}
    work = tmp_path / "elsewhere"
    work.mkdir()
    probe = "import ur10rl.paths as p; print(p.__file__); print(p.project_root())"
    where = subprocess.run([py, "-c", probe], cwd=work, env=env, capture_output=True, text=True,
                           check=True).stdout.split()  # fmt: skip
    assert where[0].startswith(str(site)) and where[1] == str(site / "ur10rl" / "_data"), where
    args = ["experiment=smoke", "env.num_envs=64", "algo.frames_per_batch=2048", "total_frames=4096",
            "eval_episodes=8", "eval_targets=[cell]", "export_formats=[pt]", "hydra.run.dir=run"]  # fmt: skip
    out = subprocess.run([fresh / "bin" / "ur10rl-train", *args], cwd=work, env=env, capture_output=True,
                         text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "held-out success rate" in out.stdout
    for name in ("checkpoint.pt", "eval.json", "policy.pt", "policy.json"):
        assert (work / "run" / name).is_file(), name
    blocked = subprocess.run([py, "-c", "import pybullet"], cwd=work, env=env, capture_output=True, text=True)
    assert blocked.returncode != 0  # the extras really were absent


def test_ur10rl_home_overrides_the_data_folders_and_a_wrong_one_is_named(monkeypatch, tmp_path):
    from ur10rl.paths import conf_dir, project_root

    monkeypatch.setenv("UR10RL_HOME", str(tmp_path))
    with pytest.raises(FileNotFoundError, match=f"UR10RL_HOME={tmp_path} has no conf/ and assets/"):
        project_root()
    (tmp_path / "conf").mkdir()
    (tmp_path / "assets").mkdir()
    assert conf_dir() == tmp_path / "conf"
