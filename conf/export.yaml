# ur10rl-export: a training checkpoint -> policy.pt (TorchScript), policy.pt2 (torch.export), policy.onnx,
# policy_aoti.pt2 (AOTInductor) and policy.json (ur10rl.export). Every file is `qd_cmd = policy(q, qd, target)`
# (the stateless ones with the latch passed in and out); see docs/export_eval.md.
defaults:
  - export_schema
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

checkpoint: null      # required: a checkpoint.pt or the run directory that holds one
out_dir: null         # null: beside the checkpoint (the run directory)
with_filter: true     # false: the bare policy, without the SafetyFilter (the ablation; never for a robot)
formats: null         # null: pt, pt2 and, with the onnx extra installed, onnx; or a subset, e.g. [pt];
                      # aoti (policy_aoti.pt2: compiled C++, one arm, 0.3-0.5 ms a call here) only when
                      # named: it needs g++, compiles for a minute or two, and runs on CPUs of this
                      # architecture with this torch (CompiledPolicy.load checks both)

# The tool writes only its policy files: no Hydra run directory, no log file.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
