site_name: trajax
site_description: Optimal trajectories for serial robot arms, batched and compiled with JAX
docs_dir: docs
strict: true
# the hooks are the build's, not pages
exclude_docs: |
  hooks/

# <!-- benchmark: NAME --> markers become the records in docs/benchmarks/ (a missing record fails the build)
hooks:
  - docs/hooks/benchmarks.py

# Broken links and anchors between pages fail the strict build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 3

nav:
  - Home: index.md
  - Using trajax:
      - Config guide: guide.md
      - Robots: robots.md
      - Work cycles: cycles.md
      - Drive energy: drives.md
      # Pages added with their features:
      - Exports: exports.md
      - 3-D viewer: viewer.md
      - Waypoint routes: waypoints.md
      - Optimal timing: timing.md
      - Robustness: robustness.md
  - Background:
      - The method: method.md
      - Performance: performance.md
      - How it is checked: checks.md
  - API reference: api.md
