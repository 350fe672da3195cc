"""taichinav: MPC navigation of point swimmers in bluff-body wakes, on Taichi.

The library's few names (docs/api.md), loaded on first use so that ``import taichinav``
stays cheap and never starts Taichi::

    import taichinav as tn
    wake = tn.Wake.default(dim=2)
    res = tn.run(tn.Experiment.default(), wake, out="default.h5")
    print(res.summary())

Lengths in D, velocities in U, times in D/U.
"""

__version__ = "0.1.0"

__all__ = ["Experiment", "LimitMap", "LimitSettings", "Results", "Wake", "init", "reach",
           "record", "reproduce", "run", "solve_limit", "study", "wake_convergence"]


def __getattr__(name: str):
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'taichinav' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *__all__])
