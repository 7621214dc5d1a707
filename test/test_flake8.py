"""Code style of the whole package (ament_flake8, the ROS 2 configuration)."""
from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parents[1]
# Everything the package is made of; not .venv/ or .ws/ (git-ignored, not ours).
PATHS = [str(ROOT / p) for p in ('setup.py', 'vibration_shaping_ros', 'launch', 'test')]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
