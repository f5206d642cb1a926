"""ur10rl: singularity-aware path planning for the Universal Robots UR10.

Layers, in data-flow order (a lower layer never imports a higher one; tests/test_package.py checks):
``motion`` (how the arm follows a command) -> ``kinematics`` -> ``safety`` -> ``envs`` -> ``rl`` ->
``export`` / ``robot`` -> ``ursim`` (the stand-in controller) / ``evaluation`` -> ``cli``.

Importing the package is cheap: it pulls in torch and nothing heavier. PyBullet, ur_rtde and
wandb are imported only by the modules that use them.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
