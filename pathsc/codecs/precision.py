"""The decoder's arithmetic precision, picked per machine at start-up.

- ``float32``: every CPU.
- ``bfloat16``: torch's CPU autocast (matrix products in bfloat16, reductions and the
  softmax in float32). It is only fast where the CPU multiplies bfloat16 natively (AVX-512
  BF16 or AMX); elsewhere oneDNN emulates it, several times slower than float32.
- ``int8``: torch's dynamic int8 linear layers (weights int8, activations quantised per
  batch; fbgemm, x86 with AVX2) in a copy of the decoder, made once per process.
- ``auto`` (the default): ``bfloat16`` where the CPU has AVX-512 BF16 or AMX, else
  ``float32``. int8 is selectable, not automatic: it is picked by ``auto`` only once
  ``scripts/check_precision.py`` accepts it by the task and times it faster.

Reduced precision is judged by the task, not by pixels: ``scripts/check_precision.py``
decodes the same received packets of development maps in each precision and compares the
truth weight error of the planned routes, the obstacle recall of the estimator and the PSNR
(the bounds are :data:`ACCEPTANCE`). Its JSON says whether each precision was accepted.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

PRECISIONS = ("auto", "float32", "bfloat16", "int8")
# A reduced precision is accepted when, on the development maps, the truth weight error and
# the obstacle recall stay within 1 % of float32's and the PSNR within 0.2 dB.
ACCEPTANCE = {"truth_error_ratio": 0.01, "obstacle_recall_ratio": 0.01, "psnr_db": 0.2}
BF16_FLAGS = ("avx512_bf16", "amx_bf16")


@functools.cache
def cpu_flags(path: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    """The CPU's feature flags (Linux), empty where they cannot be read."""
    try:
        text = path.read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def native_bf16(flags: frozenset[str] | None = None) -> bool:
    """Whether the CPU multiplies bfloat16 natively (AVX-512 BF16 or AMX)."""
    return bool((cpu_flags() if flags is None else flags) & set(BF16_FLAGS))


def resolve_precision(precision: str, flags: frozenset[str] | None = None) -> tuple[str, str]:
    """(the precision that runs, why) for a requested one of :data:`PRECISIONS`."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown decoder precision {precision!r}: expected one of {PRECISIONS}")
    if precision != "auto":
        return precision, "asked for"
    if native_bf16(flags):
        return "bfloat16", "auto: the CPU has AVX-512 BF16 or AMX"
    return "float32", "auto: the CPU has neither AVX-512 BF16 nor AMX"


@contextlib.contextmanager
def decoding_at(precision: str) -> Iterator[None]:
    """The context a decoder forward runs in at a resolved ``precision``."""
    if precision == "bfloat16":
        import torch  # here: the configuration reads this module, and --help loads no torch

        with torch.autocast("cpu", dtype=torch.bfloat16):
            yield
    elif precision in ("float32", "int8"):  # int8 is a module of its own (int8_decoder)
        yield
    else:
        raise ValueError(f"not a resolved decoder precision: {precision!r}")


@functools.cache
def int8_decoder(decoder: Any) -> Any:
    """A copy of ``decoder`` whose linear layers run in dynamic int8, made once per decoder
    (the shared modules of :mod:`pathsc.codecs.semantic` live as long as the process)."""
    import copy
    import warnings

    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch.ao.quantization's deprecation notice
        return torch.ao.quantization.quantize_dynamic(
            copy.deepcopy(decoder), {torch.nn.Linear}, dtype=torch.qint8
        ).eval()
