#!/usr/bin/env bash
# Run the test suite serially, then the part not marked serial on several ranks.
# Usage: scripts/run_tests.sh PYTHON "MPIRUN"
set -euo pipefail
py="${1:-.venv/bin/python}"
mpirun_cmd="${2:-mpirun -n 2}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
cd "$(dirname "${BASH_SOURCE[0]}")/.."
echo "== serial tests ($("$py" -c 'import dolfinx; print("dolfinx", dolfinx.__version__)'))"
"$py" -m pytest -q -p no:cacheprovider tests
echo "== parallel tests: $mpirun_cmd"
# Only rank 0 reports; every rank must pass for mpirun to exit 0.
$mpirun_cmd "$py" -m pytest -q -p no:cacheprovider -m "not serial" tests
