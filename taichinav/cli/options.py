"""Options and overrides that several commands share: --arch's help, the Ray flags,
--batch-size."""

from __future__ import annotations

ARCH_HELP = ("where Taichi runs: auto takes CUDA, then a Vulkan GPU, then the CPU, whichever "
             "starts first, never a software Vulkan driver such as lavapipe (default auto)")


def ray_flags(q) -> None:
    g = q.add_argument_group("a Ray cluster (pip install 'taichinav[ray]'; docs/cluster.md)")
    g.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the batches on Ray workers: --ray alone starts a cluster on this "
                   "machine, --ray auto joins the one `ray start` made, or give its address; "
                   "this process alone writes the results (the same file as without --ray)")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="at most N Ray workers (default: the cluster's CPUs / --threads, or "
                   "its GPUs with --arch cuda)")
    g.add_argument("--ship-wake", action="store_true",
                   help="send the wake to the workers through Ray's object store (nodes "
                   "without a shared filesystem) instead of each reading it from its path")
    g.add_argument("--ray-timeout", type=float, default=None, metavar="S",
                   help="give up joining the cluster at ADDRESS (or auto) after S seconds, "
                   "with one sentence and exit 2 (default: $TAICHINAV_RAY_TIMEOUT, else 30)")


def batch_override(cfg, args):
    """--batch-size N: swimmers per batch, a checkpoint after each; results do not depend
    on it, so a file may be resumed with another (small on a machine that may stop)."""
    if args.batch_size is None:
        return cfg
    return cfg.replace(run={"batch_size": args.batch_size})
