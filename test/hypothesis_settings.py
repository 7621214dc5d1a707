"""Hypothesis settings shared by the property-based test files."""
import os

from hypothesis import HealthCheck, settings


def example_settings(examples: int) -> settings:
    """
    Return settings with `examples` per test (VSR_HYPOTHESIS_EXAMPLES=N overrides).

    Everything else comes from the profile test/conftest.py loads ('dev' or, under CI, the
    derandomized 'ci'); derandomized when no profile is loaded.
    """
    count = int(os.environ.get('VSR_HYPOTHESIS_EXAMPLES', examples))
    extra = {}
    if getattr(settings, '_current_profile', 'default') in (None, 'default'):
        extra['derandomize'] = True
    return settings(max_examples=count, deadline=None, **extra,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
