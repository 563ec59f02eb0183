# The paper's layer with lambda scaled for the working resolution: the Wiener cut-off of lambda = 0.5 at a
# 320-pixel width is kept fixed in cycles per image width, lambda(w) = 0.5 * (320 / w) ** gamma
# (illuminv_torch.wiener.cutoff.resolution_aware_lambda). Set width to your working width (112: the training recipe, configs/train.yaml).
# The layer's default does the same by itself with a cut-off in cycles per image width (IlluminationInvariant(cutoff=...)).
layer:
  lam:
    rule: resolution_aware
    width: 112
    reference_width: 320
    reference_lambda: 0.5
  gamma: 2.0
  fixed_angle: null
  mask_sigma: 0.1
  fusion_weights: [1.0, 1.0]
  normalize: true            # eq. 14 on standardised terms, as the paper preset
  output: fused
