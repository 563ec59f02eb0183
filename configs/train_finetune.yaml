# The fine-tuned front-end comparison (docs/training.md, "Fine-tuned end to end"):
#   python -m illuminv_torch.training.finetune_comparison          # both folds, 3 seeds, side by side on 2 cores
#   python -m illuminv_torch.training.train --config configs/train_finetune.yaml --seeds 0,1,2   # held-out fold only
# configs/train_frontends.yaml with the backbone fine-tuned end to end: EfficientNet-Lite0 (ImageNet, stride 16,
# BatchNorm statistics kept) + GeM + linear 128-d head, its weights trained at backbone_lr (chosen on the tuning
# fold configs/train_finetune_tuning.yaml), head at lr, front-end parameters at layer_lr. Only the front end
# differs: RGB, OpenCV CLAHE (fixed), CIConv-W (learnable log2 scale) and the recipe's learnable layer.
# Train: Gardens Point day_left + day_right frames 0-99 and the ODD-numbered TILDE frames (2 x 2 tiles).
# Evaluate, never trained on: frames 100-199 of the four Gardens Point pairs (eval_pairs: both day traverses as
# references with the night traverse as queries, and the reverse: 400 queries), Nordland summer -> winter
# second half every 2nd frame, the EVEN-numbered TILDE frames (d').
layer:
  lam: 0.5
  gamma: 2.0
  mask_sigma: 0.1
  fusion_weights: [1.0, 1.0]
  shadow_compensation: 0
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
  eval_pairs: [[day_right, night_right], [day_left, night_right], [night_right, day_right], [night_right, day_left]]
  tilde_cameras: [chamonix, courbevoie, frankfurt]
  tilde_tiles: [2, 2]
  tilde_train_frames: odd
  eval_nordland: true
  nordland_half: second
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
  backbone_lr: 0.00001
  weight_decay: 0.0001
  embedding_dim: 128
  seed: 0
  threads: 1
  tolerance: 2
  log_every: 50
  output: runs/train_finetune.json
setups:
  - {name: effnet_rgb, backbone: efficientnet_lite0, frontend: rgb}
  - {name: effnet_clahe, backbone: efficientnet_lite0, frontend: clahe}
  - {name: effnet_ciconv_w, backbone: efficientnet_lite0, frontend: ciconv_w}
  - {name: effnet_learnable, backbone: efficientnet_lite0, frontend: layer}
