#!/usr/bin/env bash
# Run the test suite serially, then the part not marked serial on several ranks.
# Usage: scripts/run_tests.sh PYTHON "MPIRUN" [fast|all|slow]
#   fast (default): all but the tests marked slow (make test)
#   all:            every test, the slow ones too (make test-all)
#   slow:           only the tests marked slow (make test-slow)
set -euo pipefail
py="${1:-.venv/bin/python}"
mpirun_cmd="${2:-mpirun -n 2}"
part="${3:-fast}"
case "$part" in
    fast) serial=(); parallel=(-m "not serial") ;;
    all) serial=(--runslow); parallel=(--runslow -m "not serial") ;;
    slow) serial=(--runslow -m slow); parallel=(--runslow -m "slow and not serial") ;;
    *) echo "run_tests.sh: the part must be fast, all or slow, not '$part'" >&2; exit 2 ;;
esac
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
cd "$(dirname "${BASH_SOURCE[0]}")/.."
echo "== serial tests, $part ($("$py" -c 'import dolfinx; print("dolfinx", dolfinx.__version__)'))"
# exit status 5: no test selected (a part may have none that is not serial)
"$py" -m pytest -q -p no:cacheprovider "${serial[@]}" tests || [ $? -eq 5 ]
echo "== parallel tests, $part: $mpirun_cmd"
# Only rank 0 reports; every rank must pass for mpirun to exit 0.
$mpirun_cmd "$py" -m pytest -q -p no:cacheprovider "${parallel[@]}" tests || [ $? -eq 5 ]
