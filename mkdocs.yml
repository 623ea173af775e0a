# The documentation site: the guides of docs/ and the API reference built from the docstrings.
# mkdocs build --strict (tests/test_docs_site.py) fails on any warning; mkdocs serve previews it.
site_name: legiq-torch
site_description: Legible tabular Q-learning (policy shaping with legibility scores) on PyTorch and TorchRL
docs_dir: docs
site_dir: site
theme: readthedocs
# The griffe extension below is code, not a page.
exclude_docs: |
  *.py
nav:
  - Home: README.md
  - Guides:
      - Architecture: architecture.md
      - Algorithms: algorithms.md
      - Options: options.md
      - Readings: readings.md
      - Metrics: metrics.md
      - Reproduction: reproduction.md
      - Engines: engines.md
      - TorchRL: torchrl.md
      - Scaling: scaling.md
      - DQN: dqn.md
      - Advise: advise.md
      - Observer study: observe.md
  - API reference:
      - api/index.md
      - core: api/core.md
      - backends: api/backends.md
      - testing: api/testing.md
      - results: api/results.md
      - envs: api/envs.md
      - agents: api/agents.md
      - experiment: api/experiment.md
      - report: api/report.md
      - bench: api/bench.md
      - deep: api/deep.md
      - study: api/study.md
      - advise: api/advise.md
      - observe: api/observe.md
      - cli: api/cli.md
# The guides link to files of the repository outside docs/ (../reports/REPORT.md, ../legiq_torch/...):
# they resolve on GitHub and in a checkout, not in the site, so a link MkDocs cannot find is noted
# (info), not a warning; tests/test_docs.py checks that every relative link leads to a file. Anchors
# within the site are still checked.
validation:
  links:
    not_found: info
    anchors: warn
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            members_order: source
            heading_level: 2
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            # The docstrings' Sphinx roles (:func:`x`) become cross-references (docs/api/sphinx_roles.py).
            extensions:
              - docs/api/sphinx_roles.py
            docstring_options:
              # An argument's type is in the signature; some (a learner, an agent) are left unannotated.
              warn_missing_types: false
