# Two commands for a newcomer: `make demo` runs the main job, `make test` runs the tests.
# Both create the virtual environment on first use: the demo installs what it flies (the
# `demo` extra), the tests everything (`dev`).
VENV   := .venv
PYTHON := $(VENV)/bin/python

.PHONY: demo test bench lint kernel clean

$(PYTHON):
	python3 -m venv $(VENV)

# The install builds flightsim's compiled kernel too (setup.py, flightsim/kernel.py).
$(VENV)/.installed-%: pyproject.toml | $(PYTHON)
	$(PYTHON) -m pip install --quiet -e ".[$*]"
	touch $@

# The kernel again, in place, once its source is newer than its last build.
KERNEL := flightsim/kernel.json
$(KERNEL): setup.py $(wildcard flightsim/*.py flightsim/*/*.py flightsim/*/*.pxd)
	$(PYTHON) setup.py --quiet build_ext --inplace

kernel: | $(PYTHON)
	$(MAKE) --no-print-directory $(KERNEL)

# The main job: the whole mission, three processes, flying the shipped learned policy.
demo: $(VENV)/.installed-demo
	$(MAKE) --no-print-directory $(KERNEL)
	$(VENV)/bin/mav-master session --out runs/session

# Two workers, as CI's two cores: each flies on SITL ports of its own (tests/processes.py).
test: $(VENV)/.installed-dev
	$(MAKE) --no-print-directory $(KERNEL)
	$(VENV)/bin/ruff check .
	$(PYTHON) -m pytest -n 2 --dist loadgroup

bench: $(VENV)/.installed-demo
	$(MAKE) --no-print-directory $(KERNEL)
	$(VENV)/bin/flightsim bench --sim-seconds 120

lint: $(VENV)/.installed-dev
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) runs .pytest_cache build flightsim/*/*.c flightsim/*/*.so flightsim/kernel.json
