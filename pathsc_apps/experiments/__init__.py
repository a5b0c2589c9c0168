"""Experiments: training, calibration, the evaluation sweep and its report, benchmarks."""
