# Two commands for a newcomer: `make demo` runs the main job, `make test` runs the tests.
# Both create the virtual environment on first use.
VENV   := .venv
PYTHON := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench lint kernel clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PYTHON) -m pip install --quiet --upgrade pip
	$(PYTHON) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

# flightsim's compiled kernel, rebuilt in place where its source changed since the last build
# (the install builds it first; flightsim/kernel.py).
kernel: $(STAMP)
	$(PYTHON) setup.py --quiet build_ext --inplace

# The main job: the whole mission, three processes, flying the shipped learned policy.
demo: kernel
	$(VENV)/bin/mav-master session --out runs/session

# Two workers, as CI's two cores: each flies on SITL ports of its own (tests/processes.py).
test: kernel
	$(VENV)/bin/ruff check .
	$(PYTHON) -m pytest -n 2 --dist loadgroup

bench: kernel
	$(VENV)/bin/flightsim bench --sim-seconds 120

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) runs .pytest_cache build flightsim/*.c flightsim/*.so flightsim/kernel.json
