#!/bin/bash
# A taichinav job on a SLURM allocation through Ray: the first node is Ray's head, the others
# join it, then the driver runs on the head with --ray <head>:<port>.
#
#   sbatch --nodes=4 tools/slurm_ray.sbatch reach experiments/reach_target.toml --dims 2,3
#
# Everything after the script's name is taichinav's command line. Every node needs the same
# environment (taichinav installed with its ray extra, the same Python) and, unless you pass
# --ship-wake, the wake files on a shared filesystem (data/wakes/ under the submit directory,
# or TAICHINAV_DATA pointing at one). For GPU nodes add `#SBATCH --gpus-per-node=1` and
# `--arch cuda`: each worker then asks Ray for one GPU.
#SBATCH --job-name=taichinav
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=04:00:00
set -euo pipefail

VENV=${VENV:-$SLURM_SUBMIT_DIR/.venv}
PORT=${RAY_PORT:-6379}
CPUS=${SLURM_CPUS_ON_NODE:-$(nproc)}
mapfile -t nodes < <(scontrol show hostnames "$SLURM_JOB_NODELIST")
head=${nodes[0]}
head_ip=$(srun --nodes=1 --ntasks=1 -w "$head" hostname --ip-address | awk '{print $1}')

srun --nodes=1 --ntasks=1 -w "$head" \
    "$VENV/bin/ray" start --head --node-ip-address="$head_ip" --port="$PORT" \
    --num-cpus="$CPUS" --include-dashboard=false --disable-usage-stats --block &
sleep 15
if (( ${#nodes[@]} > 1 )); then
    srun --nodes=$(( ${#nodes[@]} - 1 )) --ntasks=$(( ${#nodes[@]} - 1 )) --exclude="$head" \
        "$VENV/bin/ray" start --address="$head_ip:$PORT" --num-cpus="$CPUS" \
        --disable-usage-stats --block &
    sleep 15
fi

cd "$SLURM_SUBMIT_DIR"
"$VENV/bin/taichinav" "$@" --ray "$head_ip:$PORT"
