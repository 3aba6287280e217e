# A user who must avoid kerbs and steps altogether (e.g. unsteady on their feet).
name: no_kerbs_no_steps
description: Must avoid kerbs and steps; slopes are costly too.
walking_speed: 0.7
curb: 50.0
slope: 3.0
limits:
  steps: impassable
  max_curb: 0.03            # lowered kerbs only
  max_slope: 6.0
