"""Find the package's installed executables the way `ros2 run` does, for the process tests."""
import os
from pathlib import Path

import pytest

PACKAGE = 'vibration_shaping_ros'
ROOT = Path(__file__).resolve().parents[1]


def installed_executable(monkeypatch, name):
    """
    Return the path `ros2 run vibration_shaping_ros NAME` starts and the environment to run it.

    The lookup is written here independently of the package's own: the first AMENT_PREFIX_PATH
    prefix registering the package, then exactly one executable `name` under lib/<package>/.
    Without AMENT_PREFIX_PATH the repository's colcon install is used; without an install the
    test is skipped.
    """
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        prefix = get_package_prefix(PACKAGE)
    except (PackageNotFoundError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        fallback = ROOT / '.ws' / 'install' / PACKAGE
        if not (fallback / 'share' / 'ament_index' / 'resource_index' / 'packages'
                / PACKAGE).is_file():
            pytest.skip('no colcon install of the package (run scripts/setup_env.sh)')
        monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(
            filter(None, [str(fallback), os.environ.get('AMENT_PREFIX_PATH')])))
        prefix = get_package_prefix(PACKAGE)
    matches = []
    for folder, _, files in os.walk(os.path.join(prefix, 'lib', PACKAGE)):
        for file in files:
            path = os.path.join(folder, file)
            if file == name and os.access(path, os.X_OK):
                matches.append(path)
    assert len(matches) == 1, f'{name} in {prefix}: {matches}'
    env = dict(os.environ)
    # what sourcing the workspace does: its Python packages ahead of everything else
    site = sorted(Path(prefix).glob('lib/python*/site-packages'))
    env['PYTHONPATH'] = os.pathsep.join(
        filter(None, [str(p) for p in site] + [os.environ.get('PYTHONPATH')]))
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    return matches[0], env
