"""`import ur10rl` stays light: no simulator, robot client or tracker behind it."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("pybullet", "rtde_control", "rtde_receive", "wandb", "pytorch_kinematics", "hydra", "matplotlib")


def test_import_does_not_pull_in_heavy_dependencies():
    code = f"import sys, ur10rl, ur10rl.kinematics; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"imported eagerly: {out.stdout.strip()}"


def test_version_is_exposed():
    import ur10rl

    assert ur10rl.__version__.count(".") == 2


# data-flow order (README): a module may import from its own layer and the ones before it only
LAYERS = {
    "paths": 0, "outcome": 0, "machine": 0, "motion": 0, "kinematics": 1, "safety": 2, "envs": 3, "rl": 4,
    "export": 5, "robot": 5, "standin": 6, "evaluation": 6, "cli": 7,
}  # fmt: skip


def test_lower_layers_never_import_higher_ones():
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "ur10rl"
    bad = []
    for path in root.rglob("*.py"):
        rel = path.relative_to(root).parts
        if len(rel) == 1:
            continue  # ur10rl/__init__.py, paths.py
        own = LAYERS[rel[0] if len(rel) > 1 else path.stem]
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ur10rl."):
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("ur10rl.")]
            for name in names:
                layer = name.split(".")[1]
                if LAYERS.get(layer, 0) > own:
                    bad.append(f"{'/'.join(rel)} imports {name}")
    assert bad == [], bad
