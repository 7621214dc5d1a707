"""Offline and command-line tools of vibration_shaping_ros (benchmarks, figures, demos)."""
