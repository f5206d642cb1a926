"""``ur10rl-export``: a checkpoint -> policy.pt, policy.pt2, policy.onnx, policy_aoti.pt2, policy.json.

    ur10rl-export checkpoint=outputs/train/<run>              # files beside the checkpoint
    ur10rl-export checkpoint=<run>/checkpoint.pt out_dir=deploy formats=[pt,pt2]
    ur10rl-export checkpoint=<run> formats=[pt,aoti]          # + the compiled one-arm file (needs g++)
    ur10rl-export checkpoint=<run> with_filter=false          # the bare policy (ablations only)

A bad argument (no checkpoint, not a checkpoint, unknown format) fails with one line and a nonzero exit,
and nothing is written.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from ur10rl.paths import conf_dir


@dataclass
class ExportConfig:
    """``conf/export.yaml``."""

    checkpoint: str | None = None
    out_dir: str | None = None
    with_filter: bool = True
    formats: list[str] | None = None


ConfigStore.instance().store(name="export_schema", node=ExportConfig)


def _fail(message: str) -> None:
    print(f"ur10rl-export: {message}", file=sys.stderr)
    sys.exit(2)


@hydra.main(config_path=str(conf_dir()), config_name="export", version_base="1.3")
def main(raw: DictConfig) -> None:
    from ur10rl.export import export_run

    cfg: ExportConfig = OmegaConf.to_object(raw)
    if cfg.checkpoint is None:
        _fail("checkpoint=<checkpoint.pt or run directory> is required")
    formats = tuple(cfg.formats) if cfg.formats is not None else None
    try:
        paths = export_run(cfg.checkpoint, cfg.out_dir, cfg.with_filter, formats)
    except (FileNotFoundError, ValueError) as err:
        _fail(str(err).splitlines()[0])
    names = ", ".join(str(p) for p in paths.values())
    print(f"ur10rl-export: wrote {names}{'' if cfg.with_filter else ' (without the safety filter)'}")


if __name__ == "__main__":
    main()
