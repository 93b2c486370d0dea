# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test install bench docs gallery clean

# Debian's chromium for tests/test_rerun_web.py (Playwright drives it; it downloads no browser of its own):
# installed with apt-get where there is none; without apt-get that test is skipped, saying why.
$(STAMP): pyproject.toml
	@command -v chromium >/dev/null || ! command -v apt-get >/dev/null || \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) || \
	  { echo "make: could not install chromium with apt-get (needed by tests/test_rerun_web.py)" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/etasl simulate examples/bimanual/bimanual.py --duration 12 --dt 0.01 --out out/bimanual_trace.csv
	$(BIN)/python examples/bimanual/plots.py out/bimanual_trace.csv out

# One worker per core (at most 4); an idle worker takes tests from a busy one (the long service files).
test: $(STAMP)
	$(BIN)/pytest -n auto --maxprocesses 4 --dist worksteal

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

# The documentation site, offline, into site/ (the gallery's pictures are committed in docs/gallery/).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

# Runs the examples again and refreshes the pictures in docs/gallery/ (about a minute).
gallery: $(STAMP)
	$(BIN)/python docs/gallery/generate.py

clean:
	rm -rf $(VENV) out site
