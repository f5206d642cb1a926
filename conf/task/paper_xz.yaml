# The paper's setting (§IV.A, §V.D): targets (x, 0, z) in the XZ plane of the Base frame. Start
# configurations are turned about the base axis so their TCP lies in that plane too, which keeps the
# curriculum radii meaningful. Everything else as reach3d.
defaults:
  - reach3d
  - _self_
name: paper_xz
plane: xz
workspace_targets: 0.0   # targets by position are not drawn in a plane
