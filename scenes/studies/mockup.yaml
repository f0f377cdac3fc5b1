# sltwin study mockup (paper Fig. 5 and 7): the defaults, spelled out. Every key is optional.
# scene: ../satellite_mockup.yaml   # base scene: the demo's satellite mockup
# seed: 1
captures: 1                        # still captures (fresh sensor noise each)
good_fraction_of_distance: 0.01    # a pixel counts when within 1 % of distance of the truth
min_coverage_visible: 0.5          # a part is "visible" from this coverage
image_step: 2                      # the depth image drawn at every 2nd pixel
quick:
  captures: 1
