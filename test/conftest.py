"""
Shared pytest set-up of vibration_shaping_ros.

- hypothesis profiles: 'ci' (derandomized, no deadline; chosen when CI is set) and 'dev'.
- every test runs with its own ROS_DOMAIN_ID, so that tests, and test runs, do not hear
  each other; DDS discovery stays on this machine.
- `rclpy_context`: an initialised rclpy Context on that domain, shut down afterwards.
"""
import itertools
import os
import random

import pytest

try:
    from hypothesis import settings
except ImportError:  # pragma: no cover - hypothesis is in requirements.txt
    settings = None

if settings is not None:
    settings.register_profile('ci', derandomize=True, deadline=None, print_blob=True)
    settings.register_profile('dev', deadline=None)
    settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE',
                                         'ci' if os.environ.get('CI') else 'dev'))

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

# Domain ids 1..100 in turn, from a random start so that parallel runs (other checkouts on
# the same machine) rarely share one; the node tests also use namespaces of their own.
_DOMAIN_COUNT = 100
_domains = itertools.count(random.SystemRandom().randrange(_DOMAIN_COUNT))


@pytest.fixture(autouse=True)
def ros_domain_id(monkeypatch):
    """Give the test its own ROS_DOMAIN_ID (also inherited by the processes it starts)."""
    domain = 1 + next(_domains) % _DOMAIN_COUNT
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    return domain


@pytest.fixture
def rclpy_context(ros_domain_id):
    """Yield an rclpy Context initialised on the test's domain; shut it down afterwards."""
    rclpy = pytest.importorskip('rclpy')
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    # pytest keeps its own Ctrl-C handling
    rclpy.init(context=context, domain_id=ros_domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
