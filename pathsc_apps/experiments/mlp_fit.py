"""Fitting the project's small per-cell networks (:class:`pathsc.mlp.TanhMlp`), and the AUC
their held-out figures are reported in."""

from __future__ import annotations

import numpy as np

from pathsc.mlp import TanhMlp
from pathsc.seeds import derive_seed


def fit_tanh_mlp(
    inputs: np.ndarray,
    targets: np.ndarray,
    hidden: int,
    outputs: int,
    seed: tuple,
    penalty: float = 1e-4,
    iterations: int = 300,
    weights: np.ndarray | None = None,
) -> TanhMlp:
    """Full batch L-BFGS in float64 (deterministic) on a small L2 penalty plus: cross-entropy
    over ``outputs`` classes (``targets`` integer class indices), or, for ``outputs`` = 1, the
    binary cross-entropy of one logit (``targets`` 0/1). ``seed`` names the fit; ``weights``
    (binary only) weigh the samples, e.g. the inverse of the share a subsample kept."""
    import torch

    x = np.asarray(inputs, np.float64)
    mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
    features = torch.from_numpy((x - mean) / scale)
    if outputs == 1:
        y = torch.from_numpy(np.asarray(targets, np.float64))
        w = None if weights is None else torch.from_numpy(np.asarray(weights, np.float64))

        def data_loss(logits: torch.Tensor) -> torch.Tensor:
            return torch.nn.functional.binary_cross_entropy_with_logits(logits[:, 0], y, weight=w)
    else:
        if weights is not None:
            raise ValueError("sample weights are for the binary fit only")
        labels = torch.from_numpy(np.asarray(targets, np.int64))

        def data_loss(logits: torch.Tensor) -> torch.Tensor:
            return torch.nn.functional.cross_entropy(logits, labels)

    torch.manual_seed(derive_seed("tanh-mlp-fit", *seed))
    first, last = torch.nn.Linear(features.shape[1], hidden), torch.nn.Linear(hidden, outputs)
    model = torch.nn.Sequential(first, torch.nn.Tanh(), last).double()
    optimiser = torch.optim.LBFGS(
        model.parameters(), max_iter=iterations, line_search_fn="strong_wolfe"
    )

    def closure() -> torch.Tensor:
        optimiser.zero_grad()
        size = sum((p * p).sum() for p in model.parameters())
        loss = data_loss(model(features)) + penalty * size
        loss.backward()
        return loss

    optimiser.step(closure)

    def array(tensor: torch.Tensor) -> np.ndarray:
        return tensor.detach().numpy().astype(np.float32)

    return TanhMlp(
        mean=mean.astype(np.float32),
        scale=scale.astype(np.float32),
        hidden_weight=array(first.weight),
        hidden_bias=array(first.bias),
        out_weight=array(last.weight),
        out_bias=array(last.bias),
    )


def roc_auc(positive: np.ndarray, negative: np.ndarray) -> float | None:
    """P(score of a positive > score of a negative), ties counted half (Mann-Whitney U)."""
    from scipy.stats import rankdata

    if len(positive) == 0 or len(negative) == 0:
        return None
    ranks = rankdata(np.concatenate([positive, negative]))
    n = len(positive)
    return float((ranks[:n].sum() - n * (n + 1) / 2) / (n * len(negative)))
