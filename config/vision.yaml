# vision: step length from the two toe markers (paper section 2.3). Hardware default: the first
# camera. The sim profile overrides the source, e.g.
#   VISION_SOURCE=sim:config/scenarios/scenario1_foot_slip.yaml
# (forms: 0, /dev/video0, device:0?width=640&height=480&fps=30, file:///clip.mp4?loop=1, sim:)
source: "0"
status_period_s: 1.0
lost_after_reads: 5     # consecutive empty reads before the camera counts as lost
backoff_initial_s: 0.5
backoff_max_s: 8.0
step_length:
  hsv_lower: [170, 120, 70]   # OpenCV HSV: H 0-179, S and V 0-255; lower H > upper H wraps (red)
  hsv_upper: [10, 255, 255]
  morph_kernel_px: 3
  min_blob_area_px: 60        # a 30 mm marker at 1.25 mm/px covers about 450 px²
  mm_per_px: 1.25             # from: lfr calibrate-step IMAGE --distance-mm D --config config/vision.yaml
sim_camera:
  noise_std: 4.0
  lighting_amplitude: 0.15
  lighting_period_s: 7.0
  gradient: 0.2
