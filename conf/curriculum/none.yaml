# No curriculum: targets from the whole workspace from the start. make train's default: under its
# 15 minutes it ends 5 points above the paper's stages on held-out pairs (docs/training.md).
name: none
window: 20
stages:
  - {radius: null, threshold: 1.0}
