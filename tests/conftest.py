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
