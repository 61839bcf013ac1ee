# dsgen: `make demo` renders a small AO data set, `make test` runs the tests. Both set up first.
PY      := .venv/bin/python
PIP     := .venv/bin/pip
STAMP   := .venv/.installed
DEMO    := data/demo-ao
DEMO_RUN := data/runs/demo-ao

.PHONY: setup demo test test-quick bench lint clean llvm reproduce docs table1

EFFECT  ?= ao
PROFILE ?= cpu

# Create .venv, install CPU torch first (a plain `torch` would pull a CUDA build), then dsgen.
setup: llvm $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e ".[test]"
	touch $(STAMP)

# Mitsuba's llvm_ad_rgb needs a shared libLLVM >= 16; install it on Debian when running as root.
llvm:
	@bash scripts/ensure-llvm.sh

# The whole main job, small: render AO from the built-in scenes, augment, train a Deep Shader,
# evaluate it on the test scenes, write the preview and evaluation sheets.
demo: setup
	.venv/bin/dsgen render --effect ao --views 8 --test-views 4 --res 128 --spp 32 --test-spp 128 \
		--shard-size 4 --attributes all --out $(DEMO)
	.venv/bin/dsgen augment $(DEMO)
	.venv/bin/dsgen preview $(DEMO) --samples 6
	.venv/bin/dsgen train $(DEMO) --out $(DEMO_RUN) --steps 300 --batch-size 8 --val-every 100 --resume
	.venv/bin/dsgen evaluate $(DEMO_RUN) $(DEMO) --split test --baseline all --same-time
	.venv/bin/dsgen report $(DEMO_RUN)
	@echo "data set: $(DEMO)  previews: $(DEMO)/preview/*.png  run: $(DEMO_RUN)  evaluation: $(DEMO_RUN)/eval-test.png"

# One Table 1 row end to end: render, train, evaluate against same-time classic shaders, report.
# PROFILE=cpu fits about two hours on 2 cores; PROFILE=paper is the paper's size (GPU, cluster).
reproduce: setup
	bash scripts/reproduce.sh $(EFFECT) $(PROFILE)

# The manual (docs/, README as its index, bench/results as pages) as a website in build/site;
# mkdocs' warnings (a broken link, a missing page) are errors.
DOCS := .venv/.docs-installed
docs: setup $(DOCS)
	.venv/bin/mkdocs build --strict

$(DOCS): pyproject.toml
	$(PIP) install -q -e ".[docs]"
	touch $(DOCS)

# Table 1 from the runs `make reproduce` left at PROFILE: bench/results/table1-PROFILE.md, .json
# and plots (learning curves, quality against time).
table1: setup
	cd bench && ../$(PY) bench_table1.py --profile $(PROFILE)

# Run the test suite (tiny renders; `-m slow` for the longer ones): the CI gate.
test: setup
	$(PY) -m pytest -q

# The quick tier: every package's tests but the heavy ones (rendering, training, subprocesses).
test-quick: setup
	$(PY) -m pytest -q -m "not slow and not heavy"

# Benchmarks: ours vs. Mitsuba's built-ins and raw ray casting, side by side in one run.
bench: setup
	cd bench && ../$(PY) bench_ao.py && ../$(PY) bench_effects.py && ../$(PY) bench_train.py \
		&& ../$(PY) bench_scale.py \
		&& ../$(PY) bench_baselines.py && ../$(PY) bench_assets.py && ../$(PY) bench_rays.py \
		&& ../$(PY) bench_blender.py && ../$(PY) bench_versions.py && ../$(PY) bench_sampler.py \
		&& ../$(PY) bench_threads.py && ../$(PY) bench_rs_normals.py && ../$(PY) bench_heap.py

# ruff check and format check; mypy on src/dsgen and bench (settings: [tool.mypy] in pyproject.toml).
lint: setup
	.venv/bin/ruff check src tests bench scripts
	.venv/bin/ruff format --check src tests bench scripts
	.venv/bin/mypy

# Remove the virtual environment, demo data and caches.
clean:
	rm -rf .venv data .pytest_cache .mypy_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
