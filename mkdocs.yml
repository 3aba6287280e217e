# The documentation site: `pip install '.[docs]' && mkdocs serve` (or `mkdocs build --strict`,
# which tests/test_docs.py runs). Adding a page is one line under `nav` (see "Topics").
site_name: sgd — navigation for the Shared Guide Dog 4.0
site_description: OSM maps, personalised routes for blind users, and the robot that guides them.
docs_dir: docs
strict: true

theme:
  name: material
  language: en
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - md_in_html
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_if_no_docstring: false
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: false

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Commands:
      - sgd fetch: commands/fetch.md
      - sgd validate: commands/validate.md
      - sgd augment: commands/augment.md
      - sgd mesh: commands/mesh.md
      - sgd route: commands/route.md
      - sgd serve: commands/serve.md
      - sgd log: commands/log.md
      - sgd calibrate-odom: commands/calibrate-odom.md
      - sgd fit-covariance: commands/fit-covariance.md
      - sgd drive: commands/drive.md
  - File formats:
      - Tags and the map files: tags.md
      - .nav (navigation graph): formats/nav.md
      - .adr (address list): formats/adr.md
      - Route JSON (sgd.route/1): formats/route-json.md
      - Validate JSON: formats/validate-json.md
      - robot.yaml: formats/robot-yaml.md
      - Scenario YAML: formats/scenario.md
      - The map server protocol: protocol.md
  # Topics: one line per page, `- Title: topic.md` (pages by other work streams go here).
  - Topics:
      - Robot devices: devices.md
      - The simulator: simulator.md
      - Drive validation: drive-validation.md
      - The test suite: testing.md
      - Failing safe: fail-safe.md
      - Fault injection: faults.md
      - "To the door: entrances, named places, areas": door.md
      - Performance on a city (issue 19): performance-city.md
      - "Localisation: the lidar against the map": localisation.md
      - "Cities: sidewalks of roads, crossings, addresses anywhere": cities.md
      - "Hardening: limits, credentials and what a hostile input meets": hardening.md
  - Reference:
      - Requirements (P-, L-, S-): requirements.md
      - Performance: performance.md
      - Dependencies: dependencies.md
      - Layout of the code: layout.md
      - Using sgd as a library: library.md
  - API:
      - sgd.osm: api/osm.md
      - sgd.map: api/map.md
      - sgd.map.validate: api/map-validate.md
      - sgd.routing: api/routing.md
      - sgd.server: api/server.md
      - sgd.robot: api/robot.md
      - sgd.devices: api/devices.md
      - sgd.robotlog: api/robotlog.md
      - sgd.sim: api/sim.md
      - sgd.drive: api/drive.md
      - Basics (errors, geo, fileio, schema): api/basics.md
