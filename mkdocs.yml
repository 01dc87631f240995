site_name: cftraj
site_description: Congestion-aware, collision-free multi-agent trajectory prediction
repo_name: cftraj
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            show_source: false
            docstring_style: google
            show_root_heading: true
            heading_level: 2
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
nav:
  - Home: index.md
  - Getting started:
      - Your own data: your-own-data.md
      - The demo: demo.md
      - Commands: commands.md
      - Command-line reference: cli.md
  - User guide:
      - Training: training.md
      - Collision avoidance: collisions.md
      - The scene viewer: viewer.md
      - What transfers to your data: transfer.md
  - Datasets:
      - Synthetic (SUMO): synthetic.md
      - NGSIM: ngsim.md
      - highD, inD, rounD: highd.md
      - ETH/UCY: ethucy.md
  - The method:
      - Method and metrics: method.md
      - The teacher: teacher.md
  - Models and baselines:
      - Baselines: baselines.md
      - GAIL-GRU and PS-GAIL: gail.md
  - Results:
      - Results: results.md
      - "Collisions on seeds 22-24": results/collisions-seeds-22-24.md
      - "Committed conflicts on seeds 22-24": results/committed-conflicts-seeds-22-24.md
      - Speed: speed.md
      - Reliability: reliability.md
  - Reproducing: reproducing.md
  - On a Ray cluster: cluster.md
  - Architecture: architecture.md
  - API reference: api.md
