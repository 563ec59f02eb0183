# Training recipe: python -m illuminv_torch.training.train --config configs/train.yaml
# Train: Gardens Point day_left + day_right frames 0-99 (frame i of both = place i) and the three TILDE
# webcams cut into 2 x 2 fixed tiles (one tile over all its day/night frames = one place).
# Evaluate: day_right (reference) -> night_right (query) frames 100-199, Recall@K.
# The `layer` section is the learnable layer (initialised at the paper's values); each camera gets a fixed
# invariant angle estimated from its own training frames (training.angle: camera).
layer:
  lam: 0.5
  gamma: 2.0
  mask_sigma: 0.1
  fusion_weights: [1.0, 1.0]
  shadow_compensation: 0           # as measured in docs/training.md (before the default compensation existed)
  learnable: [lam, gamma, mask_sigma, fusion_weights]
training:
  data: real
  data_root: ../shared/data        # relative to the working directory (the repository root)
  size: [64, 112]                  # crop fed to the backbone (H, W); images are cached at size + 2 * pad
  pad: 8
  train_frames: [0, 100]
  eval_frames: [100, 200]
  eval_reference: day_right
  eval_query: night_right
  tilde_cameras: [chamonix, courbevoie, frankfurt]
  tilde_tiles: [2, 2]
  angle: camera
  angle_frames: 16
  steps: 200
  places_per_batch: {gardens_point: 10, tilde: 6}
  images_per_place: 2
  negative_ignore: 2               # frames of one traverse this close are not negatives
  grey_prob: 0.5                   # turn a training image grey with this probability (night_right is grey)
  lr: 0.001
  layer_lr: 0.01
  weight_decay: 0.0001
  embedding_dim: 128
  seed: 0
  threads: 1                       # one intra-op thread: far faster on a shared, loaded CPU
  tolerance: 2
  log_every: 50
  output: runs/train_results.json
setups:
  - {name: zncc_grey, backbone: zncc, frontend: grey}
  - {name: zncc_paper, backbone: zncc, frontend: layer, layer: paper.yaml}
  - {name: cnn_grey, backbone: small_cnn, frontend: grey}
  - {name: cnn_paper, backbone: small_cnn, frontend: layer, layer: paper.yaml}
  - {name: cnn_resolution_aware, backbone: small_cnn, frontend: layer, layer: resolution_aware.yaml}
  - {name: cnn_learnable, backbone: small_cnn, frontend: layer}
  - {name: effnet_rgb_offshelf, backbone: efficientnet_lite0, frontend: rgb, train: false}
  - {name: effnet_paper_offshelf, backbone: efficientnet_lite0, frontend: layer, layer: paper.yaml, train: false}
  - {name: effnet_rgb, backbone: efficientnet_lite0, frontend: rgb, steps: 100}
  - {name: effnet_learnable, backbone: efficientnet_lite0, frontend: layer, steps: 100}
