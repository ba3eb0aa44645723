"""Speed benchmarks: shared inputs, and a ratio table against the OpenCV peers.

Every group holds one benchmark marked ``extra_info["role"] = "peer"``; at the
end of the session each other benchmark's median is printed as a ratio to it
(peer time / our time: above 1 means fantrack is faster), together with the
time per point-frame where the benchmark says how many it did.
"""
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="session")
def runner300():
    from fantrack import synthetic
    seq = synthetic.runner(length=300, seed=10)
    return list(seq.frames), seq.points


@pytest.hookimpl(trylast=True)
def pytest_terminal_summary(terminalreporter):
    session = getattr(terminalreporter.config, "_benchmarksession", None)
    if session is None or not session.benchmarks:
        return
    groups = {}
    for b in session.benchmarks:
        groups.setdefault(b.group, []).append(b)
    tr = terminalreporter
    tr.write_sep("=", "fantrack vs peers (median times, same session)")
    for group, items in groups.items():
        peers = [b for b in items if b.extra_info.get("role") == "peer"]
        for b in items:
            med = b.stats.median
            pf = b.extra_info.get("point_frames")
            per = f"{med / pf * 1e6:8.1f} us/point-frame" if pf else " " * 23
            ratio = ""
            if peers and b not in peers:
                ratio = "  ".join(f"{p.name}/this = {p.stats.median / med:5.2f}x" for p in peers)
            tr.write_line(f"{group:<22} {b.name:<48} {med * 1e3:9.3f} ms {per}  {ratio}")
