import numpy as np
import pytest

from dualarm.rotations import quat_normalize


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_quat(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    shape = (4,) if n is None else (n, 4)
    return quat_normalize(rng.normal(size=shape))
