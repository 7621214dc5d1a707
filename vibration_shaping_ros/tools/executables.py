"""Find this package's installed executables (exactly as `ros2 run` does) and config files."""
import os
from pathlib import Path

PACKAGE = 'vibration_shaping_ros'


def find_executable(name: str, package: str = PACKAGE) -> str:
    """
    Return the path `ros2 run PACKAGE NAME` would start.

    The package prefix is the first AMENT_PREFIX_PATH entry that registers the package
    (ament_index_python); exactly one executable file called `name` must lie under its
    lib/<package>/. Raises LookupError with a reason otherwise.
    """
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError, OSError) as error:
        raise LookupError(f'{package} is not installed where AMENT_PREFIX_PATH looks ({error}); '
                          'build it (scripts/setup_env.sh) and source '
                          '.ws/install/local_setup.bash') from None
    matches = []
    for folder, _, files in os.walk(os.path.join(prefix, 'lib', package)):
        matches += [os.path.join(folder, f) for f in files
                    if f == name and os.access(os.path.join(folder, f), os.X_OK)]
    if len(matches) != 1:
        raise LookupError(f'expected one executable {name} in {prefix}/lib/{package}, found '
                          f'{matches or "none"}')
    return matches[0]


def config_path(name: str) -> Path:
    """
    Return config/`name` of the source tree, else of the installed package's share folder.

    The source tree's copy wins so that a checkout runs with its own files; without either,
    the source tree's path is returned (the caller reports it missing).
    """
    source = Path(__file__).resolve().parents[2] / 'config' / name
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE)) / 'config' / name
    except (ImportError, LookupError):
        return source
