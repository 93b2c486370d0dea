# `make docs` builds this site into site/ (offline: no web fonts, no CDN); tests/test_docs.py builds it
# with --strict and runs the code blocks of every page.
site_name: etasl
site_description: eTaSL in Python - expression-graph task specifications and a velocity-resolved QP task controller
docs_dir: docs
strict: true
use_directory_urls: false   # pages are .html files: the site reads from file:// too

theme:
  name: material
  font: false            # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - content.code.copy

validation:           # with strict: a broken link or anchor fails the build
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

exclude_docs: |
  hooks/
  gallery/*.py

hooks:
  - docs/hooks/api_tree.py

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          # docs/hooks/api_tree.py replaces this with a tree that has etasl.fsm, etasl.estimators,
          # etasl.service and etasl.clients where pyproject.toml's package-dir puts them
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            show_signature_annotations: false

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Concepts:
      - Expressions: expressions.md
      - Constraints, priorities and the QP: constraints.md
      - Groups and monitors: groups-and-monitors.md
      - Statecharts: statecharts.md
      - Estimators and calibration: estimators.md
      - Programming by demonstration: pbd.md
      - The service and its key space: service.md
      - Security: security.md
  - Coming from eTaSL / crospi: coming-from-etasl.md
  - Gallery: gallery.md
  - Development: development.md
  - API reference:
      - reference/index.md
      - etasl.context: reference/context.md
      - etasl.expr: reference/expr.md
      - etasl.controller, etasl.sim: reference/controller.md
      - etasl.robot, etasl.collision: reference/robot.md
      - etasl.geometric, etasl.spline: reference/geometric.md
      - etasl.document, etasl.schema, etasl.table, etasl.errors: reference/document.md
      - etasl.solver.qp: reference/solver.md
      - etasl.lua: reference/lua.md
      - etasl.fsm: reference/fsm.md
      - etasl.estimators: reference/estimators.md
      - etasl.pbd: reference/pbd.md
      - etasl.service, etasl.clients: reference/service.md

extra:
  generator: false
