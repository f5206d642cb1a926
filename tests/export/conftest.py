from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tiny_run, shared with tests/evaluation

from tiny_run import one_thread as _one_thread  # noqa: F401  (autouse fixture)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    from tiny_run import make_tiny_run

    return make_tiny_run(tmp_path_factory.mktemp("export") / "run")


@pytest.fixture(scope="session")
def exported(tiny_run) -> dict[str, Path]:
    """policy.pt, policy.pt2 and policy.json of the tiny run (ONNX has its own, slower fixture)."""
    from ur10rl.export import export_run

    return export_run(tiny_run, formats=("pt", "pt2"))
