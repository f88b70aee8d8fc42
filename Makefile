# make demo  — set up .venv and reproduce the seed chapter into ./reproduction
# make test  — set up .venv and run the test suite (what CI runs)
# make bench — the speed benchmarks (figures go into docs/performance.md)
# make docs  — the documentation site, built strict into ./site
PYTHON ?= python3
# a process imports numpy, scipy, xarray and matplotlib from cached bytecode only if it was
# written once: a machine that forbids writing it compiles them again in every process (~6 s)
unexport PYTHONDONTWRITEBYTECODE
VENV   ?= .venv
PY      = $(VENV)/bin/python

.PHONY: demo test test-all bench docs clean

# the reproduction needs the package and CasADi (its NMPC part) only; the tests need every extra.
# uv installs them in ~15 s where pip takes ~100 s (given pip's indexes: tools/uv_args.py);
# pip if uv cannot be had. Modules are byte-compiled when first imported, not at install.
DEMO_EXTRAS = .[nmpc]
TEST_EXTRAS = .[test,bench,nmpc,envs,video,ros]
install = $(PY) -m pip install -q uv && $(VENV)/bin/uv pip install -q --python $(PY) \
	$$($(PY) tools/uv_args.py) -e '$(1)' || $(PY) -m pip install -q --no-compile -e '$(1)'

$(VENV)/.installed-demo: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(call install,$(DEMO_EXTRAS))
	touch $@

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(call install,$(TEST_EXTRAS))
	touch $@ $(VENV)/.installed-demo

demo: $(VENV)/.installed-demo
	$(VENV)/bin/auvtrack reproduce --out reproduction

test: $(VENV)/.installed
	$(PY) -m pytest -q -n 2 --dist loadfile  # both cores, a test file per worker

test-all: $(VENV)/.installed
	$(PY) -m pytest -q -n 2 --dist loadfile -m ''

bench: $(VENV)/.installed
	$(PY) bench/bench_core.py
	$(PY) bench/bench_reproduce.py
	$(PY) bench/bench_campaign.py
	$(PY) bench/bench_envs.py
	$(PY) bench/bench_kernel.py
	$(PY) bench/bench_peers.py
	$(PY) bench/bench_identify.py
	$(PY) bench/bench_refusals.py
	$(PY) bench/bench_ros2.py

docs: $(VENV)/.installed
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) reproduction build site src/*.egg-info
