# The trained front-end comparison (docs/training.md):
#   python -m illuminv_torch.training.train --config configs/train_frontends.yaml --seeds 0,1,2
# One backbone and head for every row: EfficientNet-Lite0 (ImageNet, frozen, stride 16) + GeM + linear 128-d
# head, trained with the multi-similarity loss; only the front end differs: RGB, OpenCV CLAHE (fixed),
# CIConv-W (its log2 scale learnable, lr layer_lr) and the learnable layer of the `layer` section (the
# recipe's: initialised at the paper's values, one fixed angle per camera; kept after the tuning fold
# configs/train_frontends_tuning.yaml, where it beat the default layer made learnable, docs/training.md).
# Train: Gardens Point day_left + day_right frames 0-99 and the ODD-numbered frames of the three TILDE webcams
# (2 x 2 tiles). Evaluate, never trained on: day_right -> night_right frames 100-199 (Recall@K), Nordland
# summer -> winter second half every 2nd frame (Recall@K) and the EVEN-numbered TILDE frames (d').
layer:
  lam: 0.5
  gamma: 2.0
  mask_sigma: 0.1
  fusion_weights: [1.0, 1.0]
  shadow_compensation: 0           # as measured in docs/training.md (before the default compensation existed)
  learnable: [lam, gamma, mask_sigma, fusion_weights]
training:
  data: real
  data_root: ../shared/data
  size: [64, 112]
  pad: 8
  train_frames: [0, 100]
  eval_frames: [100, 200]
  eval_reference: day_right
  eval_query: night_right
  tilde_cameras: [chamonix, courbevoie, frankfurt]
  tilde_tiles: [2, 2]
  tilde_train_frames: odd
  eval_nordland: true
  nordland_step: 2
  eval_tilde: true
  angle: camera
  angle_frames: 16
  steps: 200
  places_per_batch: {gardens_point: 10, tilde: 6}
  images_per_place: 2
  negative_ignore: 2
  grey_prob: 0.5
  lr: 0.001
  layer_lr: 0.01
  weight_decay: 0.0001
  embedding_dim: 128
  seed: 0
  threads: 1
  tolerance: 2
  log_every: 50
  output: runs/train_frontends.json
setups:
  - {name: effnet_rgb, backbone: efficientnet_lite0, frontend: rgb}
  - {name: effnet_clahe, backbone: efficientnet_lite0, frontend: clahe}
  - {name: effnet_ciconv_w, backbone: efficientnet_lite0, frontend: ciconv_w}
  - {name: effnet_learnable, backbone: efficientnet_lite0, frontend: layer}
