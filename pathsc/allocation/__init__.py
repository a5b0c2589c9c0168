"""Adaptive δ_k allocation (paper Section IV, Algorithm 1): MC-LBC and comparison allocators."""

from pathsc.allocation.baselines import oracle_delta, path_only_delta, uniform_delta
from pathsc.allocation.mclbc import (
    AllocationParams,
    AllocationResult,
    EpochInputs,
    LinkState,
    MCLBCAllocator,
)
from pathsc.allocation.perturbation import (
    AnalyticPerturbation,
    CalibrationTable,
    PerturbationModel,
)
from pathsc.allocation.priority import path_accuracy, priority

__all__ = [
    "AllocationParams",
    "AllocationResult",
    "AnalyticPerturbation",
    "CalibrationTable",
    "EpochInputs",
    "LinkState",
    "MCLBCAllocator",
    "PerturbationModel",
    "oracle_delta",
    "path_accuracy",
    "path_only_delta",
    "priority",
    "uniform_delta",
]
