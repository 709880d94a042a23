# Quickstart: `make run` (set up, build every FMU, run the main job) and `make test`.
# Needs only Python 3.11, gcc and cmake; everything else goes into .venv/ from PyPI.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test test-slow bench fuzz fmus clean

# The editable install also compiles the master's native kernel (setup.py) into
# stewartsim/master/libstewartsim_kernel.so; a change of kernel.c reinstalls.
$(STAMP): requirements.txt pyproject.toml setup.py stewartsim/master/kernel.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

fmus: $(STAMP)
	$(BIN)/python -m stewartsim.build.fmubuild --quiet

run: fmus
	$(BIN)/stewartsim reproduce

test: fmus
	$(BIN)/python -m pytest -q

test-slow: fmus
	$(BIN)/python -m pytest -q -m slow

bench: fmus
	$(BIN)/python benchmarks/bench_kinematics.py
	$(BIN)/stewartsim bench systems/tank_simulator
	$(BIN)/python benchmarks/bench_sweep.py --only batch
	$(BIN)/python benchmarks/bench_diagnose.py

# 10^6 random legal and illegal FMI calls per binary (FMI 2 and 3), then every FMU built with
# AddressSanitizer/UBSan into build/sanitize/fmus (not fmus/) and 10^5 calls per binary through
# an instrumented harness: any sanitizer report fails (`make test` runs 10^4 per binary).
# -O0: gcc 12 takes minutes per file with UBSan at -O1 and above, seconds at -O0
SANITIZE = -O0 -fsanitize=address,undefined -fno-omit-frame-pointer -g

fuzz: fmus
	STEWARTSIM_FUZZ_CALLS=1000000 $(BIN)/python -m pytest -q -p no:cacheprovider tests/tools/test_fuzz.py
	$(BIN)/python -m stewartsim.build.fmubuild --quiet --build-dir build/sanitize \
	    --out-dir build/sanitize/fmus --cflags "$(SANITIZE)"
	STEWARTSIM_FUZZ_CALLS=100000 STEWARTSIM_FUZZ_FMUS=build/sanitize/fmus \
	    STEWARTSIM_FUZZ_CFLAGS="$(SANITIZE)" \
	    $(BIN)/python -m pytest -q -p no:cacheprovider tests/tools/test_fuzz.py

clean:
	rm -rf build fmus
