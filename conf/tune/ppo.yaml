# ur10rl-tune's default search space: one entry per train-config key (a Hydra override path).
# type: float (low, high, log) | int (low, high, log) | categorical (choices).
algo.lr: {type: float, low: 1.0e-4, high: 2.0e-3, log: true}
algo.clip_epsilon: {type: float, low: 0.1, high: 0.3}
algo.entropy_coeff: {type: float, low: 1.0e-5, high: 1.0e-2, log: true}
algo.gamma: {type: categorical, choices: [0.98, 0.99, 0.995]}
algo.lmbda: {type: float, low: 0.9, high: 0.99}
algo.epochs: {type: int, low: 2, high: 8}
algo.init_std: {type: float, low: 0.1, high: 0.5, log: true}
