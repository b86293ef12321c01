"""Shared test guard: MuJoCo's control callback is process-global (see lhl_mujoco.plants.callback).

Every test must start and end with no callback installed; a test that leaves one set fails
here and the callback is cleared so that later tests (and model compilation) still work."""
import os

# Off-screen rendering: EGL unless the user chose otherwise, before mujoco is first imported
# (lhl_mujoco's __init__ does the same; a test module may import mujoco first).
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import pytest  # noqa: E402

pytest_plugins = ["pytester"]  # tests/plants/test_callback.py checks this guard itself


@pytest.fixture(autouse=True)
def no_leaked_mujoco_control_callback():
    before = mujoco.get_mjcb_control()
    if before is not None:
        mujoco.set_mjcb_control(None)
        pytest.fail(f"a MuJoCo control callback was already installed before this test: {before!r}")
    yield
    after = mujoco.get_mjcb_control()
    if after is not None:
        mujoco.set_mjcb_control(None)
        pytest.fail(f"test left a MuJoCo control callback installed: {after!r} (cleared)")


@pytest.fixture
def no_figures(monkeypatch):
    """For a test that runs a study in this process and checks everything but its figures: the run's
    figure jobs are an empty list, so nothing is drawn (drawing dominates a short run's cost).  The
    figures are checked by the tests that do not ask for this fixture."""
    from lhl_mujoco.analysis import report
    monkeypatch.setattr(report, "_figure_jobs", lambda *args, **kwargs: [])


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under ``pytest -n N --dist loadgroup`` (pytest-xdist), the tests that share a module-scoped
    fixture of their module run on one worker, so the fixture (a study, a rendered run) is built once,
    not once per worker; the module's other tests are spread like any test."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        module = item.nodeid.split("::")[0]
        if any(fd.scope == "module" and fd.baseid == module for defs in info.name2fixturedefs.values() for fd in defs):
            item.add_marker(pytest.mark.xdist_group(module))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With ``LHL_TEST_CPU_LOG=DIR`` set: one line per test, its CPU-seconds (this process and the
    children it waited for: setup, call and teardown) and its marks, in ``DIR/<worker>.tsv``.  On a
    shared machine CPU-seconds, not ``--durations``' wall time, say what a test costs."""
    folder = os.environ.get("LHL_TEST_CPU_LOG")
    if not folder:
        return (yield)
    import resource

    def cpu():
        s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime

    t0 = cpu()
    try:
        return (yield)
    finally:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(os.path.join(folder, f"{worker}.tsv"), "a") as f:
            f.write(f"{cpu() - t0:.3f}\t{'slow' if item.get_closest_marker('slow') else 'fast'}\t{item.nodeid}\n")
