# Two commands for a new user: `make demo` and `make test`. Each sets up .venv when missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup browser test lint format docs demo up lock clean

setup: $(STAMP)

# The viewer's browser test drives a real Chromium.
browser:
	@command -v chromedriver >/dev/null || { apt-get update -q && apt-get install -y -q chromium chromium-driver; }

$(STAMP): pyproject.toml constraints.txt
	@dpkg -s libusb-1.0-0 >/dev/null 2>&1 || { apt-get update -q && apt-get install -y -q libusb-1.0-0; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade "pip>=24"
	$(BIN)/pip install -q -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

# Two pytest workers; a test module stays on one worker (loadfile), so its tests share the
# cluster its module fixture starts. Each process computes on one thread: with two workers'
# clusters on two cores, more threads per process only spin against each other (the suite
# takes about a fifth more CPU with torch's and Open3D's default threads).
test: setup browser
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder --durations=15

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# The generated tables of the documents, made anew from the code and docs/results/*.json.
docs: setup
	$(BIN)/python -m shapegrasp.app.contract README.md docs/design.md docs/results.md docs/ros2.md

demo: setup
	$(BIN)/shapegrasp demo

up: setup
	$(BIN)/shapegrasp up

# Re-pin every dependency to what is installed now.
lock: setup
	{ echo "# Exact versions of every dependency, tested together (pip install -c constraints.txt)."; \
	  echo "# Refresh: make lock"; \
	  $(BIN)/pip freeze --exclude-editable | grep -v '^shapegrasp'; } > constraints.txt

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
