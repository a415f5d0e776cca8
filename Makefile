# Single source of dev commands. Every target creates .venv on first use.
# The venv installs the versions the suite was tested with (constraints.txt);
# `make lock` resolves the newest allowed versions again and rewrites that file.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS := dev,rl,hardware,video,ray,zoo
PIP_QUIET := --quiet --disable-pip-version-check

.PHONY: bench train test test-extras test-all test-wheel lint format thresholds lock proto clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install $(PIP_QUIET) -c constraints.txt --upgrade pip
	$(BIN)/pip install $(PIP_QUIET) -c constraints.txt -e '.[$(EXTRAS)]'
	touch $(STAMP)

bench: $(STAMP)
	MPLBACKEND=Agg $(BIN)/hri-env benchmark --out results/benchmark

# The shipped learned policy: PPO under the ssm_dynamic shield (about 8 min on 2 cores),
# its checkpoint at SHIPPED_STEP copied to policies/ppo_shielded.zip: the one that met
# issue 11's bar on held-out seeds (card: policies/ppo_shielded.md).
TRAIN_OUT := results/train/ppo_shielded
SHIPPED_STEP := 100000
train: $(STAMP)
	rm -rf $(TRAIN_OUT)
	MPLBACKEND=Agg $(BIN)/hri-env train configs/ppo_shielded.toml --out $(TRAIN_OUT)
	cp $(TRAIN_OUT)/checkpoints/step_$(SHIPPED_STEP).zip policies/ppo_shielded.zip

test: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q
	$(BIN)/ruff check .

# Integration runs of the optional stacks: local Ray clusters, rl-zoo3, SB3 training,
# real-time FRI and deploy sessions (one dry run stays in make test).
test-extras: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m extras

# Every test: the default run, the extras and the expensive ones.
test-all: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m ''

# Build the wheel, install it into a new venv outside the repo, run the CLI there (~1 min).
test-wheel: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m expensive tests/test_wheel.py

# ruff, then mypy on hri_env/ ([tool.mypy] in pyproject.toml).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

thresholds: $(STAMP)
	$(BIN)/hri-env thresholds

# Resolve every dependency afresh in a scratch venv and record the versions.
lock:
	rm -rf build/lock-venv
	$(PYTHON) -m venv build/lock-venv
	build/lock-venv/bin/pip install $(PIP_QUIET) --upgrade pip
	build/lock-venv/bin/pip install $(PIP_QUIET) '.[$(EXTRAS)]'
	{ echo "# Versions the test suite passed with. Regenerate with 'make lock'."; \
	  build/lock-venv/bin/pip freeze --all --exclude-editable | grep -v '^hri[-_]env'; } > constraints.txt
	rm -rf build/lock-venv

# Regenerate the FRI messages module from its .proto. grpcio-tools is only the
# generator (its protoc 35.1 writes gencode for protobuf 7.35, which the pinned
# runtime 7.x accepts); mypy-protobuf's protoc-gen-mypy writes the type stub
# messages_pb2.pyi beside it. Both live in a scratch venv, never in .venv.
PROTO := hri_env/hardware/fri/messages.proto
PROTOC_VENV := build/protoc-venv
proto:
	test -x $(PROTOC_VENV)/bin/python || $(PYTHON) -m venv $(PROTOC_VENV)
	$(PROTOC_VENV)/bin/pip install $(PIP_QUIET) 'grpcio-tools==1.86.0' 'mypy-protobuf==5.1.0'
	PATH=$(PROTOC_VENV)/bin:$$PATH $(PROTOC_VENV)/bin/python -m grpc_tools.protoc -I . \
	  --python_out=. --mypy_out=. $(PROTO)

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache .mypy_cache
