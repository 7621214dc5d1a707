"""The `vibration-shaping` commands, one module each (cli.py dispatches), and their helpers."""
