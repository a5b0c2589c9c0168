"""A small standardised one-hidden-layer tanh network, evaluated in numpy.

The project's learned per-cell cues (:mod:`pathsc.traversability.grey_cues`,
:mod:`pathsc.planner.hidden_obstacles`) are this shape: features standardised by the
training set's mean and scale, one tanh layer, a linear output. They are fitted offline (the
``scripts/fit_*`` tools, with torch) and shipped as JSON; here they only run forward, so the
UGV needs no torch to read them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARRAYS = ("mean", "scale", "hidden_weight", "hidden_bias", "out_weight", "out_bias")


@dataclass(frozen=True)
class TanhMlp:
    mean: np.ndarray  # (D,) of the inputs
    scale: np.ndarray  # (D,)
    hidden_weight: np.ndarray  # (H, D)
    hidden_bias: np.ndarray  # (H,)
    out_weight: np.ndarray  # (O, H)
    out_bias: np.ndarray  # (O,)

    def logits(self, inputs: np.ndarray) -> np.ndarray:
        """(..., D) -> (..., O)."""
        z = (inputs - self.mean) / self.scale
        hidden = np.tanh(z @ self.hidden_weight.T + self.hidden_bias)
        return hidden @ self.out_weight.T + self.out_bias

    def as_dict(self) -> dict[str, list]:
        return {key: getattr(self, key).tolist() for key in ARRAYS}

    @classmethod
    def from_dict(cls, data: dict, inputs: int, outputs: int, error: type[Exception]) -> TanhMlp:
        """The network in ``data``, checked to take ``inputs`` and give ``outputs`` values;
        ``error`` (the caller's own class) is raised for any mismatch."""
        try:
            arrays = {key: np.asarray(data[key], np.float32) for key in ARRAYS}
        except (KeyError, TypeError, ValueError) as cause:
            raise error(f"malformed network: {cause!r}") from cause
        hidden = arrays["hidden_bias"].shape[0] if arrays["hidden_bias"].ndim == 1 else -1
        expected = {
            "mean": (inputs,),
            "scale": (inputs,),
            "hidden_weight": (hidden, inputs),
            "hidden_bias": (hidden,),
            "out_weight": (outputs, hidden),
            "out_bias": (outputs,),
        }
        for key, shape in expected.items():
            if arrays[key].shape != shape:
                raise error(f"{key} has shape {arrays[key].shape}, expected {shape}")
        if not np.all(arrays["scale"] > 0):
            raise error("feature scales must be positive")
        return cls(**arrays)
