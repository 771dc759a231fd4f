# skin_fenicsx: every target installs what it needs first (scripts/setup.sh).
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
NP ?= 2
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1
MPIRUN ?= mpirun -n $(NP)
STAMP ?= $(shell date +%Y%m%d-%H%M%S)

.PHONY: setup demo test lint test-slow test-other-debian compare-releases verify bench config-doc

setup:
	@scripts/setup.sh $(VENV)

## The main job: the demo indenter scene on $(NP) ranks, results in results/demo-<time>/
demo: setup
	$(MPIRUN) $(VENV)/bin/skin-fenicsx run configs/demo.yaml --output results/demo-$(STAMP)
	@echo "demo results: results/demo-$(STAMP)/ (open fields.xdmf in ParaView; probes.csv; summary.json; *.png)"

## The test suite but the tests marked slow: the linter, the suite serially, then the
## part not marked serial on $(NP) ranks
test: setup lint
	@scripts/run_tests.sh $(PY) "$(MPIRUN)" fast

## Everything: the linter, then every test (the slow evidence runs too), serially and the
## part not marked serial on $(NP) ranks
.PHONY: test-all
test-all: setup lint
	@scripts/run_tests.sh $(PY) "$(MPIRUN)" all

## pyflakes, pycodestyle and McCabe complexity (settings in .flake8); the config reference
lint: setup
	/usr/bin/python3 -m flake8 skin_fenicsx scripts tests
	$(PY) scripts/config_reference.py --check
	$(PY) scripts/docs_check.py

## The generated docs whose inputs changed since their stamp (scripts/docs_check.py)
.PHONY: docs-check
docs-check: setup
	$(PY) scripts/docs_check.py

## docs/config.md from the config declarations
config-doc: setup
	$(PY) scripts/config_reference.py

## Only the tests marked slow (what test-all adds to test), serially and on $(NP) ranks
test-slow: setup
	@scripts/run_tests.sh $(PY) "$(MPIRUN)" slow

## The same suite against the other Debian release's FEniCSx, in a debootstrap root
test-other-debian:
	@scripts/other_debian.sh run bash -c 'scripts/setup.sh "$$SKIN_VENV" && scripts/run_tests.sh "$$SKIN_VENV/bin/python" "mpirun -n $(NP)"'

## The image of the Dockerfile built (podman, or docker where an engine runs) and tested inside:
## the demo, its output check and quick tests on 1 and $(NP) ranks (docs/container.md)
.PHONY: test-container
test-container:
	@DEBIAN_RELEASE="$(DEBIAN_RELEASE)" SKIN_CONTAINER_NP="$(NP)" scripts/container.sh test

## The demo under the other release, compared with this host's results/demo-ci
compare-releases: setup
	@test -d results/demo-ci || $(MAKE) demo STAMP=ci
	@scripts/other_debian.sh run bash -c 'scripts/setup.sh "$$SKIN_VENV" >/dev/null && rm -rf "results/demo-ci-$$SKIN_OTHER_DEBIAN" && mpirun -n $(NP) "$$SKIN_VENV/bin/skin-fenicsx" run configs/demo.yaml --quiet --output "results/demo-ci-$$SKIN_OTHER_DEBIAN"'
	$(PY) scripts/compare_runs.py results/demo-ci results/demo-ci-$$(scripts/other_debian.sh suite)

verify: setup
	$(PY) scripts/verify.py

bench: setup
	$(PY) scripts/bench.py
