from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "export"))  # tiny_run

from tiny_run import one_thread as _one_thread  # noqa: F401  (autouse fixture)


@pytest.fixture(scope="session")
def short_run(tmp_path_factory) -> Path:
    """A tiny run whose episodes last 1 s (20 steps): evaluation tests stay quick."""
    from tiny_run import make_tiny_run

    return make_tiny_run(tmp_path_factory.mktemp("eval") / "run", overrides=("task.horizon_s=1.0",))
