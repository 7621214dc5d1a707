"""The paper's figures: PNG files written headless, and the spectra they draw."""
import contextlib
import io
import math

import numpy as np
import pytest

from vibration_shaping_ros.cli import main
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.smoothing import SmoothingFilter
from vibration_shaping_ros.tools import figures

PNG = b'\x89PNG\r\n\x1a\n'


def test_a_subset_of_figures_is_written(tmp_path):
    paths = figures.write_figures(str(tmp_path / 'out'), ['fig3', 'fig6', 'deflection'])
    assert [path.name for path in paths] == ['fig3.png', 'fig6.png', 'deflection.png']
    for path in paths:
        data = path.read_bytes()
        assert data.startswith(PNG) and len(data) > 20000


def test_cli_figures(tmp_path):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(['figures', '--out', str(tmp_path), '--only', 'fig8']) == 0
    written = out.getvalue().split()
    assert len(written) == 1 and written[0].endswith('fig8.png')
    assert (tmp_path / 'fig8.png').read_bytes().startswith(PNG)
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        assert main(['figures', '--out', str(tmp_path), '--only', 'fig99']) == 2
    assert errors.getvalue().count('\n') == 1


def test_every_figure_is_registered():
    assert set(figures.FIGURES) == {'fig3', 'fig4', 'fig5', 'fig6', 'fig8', 'sensitivity',
                                    'deflection', 'scheduled'}


@pytest.mark.parametrize('damping, percent', [(0.05, 4.29), (0.1, 7.41), (0.2, 11.27)])
def test_smoothing_residual_of_the_sensitivity_figure(damping, percent):
    # THEORY.md section 3: the box of Td on its own damped mode leaves about z x 100 %.
    mode = Mode(1.0, damping)
    box = SmoothingFilter.for_mode(mode, 1, damped=False)
    damped = SmoothingFilter.for_mode(mode, 1, damped=True)
    values = figures._filter_residual(box, [mode]), figures._filter_residual(damped, [mode])
    assert 100.0 * values[0][0] == pytest.approx(percent, abs=0.01)
    assert values[1][0] < 1e-6


@pytest.mark.parametrize('alpha', [0.1, 0.25, 0.5])
def test_numeric_spectrum_of_the_library_matches_the_closed_form(alpha):
    limits = JointLimits(1.0 / (1.0 - alpha), 1.0 / (alpha * (1.0 - alpha)), math.inf)
    motion = MotionPlanner('trapezoid', limits).plan(0.0, 1.0)
    assert motion.duration == pytest.approx(1.0)
    omega = np.linspace(0.05, 6.0, 120)
    numeric = figures._spectrum(motion, omega)
    closed = figures._acceleration_limited_spectrum(omega, alpha)
    assert np.allclose(numeric, closed, atol=1e-4 * np.max(closed))
