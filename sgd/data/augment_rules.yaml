# The default rules of `sgd augment` (shipped with sgd as sgd/data/augment_rules.yaml).
#
# Copy this file, edit it and pass it with `sgd augment --rules my_rules.yaml`. A rules file
# replaces the default as a whole; every section must be present. Values written by a rule
# are marked on the element (docs/tags.md): sgd:source:<key>=osm|mapped|parsed|default|rule,
# the OSM original kept in sgd:orig:<key>.
#
# Tag conditions (hazard rules, not_walkable, ...) map OSM keys to what the value must be:
#   "x" exactly x · [x, y] one of · "*" present · null absent · {re: PATTERN}
#   {not: [x, y]} none of these (absent counts as none)
# Quote yes/no ("no"), or YAML reads them as booleans (they are converted back to yes/no).
version: 1

highway:
  # OSM highway=* -> SPEC §5 kind of way (footway, service, living_street, residential, steps).
  # null = not walkable: the way gets sgd:walkable=no and is otherwise left alone.
  map:
    footway: footway
    path: footway
    pedestrian: footway
    cycleway: footway          # walkable, but with bicycles: see the hazard rule "cycleway"
    bridleway: footway
    corridor: footway
    platform: footway          # bus/tram platforms
    track: service
    service: service
    living_street: living_street
    residential: residential
    unclassified: residential  # a minor road with cars, like residential
    road: residential          # a road of unknown kind
    steps: steps
    secondary: null            # big roads: the thesis excluded secondary; cross them at crossings
    secondary_link: null
    tertiary: null
    tertiary_link: null
    primary: null
    primary_link: null
    trunk: null
    trunk_link: null
    motorway: null
    motorway_link: null
    busway: null
    bus_guideway: null
    raceway: null
    construction: null
    proposed: null
    planned: null
    abandoned: null
    disused: null
    escape: null
    elevator: null
    rest_area: null
    services: null
  unknown: null                # fallback for a value not listed above: not walkable (and reported)
  not_walkable_when:           # walkable kinds that pedestrians may not use
    - {foot: "no"}
    - {access: "no", foot: null}

roads:
  # Car roads: their sidewalks, carriageway and crossings (docs/cities.md). A road in `carriageway`
  # gets sgd:road:width (metres), sgd:road:lanes and sgd:road:maxspeed (km/h), from width=*, lanes=*,
  # maxspeed=* or the defaults below (mesh places the sidewalks and prices crossings with them).
  carriageway: [motorway, motorway_link, trunk, trunk_link, primary, primary_link, secondary, secondary_link,
                tertiary, tertiary_link, unclassified, residential, living_street, service, road, busway]
  # sidewalk=both|left|right|yes, sidewalk:both|left|right=yes: the road is walked on those sidewalks
  # (sgd:walkable=sidewalk), never on its carriageway, and crossed only at crossings and junctions;
  # sidewalk=separate (on every side that is not "yes"): the mapped footways are walked, the road is not;
  # sidewalk=no|none: that side is not walkable; a road with no sidewalk on any side is walked only as
  # highway.map says (residential on its carriageway, primary not at all).
  # A road with no sidewalk tag at all: the sides assumed to have a sidewalk, by OSM highway value
  # (none|both). "none" = as highway.map says. Secondary and tertiary roads are collector streets:
  # in a town they have sidewalks (OSRM's and GraphHopper's foot profiles walk them untagged;
  # GraphHopper only avoids them, unless sidewalk=no), so sidewalks are assumed on both sides —
  # marked inferred (sgd:inferred=yes on the generated sidewalks), priced with the hazard below,
  # and crossed only at crossings and junctions like mapped ones (docs/cities.md). Primary and
  # trunk roads are not assumed to have any (ring roads, expressways): a city that maps its
  # boulevards untagged can add `primary: both`.
  untagged_sidewalks:
    secondary: both
    secondary_link: both
    tertiary: both
    tertiary_link: both
    "*": none
  untagged_sidewalks_not_when:  # ... except on a road meeting one of these (tag conditions)
    - {tunnel: [yes, building_passage, covered, avalanche_protector]}
    - {motorroad: "yes"}
    - {foot: use_sidepath}
    # a road outside a town (a limit above 50 km/h: a country road has a verge, not a sidewalk)
    - {maxspeed: {re: "^ *([6-9][0-9]|[1-9][0-9][0-9])( *(km/h|kmh))? *$|^ *([4-9][0-9]) *mph|rural|motorway|trunk|^none$"}}
  inferred_sidewalk_hazard: 1.0  # hazard of an assumed sidewalk (like a cycleway): profiles weigh it
  sidewalk_width_m: 2.0        # a sidewalk without sidewalk[:<side>]:width
  lane_width_m: 3.0            # carriageway = lanes × this when width=* is not mapped
  width_m:                     # carriageway width when neither width=* nor lanes=* is mapped
    motorway: 11.0
    trunk: 10.0
    primary: 9.0
    secondary: 7.5
    tertiary: 7.0
    unclassified: 6.0
    residential: 6.0
    living_street: 5.0
    service: 4.0
    "*": 6.0
  lanes:                       # lanes (both directions) when lanes=* is not mapped
    motorway: 4
    trunk: 4
    primary: 2
    service: 1
    "*": 2
  maxspeed_kmh:                # when maxspeed=* is not mapped (or not a number: maxspeed=DE:urban → 50)
    motorway: 130
    trunk: 70
    primary: 50
    secondary: 50
    tertiary: 50
    unclassified: 50
    residential: 30
    living_street: 7
    service: 20
    "*": 50
  surface: paving_stones       # a sidewalk without sidewalk[:<side>]:surface

surface:
  # OSM surface=* -> SPEC §5 (asphalt, paving_stones, compacted, gravel, cobblestone, sand).
  # A value not listed is retried without what follows ';' (a list) or ':' (a subtype,
  # paving_stones:30 -> paving_stones); if still unknown, the default below is used and the
  # original kept in sgd:orig:surface (reported as unknown).
  map:
    asphalt: asphalt
    concrete: asphalt          # smooth and hard, like asphalt
    "concrete:plates": asphalt
    "concrete:lanes": asphalt
    paved: asphalt
    chipseal: asphalt
    metal: asphalt
    rubber: asphalt
    tartan: asphalt
    acrylic: asphalt
    paving_stones: paving_stones
    bricks: paving_stones
    brick: paving_stones
    wood: paving_stones
    metal_grid: paving_stones
    cobblestone: cobblestone
    sett: cobblestone          # SPEC §5's own example
    unhewn_cobblestone: cobblestone
    "cobblestone:flattened": cobblestone
    stone: cobblestone
    grass_paver: cobblestone   # uneven
    compacted: compacted
    fine_gravel: compacted
    unpaved: compacted
    gravel: gravel
    pebblestone: gravel
    rock: gravel
    shells: gravel
    sand: sand                 # soft ground of any kind
    ground: sand
    dirt: sand
    earth: sand
    mud: sand
    grass: sand
    woodchips: sand
    snow: sand
    ice: sand
  # Missing (or unknown) surface: by the way's OSM highway value first, then by its mapped one.
  default:
    path: compacted
    track: compacted
    footway: paving_stones     # the usual German sidewalk
    steps: paving_stones
    service: asphalt
    living_street: asphalt
    residential: asphalt
    "*": paving_stones

width:
  # Metres. Real notations are parsed (1.5, 1.0 m, 2,5, 150 cm, 3'); a parsed value outside
  # `plausible_m` is not believed and the default is used (reported).
  plausible_m: [0.3, 50.0]
  default:                     # by OSM highway value first, then by mapped value
    path: 1.5
    cycleway: 2.0
    footway: 2.0
    corridor: 2.0
    bridleway: 2.0
    pedestrian: 4.0
    platform: 2.0
    steps: 1.5
    track: 2.5
    service: 3.0
    living_street: 4.0
    residential: 5.0
    unclassified: 6.0
    "*": 2.0

slope:
  # Degrees, positive = uphill in the way's node order, from OSM incline=* (5%, -3°, 10 deg).
  # incline=up/down says only the direction: the magnitude below is assumed (sgd:source:slope=default).
  # A typical stair (17 cm rise, 29 cm tread) climbs 30°.
  up_down_deg:
    steps: 30.0
    "*": 3.0
  missing_deg: 0.0             # no incline: flat (sgd:source:slope=default)

hazard:
  # hazard = the sum of the values of every rule that holds (0 when none does).
  # `tags`: conditions on the way's tags (OSM values, before mapping; OR over the list).
  # `node`: conditions one of the way's nodes must meet; with `node_on_way` that same node must
  # also lie on another way meeting those conditions (e.g. a crossing of a road with cars).
  rules:
    - name: driveway
      tags: {service: driveway}
      value: 1.0
    - name: parking_aisle
      tags: {service: parking_aisle}
      value: 1.0
    - name: drive_through
      tags: {service: drive-through}
      value: 1.0
    - name: cycleway
      tags: {highway: cycleway}
      value: 1.0
    - name: unlit
      tags: {lit: "no"}
      value: 0.5
    - name: escalator
      tags: {conveying: "*"}
      value: 2.0
    # Street crossings are not hazards along a way: each one is priced once, by its kind, by the
    # profile's `crossing:` costs (docs/cities.md). The former rules marked_crossing (1.0),
    # unsignalised_crossing (2.0) and crossing_with_cars (2.0) added hazard along the whole
    # footway=crossing way or footway touching a crossing node, on top of that price.
    - name: osm_hazard           # OSM's own hazard=* (a word such as dangerous_junction)
      tags: {hazard: "*"}
      value: 1.0

barrier:
  # Node barrier=* -> SPEC §5 (bollard, lift_gate, tree). null = not an obstacle to walk
  # around: the barrier tag is removed (kept in sgd:orig:barrier), e.g. a kerb, which becomes curb.
  map:
    bollard: bollard
    block: bollard
    planter: bollard
    post: bollard
    jersey_barrier: bollard
    bump_gate: lift_gate
    lift_gate: lift_gate
    gate: lift_gate
    swing_gate: lift_gate
    sliding_gate: lift_gate
    wicket_gate: lift_gate
    hampshire_gate: lift_gate
    cycle_barrier: lift_gate
    kissing_gate: lift_gate
    turnstile: lift_gate
    full-height_turnstile: lift_gate
    stile: lift_gate
    chain: lift_gate
    rope: lift_gate
    tree: tree
    kerb: null
    entrance: null             # a gap in a wall or fence
    border_control: null
    toll_booth: null
    height_restrictor: null
  unknown: bollard             # an obstacle of unknown kind: walk around it (reported)
  from_tags:                   # nodes without barrier=* that are obstacles (sgd:source:barrier=rule)
    - tags: {natural: tree}
      value: tree

curb:
  # Node curb (kerb height, metres): kerb:height=* is parsed (0.03, 3 cm); else kerb=* (or
  # barrier=kerb) gives the height below (sgd:source:curb=default).
  kerb_height_m:
    raised: 0.12
    regular: 0.12
    yes: 0.12
    normal: 0.12
    rolled: 0.06
    lowered: 0.03
    flush: 0.0
    "no": 0.0
  unknown: 0.12                # a kerb of unknown kind: assume raised (reported)

addresses:
  # How far a routable node may lie from the address carrier (entrance, building outline,
  # address node); beyond it the address is left out of the list and reported.
  max_distance_m: 30.0
  # entrance=* values that are no way in
  entrance_exclude: [emergency, exit, "no"]
  # When an address must be joined to the nearest routable node, nodes only on ways meeting one
  # of these conditions are not considered (underground station corridors, indoor ways).
  snap_exclude:
    - {tunnel: [yes, culvert]}
    - {indoor: [yes, corridor, room, area, level]}
    - {layer: {re: "^-"}}
    - {level: {re: "^-"}}
  # Ranges 5-21 are expanded: same parity -> every second number (one side of the street,
  # as in German numbering), else every number; ranges spanning more than this are not.
  max_range_span: 200
