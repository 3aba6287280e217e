# The operator's overlay for the Lohmühlenpark test area (see `sgd augment --help` and the README).
# Kept beside the map, so local knowledge survives a fresh download from OSM:
#   sgd augment park.osm --overlay examples/overlay.yaml -o park.aug.osm
# The dates are examples: pass --now to judge the windows at another time.
version: 1

corrections:
  # Measured on site: the footway along the park's west side is 2.5 m wide, not the default 2 m.
  - way: 513377605
    set: {width: 2.5}
    note: measured with a tape, 2024-05-02
  # The main door of Berliner Tor 5 is the one towards the campus square.
  - node: 4623635466
    set: {entrance: main}
  # The lamp on this path was repaired: no longer unlit.
  - way: 34346542
    set: {lit: "yes"}

closures:
  # Construction site: the compacted footway through the park is dug up until the end of June.
  - id: park-footway-construction
    way: 513377606
    reason: construction site
    from: 2026-03-02T07:00:00Z
    until: 2026-06-30
  # A puddle that has long dried up: past its window, not written.
  - id: puddle-2024
    way: 528975063
    reason: puddle after heavy rain
    from: 2024-10-01T06:00:00Z
    until: 2024-10-03T18:00:00Z
  # Market stalls on the campus square every Saturday morning of the summer term (an area).
  - id: campus-square-market
    polygon: [[53.55612, 10.02200], [53.55612, 10.02222], [53.55595, 10.02222], [53.55595, 10.02200]]
    reason: market stalls
    from: 2026-04-04T06:00:00Z
    until: 2026-04-04T14:00:00Z
