import pathlib

import numpy as np
import pytest

import fantrack

REPO = pathlib.Path(__file__).resolve().parents[1]


def pytest_report_header(config):
    return f"fantrack {fantrack.__version__} imported from {pathlib.Path(fantrack.__file__).parent}"


@pytest.fixture(scope="session")
def repo_root():
    return REPO


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def runner_seq():
    """The default synthetic runner, 120 frames (shared: it takes a second to draw)."""
    from fantrack import synthetic
    return synthetic.runner(length=120, seed=0)


@pytest.fixture(params=["compiled", "numpy"])
def backend(request):
    """Each tracker scenario runs on both engines: the kernel and the NumPy reference."""
    return request.param


#: The compiled kernel's entry points the engines match with.
KERNEL_ENTRY_POINTS = ("step_points", "ncc_patch", "ncc_map", "cut_patch", "StepConfig", "LeanStep")


@pytest.fixture
def refuse_kernel(monkeypatch):
    """Call ``refuse_kernel()`` to make the kernel's KERNEL_ENTRY_POINTS fail (from
    then on, in this test): whatever still runs matches with nothing compiled."""
    from fantrack import _ncc

    def refuse(*args, **kwargs):
        raise AssertionError("the NumPy backend called the compiled kernel")

    def apply():
        for name in KERNEL_ENTRY_POINTS:
            monkeypatch.setattr(_ncc, name, refuse)
    return apply
