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
KERNEL_ENTRY_POINTS = {"_step": ("step_points",), "_config": ("StepConfig",),
                       "_lean": ("LeanStep",), "_frames": ("run_frames",),
                       "_ncc": ("ncc_patch", "ncc_map", "cut_patch")}


@pytest.fixture
def refuse_kernel(monkeypatch):
    """Call ``refuse_kernel()`` to make the kernel's KERNEL_ENTRY_POINTS fail (from
    then on, in this test): whatever still runs matches with nothing compiled."""
    import importlib

    def refuse(*args, **kwargs):
        raise AssertionError("the NumPy backend called the compiled kernel")

    def apply():
        for unit, names in KERNEL_ENTRY_POINTS.items():
            module = importlib.import_module(f"fantrack.{unit}")
            for name in names:
                monkeypatch.setattr(module, name, refuse)
    return apply
