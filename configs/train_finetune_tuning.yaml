# TUNING fold of the fine-tuned comparison (configs/train_finetune.yaml), where backbone_lr is chosen:
#   OMP_NUM_THREADS=1 python -m illuminv_torch.training.train --config configs/train_finetune_tuning.yaml \
#       --set training.backbone_lr=0.00001      # and 0.0001
# Every key equal to configs/train_finetune.yaml except the folds, swapped: train on Gardens Point frames 100-199
# and the EVEN-numbered TILDE frames; evaluate the four pairs on frames 0-99, Nordland's FIRST half and the
# ODD-numbered TILDE frames. None of these is a held-out frame of configs/train_finetune.yaml.
# Decision rule (fixed before the runs): the backbone_lr with the highest mean over the four front ends of
# their GP pairs R@1 (seed 0): one schedule for every front end, favouring none.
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
  train_frames: [100, 200]
  eval_frames: [0, 100]
  eval_reference: day_right
  eval_query: night_right
  eval_pairs: [[day_right, night_right], [day_left, night_right], [night_right, day_right], [night_right, day_left]]
  tilde_cameras: [chamonix, courbevoie, frankfurt]
  tilde_tiles: [2, 2]
  tilde_train_frames: even
  eval_nordland: true
  nordland_half: first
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
  output: runs/train_finetune_tuning.json
setups:
  - {name: effnet_rgb, backbone: efficientnet_lite0, frontend: rgb}
  - {name: effnet_clahe, backbone: efficientnet_lite0, frontend: clahe}
  - {name: effnet_ciconv_w, backbone: efficientnet_lite0, frontend: ciconv_w}
  - {name: effnet_learnable, backbone: efficientnet_lite0, frontend: layer}
