# One command each on a fresh machine: the virtual environment is made and the
# project installed into it when missing (or when pyproject.toml changed).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint clean dialect system-deps lock

# After the install: the project's MAVLink dialect into pymavlink (for mavlogdump.py and
# mavgraph.py --dialect tracking), and byte-code once, since with PYTHONDONTWRITEBYTECODE
# set (as on the CI machines) every process would compile the 17k-line dialect again.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,bench,cluster]'
	$(BIN)/python -m tracking_dialect install
	$(BIN)/python -m compileall -q companion sim_bridge tracking_dialect bench
	touch $(STAMP)

# The single-UAV demo, then the swarm demo (three companions over a Mosquitto that
# the demo starts itself on a free loopback port; system-deps installs mosquitto).
demo: $(STAMP) system-deps
	$(BIN)/companion demo --out out/demo
	$(BIN)/companion demo --uavs 3 --out out/demo-swarm

# Two workers, one a core: the suite stays under 10 minutes on the 2-core machines.
test: $(STAMP) system-deps
	$(BIN)/python -m pytest -q -n 2

# Debian packages the tests and the swarm demo use (the MQTT broker and its clients); installed
# when missing and we are root, as on the CI and development machines.
system-deps:
	@{ command -v mosquitto >/dev/null 2>&1 || test -x /usr/sbin/mosquitto; } && \
	  command -v mosquitto_sub >/dev/null 2>&1 || \
	  { [ "$$(id -u)" = 0 ] && DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
	      mosquitto mosquitto-clients; } || \
	  echo "warning: install the Debian packages 'mosquitto' and 'mosquitto-clients'"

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

# The docker images' dependency lock (exact versions and hashes of the runtime
# dependencies in pyproject.toml); rerun after changing them.
lock: $(STAMP)
	$(BIN)/python -m pip install --quiet pip-tools
	$(BIN)/python -m piptools compile --quiet --generate-hashes --no-emit-index-url \
		--no-emit-find-links --strip-extras --allow-unsafe \
		--output-file=docker/requirements.lock pyproject.toml
