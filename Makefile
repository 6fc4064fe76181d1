# plannetx_ros: `make test` and `make demo` set up everything they need in .venv.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: venv test test-fast lint check-native demo bench clean

# torch's CPU build: the PyTorch CPU index serves the pinned version as a +cpu wheel, which pip prefers
# over PyPI's CUDA-dependent wheel of the same version. `make TORCH_INDEX=` uses the default indexes only.
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
TORCH_PIN := $(shell grep -E '^torch==' requirements.txt | cut -d' ' -f1)

$(STAMP): requirements.txt requirements-ros.txt requirements-test.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX)) "$(TORCH_PIN)"
	$(PY) -m pip install -q --disable-pip-version-check -r requirements-ros.txt -r requirements.txt -r requirements-test.txt
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

# the whole suite, slow tests included (CI)
test: $(STAMP)
	ROS_LOG_DIR=$$(mktemp -d) $(PY) -m pytest -q test

# the inner loop: without the tests marked slow (> 20 s: IPOPT references, multi-process runs)
test-fast: $(STAMP)
	ROS_LOG_DIR=$$(mktemp -d) $(PY) -m pytest -q -m "not slow" test

# ruff over the project (ruff.toml), mypy over core/ and msg_adapters/ (mypy.ini)
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

# the solver and roll-out tests against ASan/UBSan builds of both C libraries (built into a temporary
# cache; the sanitizer runtime preloaded into Python, whose own allocations leak by design)
SAN_TESTS := test/test_native.py test/test_mpc.py test/test_models_learning.py::test_native_kernel_equals_numpy \
	test/test_models_learning.py::test_projected_rollout_renderings_agree \
	test/test_models_learning.py::test_projected_rollouts_stay_at_rest_when_the_network_pushes_backwards
check-native: $(STAMP)
	PLANNETX_NATIVE_VARIANT=sanitize PLANNETX_CACHE_DIR=$$(mktemp -d) ROS_LOG_DIR=$$(mktemp -d) \
	ASAN_OPTIONS=detect_leaks=0 UBSAN_OPTIONS=print_stacktrace=1 LD_PRELOAD=$$($${CC:-gcc} -print-file-name=libasan.so) \
	$(PY) -m pytest -q -p no:cacheprovider -m "not slow" $(SAN_TESTS)

demo: $(STAMP)
	$(VENV)/bin/plannetx-ros demo --out demo_out --overwrite

bench: $(STAMP)
	$(VENV)/bin/plannetx-ros bench mpc --instances 200
	$(VENV)/bin/plannetx-ros bench mpc --instances 200 --overspeed

clean:
	rm -rf $(VENV) .pytest_cache
