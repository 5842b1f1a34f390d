# Two commands set up a fresh machine: `make demo` and `make test`.
# The venv is created on first use; torch's CPU build is pinned here only (pyproject accepts torch>=2.4).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
TORCH  ?= torch==2.13.0

.PHONY: install demo test test-all bench pictures bundled-model reproduce lint clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet $(TORCH)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# The main job: simulate a seen sensor, an unseen one, a tilted mount and a front-90 deg crop, segment them with the bundled
# model, print per-point mIoU, write PLY and PNG results to ./demo-out.
demo: install
	$(VENV)/bin/sphnet demo --out demo-out

test: install
	$(PY) -m pytest -q -m "not slow"

test-all: install
	$(PY) -m pytest -q

# torch-harmonics' wheel pins torch 2.14 and would pull a CUDA build: install it without dependencies.
bench: install
	$(PY) -m pip install --quiet --no-deps torch-harmonics==0.9.3
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	for script in benchmarks/[a-z]*.py; do $(PY) -m benchmarks.$$(basename $$script .py) || exit 1; done

# The per-sensor pictures in docs/sensors (range image by label, bird's-eye view).
pictures: install
	$(PY) -m sphnet.data.simulate.pictures docs/sensors

# Reproduces the bundled model from scratch (about two hours on 2 CPU cores: two training processes of one
# thread each): simulated training data of fixed sensors on straight and random mounts and of random sensors
# on random mounts (urban and off-road), validation data of seen, unseen and tilted sensors, training, the
# inference-only export into the package, its evaluation tables and its robustness report
# (docs/models/sphnet_hr128_spread_sim2.md; `python -m benchmarks.robustness` sets it beside the other
# models). The tilted HDL-64E scans show the scenes of the straight HDL-64E validation scans (same seed), so
# that their ratio measures the mount alone.
SPHNET := $(VENV)/bin/sphnet
SIM := $(SPHNET) simulate --quiet --threads 1
BUNDLED := src/sphnet/weights/sphnet_hr128_spread_sim2.pt
# One target per data folder (phony: always simulated afresh), so that `make -j7 bundled-data` writes them
# side by side (benchmarks/device_session.sh does, on the device machine).
BUNDLED_DATA := data/sim-train data/sim-mount data/sim-random data/sim-offroad data/sim-val data/sim-unseen \
	data/sim-tilted
.PHONY: bundled-data $(BUNDLED_DATA)
data/sim-train: install
	$(SIM) --sensor hdl64e,vlp16,os1_64 --scans 100 --seed 0 --out $@
data/sim-mount: install
	$(SIM) --sensor hdl64e,vlp16,os1_64 --randomize mount --scans 50 --seed 200 --out $@
data/sim-random: install
	$(SIM) --randomize sensor,mount --scans 300 --seed 100 --out $@
data/sim-offroad: install
	$(SIM) --randomize sensor,mount --scene offroad --scans 150 --seed 300 --out $@
data/sim-val: install
	$(SIM) --sensor hdl64e,vlp16,os1_64 --scans 8 --seed 1000 --out $@
data/sim-unseen: install
	$(SIM) --sensor pandora40,hdl32e,waymo_top --scans 8 --seed 2000 --out $@
data/sim-tilted: install
	$(SIM) --sensor hdl64e --pitch-deg 12 --scans 8 --seed 1000 --out $@
bundled-data: $(BUNDLED_DATA)
bundled-model: bundled-data
	OMP_NUM_THREADS=1 $(VENV)/bin/torchrun --nproc_per_node=2 -m sphnet.cli train configs/bundled.yaml --quiet
	$(SPHNET) export runs/bundled/best.pt $(BUNDLED)
	$(SPHNET) evaluate --model $(BUNDLED) data/sim-val data/sim-unseen data/sim-tilted \
		--dataset simulated --out docs/models/sphnet_hr128_spread_sim2 --quiet
	$(SPHNET) robustness --model $(BUNDLED) data/sim-val --out docs/robustness/sphnet_hr128_spread_sim2/sim \
		--threads 1 --quiet

# The paper's four studies at the cpu preset (docs/results/README.md; about 70 minutes on 2 CPU cores): two
# processes of one thread each train half of the seven models and run the accuracy studies into one folder (a
# killed run continues where it stopped when called again); then the runtime study runs alone on the idle
# machine and writes the reports of all seven, which are copied to docs/results.
REPRODUCE := runs/reproduce-cpu
REPRODUCE_RUN := OMP_NUM_THREADS=1 $(SPHNET) reproduce --preset cpu --out $(REPRODUCE) --device cpu --threads 1
ACCURACY := cross-sensor,new-domain,rotations
reproduce: install
	mkdir -p runs
	$(REPRODUCE_RUN) $(ACCURACY) --models rangenet,squeezeseg,squeezesegv2 > $(REPRODUCE).a.log 2>&1 & a=$$!; \
	$(REPRODUCE_RUN) $(ACCURACY) --models salsanext,mininet3d,sphnet,sphnet_paper_layers > $(REPRODUCE).b.log 2>&1; b=$$?; \
	wait $$a && test $$b -eq 0
	$(REPRODUCE_RUN) all --quiet
	mkdir -p docs/results
	cp $(REPRODUCE)/*.md $(REPRODUCE)/*.json $(REPRODUCE)/*.png docs/results/
	cp -r $(REPRODUCE)/configs docs/results/

lint: install
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache
