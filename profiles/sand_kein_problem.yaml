# The thesis's second user (thesis §7.6): sand and loose surfaces are no problem.
name: sand_kein_problem
description: Loose surfaces (sand, gravel, cobblestone) are no problem for this user.
surface:
  asphalt: 1.0
  paving_stones: 1.0
  compacted: 1.0
  gravel: 1.5
  cobblestone: 1.8
  sand: 2.0
