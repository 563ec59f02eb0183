# Fast preset for a robot's camera stream: the angle is searched fully once, then tracked in a +-5 degree
# window around each stream's previous angle (Sec. III-B, "only around the detected angle from the
# previous image"); batch element b is stream b across calls. Call layer.reset() at a new sequence.
layer:
  lam: 0.5
  gamma: 2.0
  fixed_angle: null
  tracking: streams
  window: 5.0
  estimator: fixed
  prior: srgb                # the sRGB angle prior (119.3 deg) of the layer's default; null for raw frames
  mask_sigma: 0.1
  fusion_weights: [1.0, 1.0]
  output: fused
