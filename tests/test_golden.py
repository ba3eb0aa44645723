"""The stored golden results (tests/golden.py) reproduced exactly, on both backends."""
import numpy as np
import pytest

import golden


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
@pytest.mark.parametrize("name", sorted(golden.SCENARIOS))
def test_golden_result_is_reproduced(name, backend, refuse_kernel):
    with np.load(golden.path(name)) as stored:
        expect = {key: stored[key] for key in stored.files}
    if backend == "numpy":
        # An independent implementation: with the kernel's matching entry
        # points made to fail, it still gives the stored result, the compiled one's.
        refuse_kernel()
    r = golden.run(name, backend)
    assert np.array_equal(r.status, expect["status"]), name
    for key in ("points", "phi", "score", "reference_phi", "confidence"):
        got = getattr(r, key)
        assert got.shape == expect[key].shape, key
        assert np.array_equal(np.isnan(got), np.isnan(expect[key])), key
        assert np.allclose(got, expect[key], rtol=0.0, atol=1e-9, equal_nan=True), (
            key, float(np.nanmax(np.abs(got - expect[key]))))


def test_the_scenarios_cover_every_path_they_are_meant_to():
    # If a scenario stopped exercising correction, prediction, loss or asking,
    # its golden file would pin less than it claims.
    counts = {}
    for name in golden.SCENARIOS:
        with np.load(golden.path(name)) as stored:
            counts[name] = np.bincount(stored["status"].ravel(), minlength=7)
    manual, tracked, corrected, predicted, lost, _, recovered = range(7)
    assert counts["default"][corrected] > 0 and counts["default"][predicted] > 0
    assert counts["literal"][corrected] > 0 and counts["literal"][lost] > 0
    assert counts["person"][manual] > counts["person-no-neighbours"][manual] > 21
    assert counts["person-no-neighbours"][recovered] > 0
    assert counts["noise-person"][manual] > 21 and counts["noise-person"][corrected] > 10
    assert counts["default-person"][manual] > 21
    assert counts["body"][tracked] > 200 and counts["body"][predicted] > 0
