"""Shared pytest set-up: the Hypothesis profiles (HYPOTHESIS_PROFILE), --update-golden for the golden cases, and the
ROS tests' master (`ros_env`).

Hypothesis runs the `dev` profile unless the environment variable HYPOTHESIS_PROFILE names another: `dev` tries
50 examples a property so that the default suite stays quick, `ci` (what .ci/run sets) 500. No property sets
its own max_examples, so the profile decides everywhere; pytest's header names the profile in use.
"""

import os
import signal

import pytest
from hypothesis import HealthCheck, settings

QUIET = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # a slow example is no failure here
settings.register_profile("dev", max_examples=50, **QUIET)
settings.register_profile("ci", max_examples=500, print_blob=True, **QUIET)


def pytest_configure(config):
    """Load the profile before any test module is imported (their `@settings` inherit from it)."""
    profile = os.environ.get("HYPOTHESIS_PROFILE", "dev")
    if profile not in ("dev", "ci"):
        raise pytest.UsageError(f"HYPOTHESIS_PROFILE={profile!r}: expected 'dev' (the default) or 'ci'")
    settings.load_profile(profile)
    # A shell starts a background job (`pytest &`, nohup, some CI runners) with SIGINT ignored, and every process a
    # test starts inherits that: dnpl rightly leaves an ignored SIGINT ignored, so the Ctrl-C tests would wait for
    # a signal that never comes. The tests play a user at a terminal: SIGINT is handled here, and a handled
    # signal is reset to its default in every child at exec.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    # The hundreds of dnpl processes the tests start may write and reuse bytecode caches (__pycache__, ignored by
    # git), as an installed dnpl has them: with PYTHONDONTWRITEBYTECODE set (some CI images and sandboxes set it)
    # each would compile every module it imports again, about 0.1 s a start.
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)


def pytest_report_header(config):
    return f"hypothesis profile {settings.get_current_profile_name()!r}: {settings.default.max_examples} examples"


def pytest_addoption(parser):
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="rewrite the tests/golden/**/NAME.stderr files (caret drawings) from the current CLI, then fail so "
        "the diff is reviewed; `// expect` comments are edited by hand",
    )


@pytest.fixture(scope="module")
def ros_env(tmp_path_factory):
    """A ROS master on localhost for one module of the `ros` tests (tests/ros_helpers.py): the environment that
    reaches it. Skipped where ROS 1 is not installed (`bash .ci/ros-setup .venv` installs it), unless
    DNPL_ROS_REQUIRED=1 (what .ci/run sets): then a missing ROS fails the test instead of hiding behind a skip."""
    if os.environ.get("DNPL_ROS_REQUIRED") == "1":
        import rospy  # noqa: F401  (ImportError: the test fails)
    else:
        pytest.importorskip("rospy", reason="ROS 1 is not installed: bash .ci/ros-setup")
    from ros_helpers import ros_master

    with ros_master(tmp_path_factory.mktemp("ros-home")) as env:
        yield env
