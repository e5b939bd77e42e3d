#!/usr/bin/env bash
# The GPU path measured in one call, for the first machine with an NVIDIA GPU that the project is lent:
#   scripts/gpu-run.sh [OUT]            (default OUT: results/gpu)
# installs the package with its `cuda` extra into its own venv (.venv-gpu; no torch, whose CUDA build is
# gigabytes and which the GPU path does not use), then runs `ehss-gym throughput --device cuda` and the CUDA tests
# (tests/test_cuda.py, which elsewhere run on numba's CPU simulator) on the real device, and writes the figures to
# OUT: device.txt, throughput-cuda.md and .json, test-cuda.txt and a README.md that gathers them. About 2-4
# minutes on a fresh machine, most of it pip; each step has its own time limit so the whole stays under 5.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results/gpu}
if ! command -v nvidia-smi >/dev/null 2>&1 || ! nvidia-smi -L >/dev/null 2>&1; then
    echo "scripts/gpu-run.sh: no NVIDIA GPU here (nvidia-smi -L fails); it measures the GPU path and needs one" >&2
    exit 1
fi
# numba-cuda brings the CUDA runtime libraries as the wheels of the driver's major version (cu12 or cu13)
cuda_major=$(nvidia-smi | sed -n 's/.*CUDA Version: *\([0-9]*\).*/\1/p' | head -n 1)
case "$cuda_major" in
    12|13) ;;
    *) echo "scripts/gpu-run.sh: the driver reports CUDA ${cuda_major:-?}; numba-cuda has wheels for 12 and 13" >&2
       exit 1 ;;
esac
venv=${VENV:-.venv-gpu}
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
timeout 240 "$venv/bin/pip" install -q -e ".[cuda]" "numba-cuda[cu${cuda_major}]" pytest
mkdir -p "$out"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$out/device.txt"
# NUMBA_ENABLE_CUDASIM=0: the real device, even where the test setup would pick the simulator
export NUMBA_ENABLE_CUDASIM=0
timeout 150 "$venv/bin/ehss-gym" throughput --device cuda --seconds 3 --quiet \
    --json "$out/throughput-cuda.json" --markdown "$out/throughput-cuda.md" > /dev/null
status=0
timeout 120 "$venv/bin/python" -m pytest -q -p no:cacheprovider tests/test_cuda.py > "$out/test-cuda.txt" 2>&1 \
    || status=$?
{
    echo "# The GPU path on $(head -n 2 "$out/device.txt" | tail -n 1 | cut -d, -f1)"
    echo
    echo "Written by \`scripts/gpu-run.sh $out\` at commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)" \
         "on $(date -u +%Y-%m-%d)."
    echo
    echo '```'; cat "$out/device.txt"; echo '```'
    echo
    sed -n '5,$p' "$out/throughput-cuda.md"
    echo
    echo "CUDA tests on the device (tests/test_cuda.py): $(tail -n 1 "$out/test-cuda.txt")"
} > "$out/README.md"
cat "$out/README.md"
exit "$status"
