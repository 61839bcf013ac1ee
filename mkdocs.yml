site_name: dsgen
site_description: Data sets and Deep Shaders for screen-space shading, with Mitsuba 3
repo_url: https://github.com/dsgen-project/dsgen
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  hooks/
not_in_nav: |
  /bench/*.md
nav:
  - Overview: index.md
  - Rendering data sets: rendering.md
  - Effects: effects.md
  - Training and evaluating: training.md
  - "Data sets: tools, safety, format": datasets.md
  - Real Shading from captures: capture.md
  - "Development: tests, benchmarks, layout": development.md
  - Benchmark results: bench/index.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
hooks:
  - docs/hooks/bench_results.py
