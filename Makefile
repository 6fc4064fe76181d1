# plannetx_ros: `make test` and `make demo` set up everything they need in .venv.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: venv test demo bench clean

$(STAMP): requirements.txt requirements-test.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt -r requirements-test.txt
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	ROS_LOG_DIR=$$(mktemp -d) $(PY) -m pytest -q test

demo: $(STAMP)
	$(VENV)/bin/plannetx-ros demo-nodes --out demo_out --overwrite

bench: $(STAMP)
	$(VENV)/bin/plannetx-ros bench mpc --instances 200
	$(VENV)/bin/plannetx-ros bench mpc --instances 200 --overspeed

clean:
	rm -rf $(VENV) .pytest_cache
