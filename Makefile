# Two set-up commands for a fresh machine: `make demo` and `make test`.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
DEMO_OUT := demo-out

.PHONY: demo test system-deps bench lint clean golden mutate

$(STAMP): pyproject.toml Makefile
	@$(MAKE) --no-print-directory system-deps
	@[ -x $(PY) ] || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# Pin torch before anything else so pip never resolves a CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

# Debian libraries the Python wheels need: open3d imports libusb; the status-page test uses chromium.
system-deps:
	@missing=""; \
	ldconfig -p | grep -q 'libusb-1.0.so.0' || missing="$$missing libusb-1.0-0"; \
	command -v chromium >/dev/null || missing="$$missing chromium"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else echo "please install:$$missing (apt-get)"; fi; \
	fi

demo: $(STAMP)
	@bash examples/demo.sh $(VENV) $(DEMO_OUT)

test: $(STAMP)
	$(VENV)/bin/pytest -q

bench: $(STAMP)
	$(PY) benchmarks/bench_plan.py
	$(PY) benchmarks/bench_upload.py
	$(PY) benchmarks/bench_reacq.py
	$(PY) benchmarks/bench_service.py
	$(PY) benchmarks/bench_service_quality.py
	$(PY) benchmarks/bench_assess.py
	$(PY) benchmarks/bench_dryrun.py
	$(PY) benchmarks/bench_capture.py
	$(PY) benchmarks/bench_geometry.py --areas 40
	$(PY) benchmarks/bench_raster.py --reps 3

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# Rewrite the adapters' golden files (a missing one fails the tests); review `git diff tests/adapters/golden`.
golden: $(STAMP)
	OFS_REGEN_GOLDEN=1 $(VENV)/bin/pytest -q tests/adapters -p no:randomly
	@git status --short tests/adapters/golden

# Mutation testing of geo/, survey.py, sorties.py and adapters/mavlink/items.py (mutmut, in mutants/; slow).
mutate: $(STAMP)
	nice -n 10 $(PY) benchmarks/mutate.py

clean:
	rm -rf $(VENV) $(DEMO_OUT) *.egg-info mutants
