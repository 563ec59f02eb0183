# TUNING fold of the trained front-end comparison (docs/training.md): the mirror of configs/train_frontends.yaml, used
# to choose the recipe's learnable layer without looking at the held-out numbers.
#   OMP_NUM_THREADS=1 nice -n 19 python -m illuminv_torch.training.train \
#       --config configs/train_frontends_tuning.yaml --seeds 0,1,2
# Same backbone, head and recipe as configs/train_frontends.yaml (every key of `training` equal except the
# frames below); the folds are swapped: train on Gardens Point day_left + day_right frames 100-199 and the
# EVEN-numbered TILDE frames; evaluate day_right -> night_right on frames 0-99, Nordland summer -> winter on the
# FIRST half of the route (every 2nd frame) and TILDE d' on the ODD-numbered frames. None of these is a
# held-out frame of configs/train_frontends.yaml (whose training frames are GP 0-99 and TILDE odd).
# Setups: RGB, CLAHE, CIConv-W (the references) and three candidate learnable layers, one fixed angle per camera
# each:
#   layer_recipe   (a) the recipe's layer: lam 0.5 px, gamma 2, trust fusion with weights (1, 1), no shadow
#                      compensation; learnable lam, gamma, mask_sigma, fusion_weights
#   layer_default  (b) the default layer made learnable: scale-free cut-off (lam None), trust fusion with the
#                      default weights (1, 0.25), shadow compensation off; learnable cutoff, gamma, mask_sigma,
#                      fusion_weights
#   layer_default_shadows (c) (b) with the default shadow compensation (weight 1)
#   layer_recipe_nu (d) (a) with output nu: the Wiener reflectance alone on both sides (the night
#                      queries are grey, so the fused day references and the nu-only night queries differ);
#                      learnable lam, gamma
#   layer_recipe_lam025, layer_recipe_lam1 (e, f) (a) with the initial lam 0.25 px resp. 1 px (every
#                      other key of (a)): in 200 steps (a)'s lam moved only from 0.5 to 0.44-0.48 and (d)'s to
#                      0.39-0.44, so whether the recipe's starting value sits at the tuning optimum is open
# Decision rule (written before the run, docs/training.md): the candidate with the highest mean GP R@1 over
# seeds 0, 1, 2 whose mean TILDE d' is not below (a)'s; ties -> (a). (d) against (a) at 200 steps (written
# before its run): (d) replaces (a) if its mean GP R@1 is higher than (a)'s 0.303 and its mean NL R@1 and
# TILDE d' are not below (a)'s 0.086 and 3.23.
# (e), (f) against (a) (written before their runs; (a) is rerun beside them on the current code): the
# candidate with the higher mean GP R@1 replaces (a) in configs/train_frontends.yaml if that mean is higher than
# the rerun (a)'s and its mean NL R@1 and TILDE d' are not below (a)'s; then the held-out comparison is run once
# more and reported whatever it shows. Outcome (docs/training.md): GP R@1 (a) 0.290, (e) 0.283, (f) 0.280;
# (a) stays.
training:
  data: real
  data_root: ../shared/data
  size: [64, 112]
  pad: 8
  train_frames: [100, 200]
  eval_frames: [0, 100]
  eval_reference: day_right
  eval_query: night_right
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
  weight_decay: 0.0001
  embedding_dim: 128
  seed: 0
  threads: 1
  tolerance: 2
  log_every: 50
  output: runs/train_frontends_tuning.json
setups:
  - {name: effnet_rgb, backbone: efficientnet_lite0, frontend: rgb}
  - {name: effnet_clahe, backbone: efficientnet_lite0, frontend: clahe}
  - {name: effnet_ciconv_w, backbone: efficientnet_lite0, frontend: ciconv_w}
  - name: effnet_layer_recipe
    backbone: efficientnet_lite0
    frontend: layer
    layer:
      lam: 0.5
      gamma: 2.0
      mask_sigma: 0.1
      fusion_weights: [1.0, 1.0]
      shadow_compensation: 0
      learnable: [lam, gamma, mask_sigma, fusion_weights]
  - name: effnet_layer_default
    backbone: efficientnet_lite0
    frontend: layer
    layer:
      shadow_compensation: 0
      learnable: [cutoff, gamma, mask_sigma, fusion_weights]
  - name: effnet_layer_default_shadows
    backbone: efficientnet_lite0
    frontend: layer
    layer:
      shadow_compensation: 1
      learnable: [cutoff, gamma, mask_sigma, fusion_weights]
  - name: effnet_layer_recipe_nu
    backbone: efficientnet_lite0
    frontend: layer
    layer:
      lam: 0.5
      gamma: 2.0
      output: nu
      learnable: [lam, gamma]
  - name: effnet_layer_recipe_lam025
    backbone: efficientnet_lite0
    frontend: layer
    layer:
      lam: 0.25
      gamma: 2.0
      mask_sigma: 0.1
      fusion_weights: [1.0, 1.0]
      shadow_compensation: 0
      learnable: [lam, gamma, mask_sigma, fusion_weights]
  - name: effnet_layer_recipe_lam1
    backbone: efficientnet_lite0
    frontend: layer
    layer:
      lam: 1.0
      gamma: 2.0
      mask_sigma: 0.1
      fusion_weights: [1.0, 1.0]
      shadow_compensation: 0
      learnable: [lam, gamma, mask_sigma, fusion_weights]
