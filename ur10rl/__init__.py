"""ur10rl: singularity-aware path planning for the Universal Robots UR10.

Layers, in data-flow order (a lower layer never imports a higher one):
``kinematics`` -> ``safety`` -> ``envs`` -> ``rl`` -> ``export`` / ``robot``.

Importing the package is cheap: it pulls in torch and nothing heavier. PyBullet, ur_rtde and
wandb are imported only by the modules that use them.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
