# The documentation site: `make docs` builds it into site/ (offline: the built-in readthedocs theme, no
# plugins); tests/test_docs_build.py builds it with --strict, so a broken internal link fails the suite.
site_name: cosim
site_description: Lumped-parameter co-simulation of electronics-free soft robots, one DAE solved with SUNDIALS IDA
docs_dir: docs
site_dir: site
use_directory_urls: false   # the built pages open from the disk (file://) without a server
theme:
  name: readthedocs
  navigation_depth: 3
strict: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
exclude_docs: |
  gen/
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
nav:
  - Home: index.md
  - Using cosim:
      - Python API and discovery: api.md
      - User guide: guide.md
      - Plots: plots.md
      - The robot: robot.md
      - The cycle-averaged robot: averaged.md
      - FMU export and import: fmu.md
      - Sweeps: sweeps.md
      - Design optimisation: design_optimisation.md
  - Reference:
      - Components: reference/components.md
      - Examples gallery: gallery.md
  - Results:
      - Results and benchmarks: results.md
      - Validation against the paper: validation.md
      - Verification: verification.md
      - Start-up and memory: startup.md
      - Peers side by side: peers.md
  - Background:
      - Facts behind the defaults: facts.md
      - Design: design.md
      - Performance anchors: performance.md
      - FMI notes: fmi.md
      - References: references.md
