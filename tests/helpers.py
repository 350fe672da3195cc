"""Small builders shared by the tests."""

import numpy as np

from taichinav import config
from taichinav.navigation.scenarios import Scenarios


def scenarios(starts, targets, release=None):
    starts = np.asarray(starts, np.float32)
    targets = np.asarray(targets, np.float32)
    n = len(starts)
    return Scenarios(start=starts, target=targets,
                     release_time=np.zeros(n) if release is None else np.asarray(release),
                     group=np.zeros(n, np.int32), pair=np.arange(n, dtype=np.int32))


def paper_config(**sections):
    """The paper's defaults with some sections changed."""
    return config.ExperimentConfig().replace(**sections) if sections else \
        config.ExperimentConfig().validate()
