# Two commands do all set-up on a fresh Debian 12 machine, and are quick when everything is there:
#   make run    set up, build, then run the default scenario
#   make test   set up, build, then the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
BUILD := build
# gcc-mingw-w64-x86-64 cross-builds the FMUs' win64 binaries, wine64 runs them in the tests
SYSTEM_PACKAGES := cmake gcc make pkg-config libsundials-dev python3-dev python3-venv gcc-mingw-w64-x86-64 wine64
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: run test setup system venv build clean

run: setup
	$(BIN)/excavator run scenarios/dig_cycle.toml

# the tests in one process per core (pytest-xdist), each process taking over another's queued tests when
# it runs out: the test modules' own fixtures stay together
test: setup
	$(BIN)/python -m pytest -q -n auto --dist worksteal

setup: system venv build

# System packages through apt-get, only those that are missing.
system:
	@missing=""; for p in $(SYSTEM_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing; \
	fi

# The virtual environment and the package, reinstalled when pyproject.toml changes.
venv: $(VENV)/.installed

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip setuptools wheel

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $@

# The C build (kinematics library, FMUs); CMake itself knows what is up to date.
build: venv
	@[ -f $(BUILD)/CMakeCache.txt ] || cmake -S fmus -B $(BUILD) -DPython3_EXECUTABLE=$(abspath $(BIN)/python) > /dev/null
	@cmake --build $(BUILD) -j 2 -- --no-print-directory

clean:
	rm -rf $(BUILD) $(VENV) results/*/
