# Overlay for the paper's Fig. 5 experiment: start from q = 0 (leg stretched horizontally,
# foot in line with the shank), which lies outside the ankle's human range, so the hard
# stops are off. Use after config/llrr.yaml: --params-file config/llrr.yaml --params-file
# config/paper_fig5.yaml (llrr-simulate: --params config/llrr.yaml config/paper_fig5.yaml).
/**/llrr_plant:
  ros__parameters:
    limits_enabled: false
    hip:
      initial_position: 0.0
    knee:
      initial_position: 0.0
    ankle:
      initial_position: 0.0
