"""``ur10rl-workspace``: the workspace singularity analysis (``ur10rl.kinematics.workspace``).

Run ``ur10rl-workspace`` (settings: ``conf/workspace.yaml``; outputs go to Hydra's run directory), or
override, e.g. ``ur10rl-workspace robot=ur10e xz.step=0.05 joint_samples=20000 plots=false``.
"""

from __future__ import annotations

import hydra
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from ur10rl.kinematics.workspace import WorkspaceConfig, run_analysis
from ur10rl.paths import conf_dir

ConfigStore.instance().store(name="workspace_schema", node=WorkspaceConfig)


def settings(cfg: DictConfig) -> WorkspaceConfig:
    """The typed, validated settings; SystemExit with one line for a bad value."""
    try:
        return OmegaConf.to_object(cfg)
    except ValueError as err:
        raise SystemExit(f"ur10rl-workspace: {err}") from None


@hydra.main(config_path=str(conf_dir()), config_name="workspace", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Run the analysis and write its files into Hydra's run directory."""
    out = HydraConfig.get().runtime.output_dir
    summary = run_analysis(settings(cfg), out)
    ik = summary["proposal"]["ik_thresholds"]
    print(f"ur10rl-workspace: wrote {out}; proposed IK thresholds {ik}")


if __name__ == "__main__":
    main()
