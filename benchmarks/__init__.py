"""labkit benchmarks: speed and accuracy targets, reported as ratios against a baseline
measured in the same run (never as timed tests). Run with ``make bench`` or
``python -m benchmarks [name ...]``."""
