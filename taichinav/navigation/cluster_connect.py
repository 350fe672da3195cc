"""Joining a Ray cluster at an address: ray.init with a deadline and one sentence when no
cluster answers (ray.init alone retries an address where nothing listens for ever)."""

from __future__ import annotations

import contextlib
import errno
import os
import socket
import sys
import threading
import time

from .run_loop import RunError

CONNECT_TIMEOUT_S = 30.0  # joining a cluster at an address (--ray-timeout, TAICHINAV_RAY_TIMEOUT)
TIMEOUT_ENV = "TAICHINAV_RAY_TIMEOUT"


def connect_timeout_s(value: float | None = None) -> float:
    """The seconds to wait for a cluster: `value` (--ray-timeout), else $TAICHINAV_RAY_TIMEOUT,
    else CONNECT_TIMEOUT_S."""
    if value is None:
        env = os.environ.get(TIMEOUT_ENV, "").strip()
        if not env:
            return CONNECT_TIMEOUT_S
        try:
            value = float(env)
        except ValueError:
            raise RunError(f"{TIMEOUT_ENV} must be a number of seconds, got {env!r}") from None
        what = TIMEOUT_ENV
    else:
        what = "--ray-timeout"
    if not (value > 0 and value < float("inf")):
        raise RunError(f"{what} must be a positive number of seconds, got {value:g}")
    return float(value)


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a cluster address: host:port, ray://host[:port] (Ray Client, port
    10001 by default), "auto" (the cluster `ray start` made here, or $RAY_ADDRESS); None
    where it names none (then Ray itself says so)."""
    if address == "auto":
        try:  # Ray's own lookup of $RAY_ADDRESS and /tmp/ray/ray_current_cluster
            from ray._private.services import canonicalize_bootstrap_address

            address = canonicalize_bootstrap_address("auto") or ""
        except Exception:  # noqa: BLE001 - none found, or another Ray: ray.init decides
            return None
    default_port = None
    if address.startswith("ray://"):
        address, default_port = address[len("ray://"):], 10001
    host, sep, port = address.rpartition(":")
    if not sep or "]" in port:  # no port (or a bare IPv6 address)
        host, port = address, default_port
    host = host.strip("[]")
    try:
        port = int(port)
    except (TypeError, ValueError):
        return None
    return (host, port) if host and 0 < port < 65536 else None


def _no_cluster(address: str, timeout: float, why: str) -> RunError:
    return RunError(f"no Ray cluster answers at {address} within {timeout:g} s ({why}): check "
                    "the address and that `ray start --head` runs there, or use --ray auto "
                    "for the cluster `ray start` made on this machine (--ray alone starts "
                    "one for this command; --ray-timeout S waits longer)")


def connect(ray, address: str, timeout: float, progress: bool) -> None:
    """ray.init(address=...), given up after `timeout` seconds with one sentence.

    ray.init retries an address where no cluster listens for ever, so the port is tried
    first (a refused or unanswered connection is retried until the deadline), then ray.init
    runs in a thread that the deadline abandons."""
    if progress:
        print(f"ray: connecting to the cluster at {address} (up to {timeout:g} s, "
              "--ray-timeout)", file=sys.stderr, flush=True)
    deadline = time.monotonic() + timeout
    target = _host_port(address)
    if target is not None:
        why = "no answer"
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise _no_cluster(address, timeout, why)
            try:
                with socket.create_connection(target, timeout=min(left, 5.0)):
                    break
            except TimeoutError:
                why = "no answer"
            except OSError as e:  # refused, unreachable, unknown host
                why = ("connection refused" if e.errno == errno.ECONNREFUSED
                       else e.strerror or str(e))
                time.sleep(min(0.5, max(deadline - time.monotonic(), 0)))
    done: dict = {}

    def init():
        try:
            ray.init(address=address, log_to_driver=False, logging_level="ERROR")
        except BaseException as e:  # noqa: BLE001 - handed to the caller's thread
            done["error"] = e
        done["ok"] = True

    thread = threading.Thread(target=init, name="ray-connect", daemon=True)
    with _quiet_stderr():  # Ray's core logs each retry at C++ level
        thread.start()
        thread.join(max(deadline - time.monotonic(), 1.0))
    if "ok" not in done:
        raise _no_cluster(address, timeout,
                          "the port accepts a connection, but Ray does not answer")
    if "error" in done:
        raise done["error"]


@contextlib.contextmanager
def _quiet_stderr():
    """Route file descriptor 2 to /dev/null (Ray's core writes there, not through Python)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
