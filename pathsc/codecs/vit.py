"""The ViT semantic transceiver: DynamicViT-style token sparsification and an MAE-style decoder.

Shapes: B batch, N tokens (patches), K kept tokens, D encoder width, E decoder width, C real
channel values per token, P patch side in pixels.

Encoder (paper Section V-A): patch embedding and positional embedding, transformer blocks,
and after the blocks listed in ``prune_after`` a prediction module scores every token from its
local feature and the global mean of the kept ones (DynamicViT's PredictorLG), also told δ so
that one checkpoint serves every keep ratio. Training takes hard Gumbel-softmax decisions
(straight-through) and masks attention so that dropped tokens influence no kept one; a last
fine-tuning phase takes Gumbel-top-k decisions instead, so that training sees the masks that
inference makes. Inference keeps the top-scoring tokens and really removes the others, so
FLOPs fall with δ. The stages
keep δ^(s/S) of the tokens (s = 1..S), ending at exactly round(δ·N). A linear channel head
maps each kept token to C reals.

Decoder: received tokens are embedded at their positions, mask tokens with positional
embeddings fill the dropped ones (as in MAE), transformer blocks, and a linear projection to
P x P x 3 pixels per token.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class ModelConfig:
    tile: int = 375
    patch: int = 25
    dim: int = 128
    depth: int = 8
    heads: int = 4
    decoder_dim: int = 128
    decoder_depth: int = 3
    decoder_heads: int = 4
    symbol_dim: int = 32  # C: reals per token on the air (C/2 complex symbols)
    prune_after: tuple[int, ...] = (0, 1)  # empty: no prediction module (DeiT-SC, MAE-SC)
    mlp_ratio: float = 4.0

    def __post_init__(self) -> None:
        if self.tile % self.patch:
            raise ValueError(f"patch {self.patch} does not divide the tile {self.tile}")
        if self.symbol_dim % 2:
            raise ValueError("symbol_dim must be even (real and imaginary parts)")
        if any(not 0 <= b < self.depth for b in self.prune_after):
            raise ValueError(f"prune_after {self.prune_after} outside 0..{self.depth - 1}")

    @property
    def grid(self) -> int:
        return self.tile // self.patch

    @property
    def tokens(self) -> int:
        return self.grid * self.grid

    def as_dict(self) -> dict:
        return {**asdict(self), "prune_after": list(self.prune_after)}

    @classmethod
    def from_dict(cls, data: dict) -> ModelConfig:
        return cls(**{**data, "prune_after": tuple(data["prune_after"])})


def kept_count(delta: float, tokens: int) -> int:
    """round(δ·N), at least one token."""
    return max(1, min(tokens, round(float(delta) * tokens)))


def stage_counts(delta: float, tokens: int, stages: int) -> list[int]:
    """Tokens kept after each pruning stage: δ^(s/S)·N, the last exactly round(δ·N)."""
    counts = [kept_count(delta ** ((s + 1) / stages), tokens) for s in range(stages)]
    return [max(c, counts[-1]) for c in counts[:-1]] + [counts[-1]]


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, policy: torch.Tensor | None = None) -> torch.Tensor:
        batch, n, dim = x.shape
        q, k, v = self.qkv(x).view(batch, n, 3, self.heads, dim // self.heads).unbind(2)
        q, k, v = (t.transpose(1, 2) for t in (q, k, v))  # (B, H, N, D/H)
        if policy is None:
            out = F.scaled_dot_product_attention(q, k, v)
        else:
            # DynamicViT masking: keys of dropped tokens are hidden from every query except
            # the token itself, so dropped tokens cannot influence kept ones.
            logits = (q @ k.transpose(-2, -1)) / math.sqrt(q.shape[-1])  # (B, H, N, N)
            keep = policy[:, None, None, :]  # (B, 1, 1, N)
            eye = torch.eye(n, device=x.device, dtype=x.dtype)[None, None]
            allowed = keep + (1.0 - keep) * eye
            weights = torch.exp(logits - logits.amax(dim=-1, keepdim=True)) * allowed
            weights = weights / (weights.sum(dim=-1, keepdim=True) + 1e-6)
            out = weights @ v
        return self.proj(out.transpose(1, 2).reshape(batch, n, dim))


class Block(nn.Module):
    """Pre-norm transformer block."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = Attention(dim, heads)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor, policy: torch.Tensor | None = None) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), policy)
        return x + self.mlp(self.norm2(x))


class TokenPredictor(nn.Module):
    """Keep/drop logits per token from local features, the kept tokens' mean, and δ."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.inner = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, dim), nn.GELU())
        self.delta_embed = nn.Linear(1, dim // 2)
        self.head = nn.Sequential(
            nn.Linear(dim + dim // 2, dim // 2), nn.GELU(), nn.Linear(dim // 2, 2)
        )

    def forward(self, x: torch.Tensor, policy: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        h = self.inner(x)  # (B, N, D)
        half = h.shape[-1] // 2
        local, glob = h[..., :half], h[..., half:]
        weights = policy[..., None]  # (B, N, 1)
        glob = (glob * weights).sum(1, keepdim=True) / weights.sum(1, keepdim=True).clamp_min(1)
        context = self.delta_embed(delta[:, None, None].expand(-1, x.shape[1], 1))
        features = torch.cat([local, glob.expand_as(local), context], dim=-1)
        return self.head(features)  # (B, N, 2): [keep, drop]


@dataclass
class EncoderOutput:
    """Training-time encoder output over all N positions."""

    symbols: torch.Tensor  # (B, N, C), zero where dropped
    keep: torch.Tensor  # (B, N) final hard decisions (1 kept), straight-through
    stage_keep: list[torch.Tensor]  # per stage (B, N) decisions, for the keep-ratio loss
    tokens: torch.Tensor  # (B, N, D) last-layer tokens, for distillation
    # per stage (B, N) keep-minus-drop logits and (B, N) the tokens that stage chose among
    stage_scores: list[tuple[torch.Tensor, torch.Tensor]] = field(default_factory=list)


class SemanticEncoder(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.patch_embed = nn.Conv2d(3, config.dim, config.patch, config.patch)
        self.pos_embed = nn.Parameter(torch.zeros(1, config.tokens, config.dim))
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        self.blocks = nn.ModuleList(
            Block(config.dim, config.heads, config.mlp_ratio) for _ in range(config.depth)
        )
        self.predictors = nn.ModuleDict(
            {str(b): TokenPredictor(config.dim) for b in config.prune_after}
        )
        self.norm = nn.LayerNorm(config.dim)
        self.channel_head = nn.Linear(config.dim, config.symbol_dim)

    def embed(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) in [0, 1] -> (B, N, D)."""
        x = self.patch_embed(images * 2.0 - 1.0).flatten(2).transpose(1, 2)
        return x + self.pos_embed

    def forward_train(
        self,
        images: torch.Tensor,
        delta: torch.Tensor,
        random_keep: float | None = None,
        tau: float = 1.0,
        exact_count: bool = False,
        noise: float = 1.0,
    ) -> EncoderOutput:
        """All N positions kept in memory; decisions as masks (Gumbel with straight-through).

        ``random_keep`` replaces the prediction modules by a fixed random mask (MAE-SC).
        ``exact_count`` keeps exactly the inference counts by Gumbel-top-k (see
        :func:`gumbel_top_k`) instead of independent Gumbel-softmax decisions per token.
        """
        x = self.embed(images)
        batch, n, _ = x.shape
        policy = torch.ones(batch, n, device=x.device)
        if random_keep is not None:
            policy = _random_policy(batch, n, random_keep, x.device)
        stage_keep: list[torch.Tensor] = []
        stage_scores: list[tuple[torch.Tensor, torch.Tensor]] = []
        stages = len(self.config.prune_after)
        for index, block in enumerate(self.blocks):
            x = block(x, None if random_keep is None and not stage_keep else policy)
            key = str(index)
            if key in self.predictors and random_keep is None:
                stage = len(stage_keep) + 1
                target = delta ** (stage / stages)
                logits = self.predictors[key](x, policy, target)
                stage_scores.append((logits[..., 0] - logits[..., 1], policy))
                if exact_count:
                    counts = [stage_counts(float(d), n, stages)[stage - 1] for d in delta]
                    hard = gumbel_top_k(logits, policy, torch.tensor(counts), noise)
                else:
                    hard = F.gumbel_softmax(logits, tau=tau, hard=True)[..., 0]
                policy = policy * hard
                stage_keep.append(policy)
        symbols = self.channel_head(self.norm(x)) * policy[..., None]
        return EncoderOutput(symbols, policy, stage_keep, x, stage_scores)

    @torch.no_grad()
    def forward_infer(
        self,
        images: torch.Tensor,
        delta: float,
        random_keep_seed: int | None = None,
        random_keep: float | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Kept token indices (B, K) sorted, and their symbols (B, K, C). Tokens are removed.

        Without prediction modules the encoder keeps all tokens (DeiT-SC) or, with
        ``random_keep``, a seeded random subset (MAE-SC).
        """
        x = self.embed(images)
        batch, n, dim = x.shape
        index = torch.arange(n, device=x.device).expand(batch, n)
        if random_keep is not None:
            generator = torch.Generator().manual_seed(random_keep_seed or 0)
            k = kept_count(random_keep, n)
            order = torch.rand(batch, n, generator=generator).argsort(dim=1)[:, :k]
            index = order.sort(dim=1).values.to(x.device)
            x = torch.gather(x, 1, index[..., None].expand(-1, -1, dim))
        counts = stage_counts(delta, n, len(self.config.prune_after)) if self.predictors else []
        stage = 0
        for block_index, block in enumerate(self.blocks):
            x = block(x)
            key = str(block_index)
            if key in self.predictors and random_keep is None:
                ones = torch.ones(batch, x.shape[1], device=x.device)
                target = torch.full((batch,), delta ** ((stage + 1) / len(counts)), device=x.device)
                scores = self.predictors[key](x, ones, target).log_softmax(-1)[..., 0]
                top = scores.topk(counts[stage], dim=1).indices.sort(dim=1).values
                x = torch.gather(x, 1, top[..., None].expand(-1, -1, dim))
                index = torch.gather(index, 1, top)
                stage += 1
        return index, self.channel_head(self.norm(x))


def gumbel_top_k(
    logits: torch.Tensor, policy: torch.Tensor, counts: torch.Tensor, noise: float
) -> torch.Tensor:
    """Keep exactly ``counts[b]`` of the still-kept tokens of each sample, straight-through.

    Training with independent Gumbel-softmax decisions shows the decoder scattered, random-like
    masks, while inference keeps the top-k scores, which cluster: the decoder never learnt to
    fill those holes, and top-k did worse than a random mask of the same size. Perturbing the
    keep log-probabilities with Gumbel noise and taking the top k samples k tokens without
    replacement (the Gumbel-top-k trick); with ``noise`` = 0 it is exactly inference's
    top-k. The forward value is the hard mask, the gradient that of the soft keep probability.
    logits (B, N, 2), policy (B, N) current mask, counts (B,) -> (B, N) hard decisions.
    """
    log_keep = logits.log_softmax(-1)[..., 0]  # (B, N)
    uniform = torch.rand_like(log_keep).clamp(1e-9, 1.0 - 1e-9)
    perturbed = log_keep.detach() - noise * torch.log(-torch.log(uniform))
    perturbed = perturbed.masked_fill(policy <= 0, float("-inf"))  # dropped stay dropped
    rank = perturbed.argsort(dim=1, descending=True).argsort(dim=1)  # (B, N) 0 = best
    hard = (rank < counts.to(rank.device)[:, None]).to(logits.dtype)
    soft = log_keep.exp()
    return hard + soft - soft.detach()


def _random_policy(batch: int, n: int, keep: float, device: torch.device) -> torch.Tensor:
    k = kept_count(keep, n)
    order = torch.rand(batch, n, device=device).argsort(dim=1)
    policy = torch.zeros(batch, n, device=device)
    policy.scatter_(1, order[:, :k], 1.0)
    return policy


class SemanticDecoder(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.symbol_embed = nn.Linear(config.symbol_dim, config.decoder_dim)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, config.decoder_dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, config.tokens, config.decoder_dim))
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.trunc_normal_(self.mask_token, std=0.02)
        self.blocks = nn.ModuleList(
            Block(config.decoder_dim, config.decoder_heads, config.mlp_ratio)
            for _ in range(config.decoder_depth)
        )
        self.norm = nn.LayerNorm(config.decoder_dim)
        self.head = nn.Linear(config.decoder_dim, config.patch * config.patch * 3)

    def forward(self, symbols: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        """(B, N, C) received symbols (any value where dropped) and (B, N) keep mask ->
        (B, 3, H, W) reconstruction in [0, 1] (unclamped while training)."""
        return unpatchify(self.patches(symbols, keep), self.config) + 0.5

    def patches(self, symbols: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        """The head's output before unpatchifying: (B, N, P*P*3), centred on 0 (add 0.5)."""
        keep = keep[..., None]
        x = self.symbol_embed(symbols) * keep + self.mask_token * (1.0 - keep)
        x = x + self.pos_embed
        for block in self.blocks:
            x = block(x)
        return self.head(self.norm(x))  # (B, N, P*P*3)


def patches_to_pixels(patches: torch.Tensor, config: ModelConfig) -> torch.Tensor:
    """(B, N, P*P*3) head output -> (B, H, W, 3) uint8, equal to rounding the clamped
    ``unpatchify(patches) + 0.5`` image.

    Rounds before moving the pixels, so the transpose moves bytes rather than floats, and
    writes the HWC layout the rest of the UGV reads (a permuted view of a CHW image made
    every later copy strided: 25 ms to convert and 11 ms to stitch 16 tiles, against 8 and
    1 ms, measured on this machine).
    """
    batch, grid, p = patches.shape[0], config.grid, config.patch
    levels = (patches + 0.5).clamp_(0.0, 1.0).mul_(255.0).add_(0.5).to(torch.uint8)
    x = levels.view(batch, grid, grid, p, p, 3)  # (B, grid row, grid col, y, x, channel)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(batch, grid * p, grid * p, 3)


def unpatchify(patches: torch.Tensor, config: ModelConfig) -> torch.Tensor:
    batch, grid, p = patches.shape[0], config.grid, config.patch
    x = patches.view(batch, grid, grid, p, p, 3)
    return x.permute(0, 5, 1, 3, 2, 4).reshape(batch, 3, grid * p, grid * p)
