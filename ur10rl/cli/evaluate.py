"""``ur10rl-eval``: a policy and its baselines on one held-out set (``ur10rl.evaluation``).

    ur10rl-eval checkpoint=outputs/train/<run>                      # 200 sampled pairs, kinematic
    ur10rl-eval checkpoint=<run> backend=pybullet episodes=50
    ur10rl-eval policy=<run>/policy.pt eval.starts_file=s.csv eval.targets_file=t.csv
    ur10rl-eval checkpoint=<run> backend=ursim robot.host=127.0.0.1 robot.model=ur10 episodes=20
    ur10rl-eval checkpoint=<run> backend=ursim preset=paper_demo

Writes eval.json, trajectories_<method>.npz, tcp_paths.png and mu_distance.png (and, on ursim, the
monitor's monitor.jsonl) into the run directory (``hydra.run.dir``) and prints the table. Bad input (a
missing file, a bad row, a controller that runs another robot model or does not answer) fails with one
line, exit status 2 and no run directory. A robot lost mid-run (link, control program, bad joint data,
protective stop) ends the run after writing eval.json with the episode marked: exit status 1.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from ur10rl.evaluation.config import EvalConfig, register_schema
from ur10rl.paths import conf_dir

register_schema()


# its own search path (conf/evaluation/): conf/backend/ would turn `backend=...` into a group choice
@hydra.main(config_path=str(conf_dir() / "evaluation"), config_name="eval", version_base="1.3")
def main(raw: DictConfig) -> None:
    from ur10rl.evaluation import EvaluationAborted, evaluate
    from ur10rl.robot.base import RobotError

    out = Path(HydraConfig.get().runtime.output_dir)
    try:
        cfg: EvalConfig = OmegaConf.to_object(raw)
        doc = evaluate(cfg.validate(), out)
    except EvaluationAborted as err:  # eval.json holds what ran, the last episode marked
        print(err.doc["table"])
        print(f"ur10rl-eval: {str(err).splitlines()[0]}", file=sys.stderr)
        print(f"ur10rl-eval: wrote {out / 'eval.json'} (incomplete)", file=sys.stderr)
        sys.exit(1)
    except (FileNotFoundError, ValueError, RobotError) as err:  # bad input: one line, nothing left behind
        shutil.rmtree(out, ignore_errors=True)
        cwd = Path.cwd().resolve()
        for parent in out.resolve().parents:  # nor an empty outputs/eval/ below the working directory
            if parent == cwd or not parent.is_relative_to(cwd) or any(parent.iterdir()):
                break
            parent.rmdir()
        print(f"ur10rl-eval: {str(err).splitlines()[0]}", file=sys.stderr)
        sys.exit(2)
    print(doc["table"])
    print(f"ur10rl-eval: wrote {out / 'eval.json'}")


if __name__ == "__main__":
    main()
