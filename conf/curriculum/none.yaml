# No curriculum: targets from the whole workspace from the start.
name: none
window: 20
stages:
  - {radius: null, threshold: 1.0}
