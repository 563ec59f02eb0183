# Shakeri & Zhang (IROS 2016): the paper's settings.
# lambda = 0.5 and gamma = 2 (eq. 4 and 7); the invariant angle is searched per image by entropy
# minimisation over 0-180 degrees (Sec. III-B); I'' fuses nu and I' with the brightness mask (eq. 14), each
# standardised per image first (normalize: true; the paper is silent on the scales). Not the layer's default:
# IlluminationInvariant() uses a cut-off in cycles per image width and the trust fusion (docs/results.md).
layer:
  lam: 0.5
  gamma: 2.0
  eps: 0.00392156862745098   # 1/255
  linearize: false
  chromaticity: band_ratio
  fixed_angle: null          # search it
  tracking: "off"
  estimator: fixed
  prior: null                # the paper's plain entropy search (no sRGB angle prior)
  mask_sigma: 0.1
  fusion_weights: [1.0, 1.0]
  normalize: true
  output: fused
