# The thesis's user file (reference_thesis_users.xml): young and fit.
name: jung_und_fit
description: Young and fit; uneven surfaces matter less.
walking_speed: 1.2
surface:
  asphalt: 1.0
  paving_stones: 1.0
  compacted: 1.0
  gravel: 1.5
  cobblestone: 3.0
  sand: 5.0
