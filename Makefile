# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup demo test test-fast bench gallery model clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)
	$(BIN)/lego-drive towns build

demo: setup
	$(BIN)/lego-drive run --town grid --command "Stop at the bus stop" --traffic light --weather day \
		--seed 0 --agent oracle --transport zenoh --out runs/demo
	$(BIN)/lego-drive command "Could you drop me off at the bus stop, please?"
	$(BIN)/lego-drive run --town grid --command "Could you drop me off at the bus stop, please?" --steps stop_bus_stop \
		--traffic light --weather day --seed 0 --agent lego-drive --transport zenoh --out runs/demo-learned

test: setup
	$(BIN)/python -m pytest

# the unit tests and the quick episodes: what none of the sim, training and slow marks covers
test-fast: setup
	$(BIN)/python -m pytest -m "not sim and not training and not slow"

bench: setup
	$(BIN)/python bench/render.py
	$(BIN)/python bench/zenoh_rtt.py
	$(BIN)/python bench/loop.py
	$(BIN)/python bench/profile_loop.py
	$(BIN)/python bench/snapshot.py
	$(BIN)/python bench/planner.py
	$(BIN)/python bench/dataset.py
	$(BIN)/python bench/goalnet.py
	$(BIN)/python bench/suite.py
	$(BIN)/python bench/pedestrians.py
	$(BIN)/python bench/benchmark.py

gallery: setup
	$(BIN)/lego-drive gallery --out docs/gallery.png

# the shipped model from today's code: dataset, goal module, E2E, offline tables, the dev and test closed loops
# and a model card (runs/model/shipped/MODEL_CARD.md); about 75 min on 2 cores, never during a benchmark;
# `lego-drive model ship` then puts it in the package
model: setup
	$(BIN)/lego-drive model make --recipe shipped --out runs/model/shipped

clean:
	rm -rf runs .pytest_cache
