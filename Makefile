# One command each on a fresh machine: the virtual environment is made and the
# project installed into it when missing (or when pyproject.toml changed).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint clean dialect

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/companion demo --out out/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check companion sim_bridge tests bench
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python -m bench

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache

# Regenerate the MAVLink dialect module from its XML (committed; rarely needed).
dialect: $(STAMP)
	$(BIN)/python -m pymavlink.tools.mavgen --lang=Python3 --wire-protocol=2.0 \
		--output=tracking_dialect/tracking.py tracking_dialect/message_definitions/tracking.xml
