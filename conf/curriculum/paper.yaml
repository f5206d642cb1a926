# The paper's curriculum (§IV.C, Algorithm 3): target radius around the start TCP and the success rate
# over the last `window` finished episodes that advances past each stage. curriculum=paper (make train
# uses none: docs/training.md measures both).
name: paper
window: 20
stages:
  - {radius: 0.10, threshold: 0.60}
  - {radius: 0.15, threshold: 0.70}
  - {radius: 0.20, threshold: 0.80}
  - {radius: null, threshold: 0.85}   # whole workspace; the last stage never advances
