"""Training of the semantic transceivers (paper Section V-B, Algorithm 2, eqs. 23-24).

Order: DeiT-SC first (all tokens), then MAE-SC (fixed random masking, initialised from
DeiT-SC) and Path-SC (initialised from DeiT-SC, which stays its teacher). Every step draws an
SNR from [snr_low, snr_high] dB and AWGN or Rayleigh block fading with equal odds, and Path-SC
a keep ratio δ from [delta_low, 1], so one checkpoint serves every channel and δ.

Path-SC's loss (eq. 23):
    L = MSE(x̂, x) + λ_KL·KL(x̂ ‖ x̂') + λ_δ·L_δ + λ_distill·mean_{kept}(t − t')²
* KL between reconstructions: the paper leaves its distributions open; we read each output
  pixel as a Gaussian of one fixed variance σ², for which KL(N(x̂, σ²) ‖ N(x̂', σ²)) =
  (x̂ − x̂')²/(2σ²): a scaled MSE to the teacher's reconstruction (σ² = 1/2: plain MSE).
* L_δ (eq. 24) as written is a signed mean that can run to −∞; we square each stage's gap,
  (δ^(s/S) − mean keep)², as DynamicViT does.
* Token distillation on the tokens the student keeps, against the teacher's at the same
  positions.
* Train-inference consistency (our addition; ``topk_steps`` = 0 leaves the paper's recipe):
  after ``steps`` steps of Gumbel-softmax decisions, ``topk_steps`` more steps take
  Gumbel-top-k decisions (exactly the inference counts, noise annealed linearly from 1 to 0,
  so the last steps see inference's own top-k masks) on a fresh cosine schedule from
  ``topk_lr``. Independent per-token decisions show the decoder scattered masks, while
  inference's top-k masks cluster; before this phase, top-k at δ = 0.5 reconstructed worse
  than a random mask of the same size. In this phase the prediction modules also learn the
  cost of dropping each token from the reconstruction error of the tokens dropped
  (``lambda_rank``, :func:`drop_cost_ranking`).
The optional task-aware term (``task_weight`` > 0, off by default so that the paper's recipe is
reproducible) penalises the difference of per-cell grey dispersion and mean colour between the
reconstruction and the original, the two things the traversability estimator looks at.
The optional colour-cue term (``cue_weight`` > 0, our addition) aims at what the crossings
measured: a decoder that keeps a river's darkness but loses its blue turns water into
passable ground (a diagnostic on calibration maps, not a results file: the excess blue of the
water cells a 12 dB AWGN reconstruction at δ = 1 reads as open fell by a median 0.15, their
brightness rose by 0.01). Per cell it compares the three colour indices the estimator's cues
read (:func:`pathsc.traversability.estimator.colour_indices`), weighted by how strongly the
original carries a cue (1 − the cues' factor: 0 on open ground, 0.98 on water), so that it
acts on the cells the planner's obstacles come from, where the mean-squared loss spreads over
the open fields that fill most tiles. ``decoder_only`` fine-tunes the decoder alone from
``init_from``: on calibration maps, fine-tunes of encoder and decoder with this term lost
more obstacles at low δ than the shipped model (δ = 0.17: 89-92 % of them against 59 %), the
decoder-only one did not.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from pathsc.codecs.base import CHECKPOINT_DIR
from pathsc.codecs.checkpoints import load_modules, save_checkpoint
from pathsc.codecs.semantic import MAE_KEEP, architecture
from pathsc.codecs.symbols import normalise_and_quantise
from pathsc.codecs.vit import EncoderOutput, ModelConfig, SemanticDecoder, SemanticEncoder
from pathsc.config import SystemConfig
from pathsc.maps import generate_map, panchromatic
from pathsc.seeds import derive_seed
from pathsc.traversability.estimator import EstimatorParams, colour_factor, colour_indices
from pathsc_apps.experiments.map_sets import (
    TRAIN_SEED_BASE,
    TRAINING_REAL_MAPS,
    calibration_seed,
)
from pathsc_apps.experiments.train_config import TrainConfig

LOG = logging.getLogger(__name__)


class TileSampler:
    """Random 375 px windows from training maps (synthetic rural/urban, plus real NEON),
    rotated and flipped; optionally colour-jittered (``jitter``) and made one-band
    (``grey_share``), so that the codec meets the cameras and light it will be used with."""

    def __init__(
        self,
        maps: int,
        tile: int,
        seed: int,
        real_share: float,
        grey_share: float = 0.0,
        jitter: float = 0.0,
    ) -> None:
        if not 0.0 <= grey_share <= 1.0 or not 0.0 <= jitter < 1.0:
            raise ValueError(f"grey_share {grey_share} or jitter {jitter} outside its range")
        self.rng = np.random.default_rng(seed)
        # A stream of its own, so that the windows drawn do not depend on the augmentations.
        self.light_rng = np.random.default_rng([seed, 1])
        self.tile = tile
        self.grey_share, self.jitter = grey_share, jitter
        presets = ["rural", "urban", "rural"]
        self.images = [
            generate_map(TRAINING_MAP_SIZE, seed=TRAIN_SEED_BASE + i, preset=presets[i % 3]).image
            for i in tqdm(range(maps), desc="training maps", leave=False, disable=None)
        ]
        self.real: list[np.ndarray] = []
        if real_share > 0:
            try:
                from pathsc.maps.real import RealMapUnavailableError, real_map

                # Training split of the real imagery; every other NEON image is held out.
                self.real = [real_map(name, size=None).image for name in TRAINING_REAL_MAPS]
            except RealMapUnavailableError as error:
                LOG.warning("training without real tiles: %s", error)
        self.real_share = real_share if self.real else 0.0

    def batch(self, size: int) -> torch.Tensor:
        tiles = []
        for _ in range(size):
            pool = self.real if self.rng.random() < self.real_share else self.images
            image = pool[self.rng.integers(len(pool))]
            top = self.rng.integers(0, image.shape[0] - self.tile + 1)
            left = self.rng.integers(0, image.shape[1] - self.tile + 1)
            tile = image[top : top + self.tile, left : left + self.tile]
            tile = np.rot90(tile, self.rng.integers(4))
            if self.rng.random() < 0.5:
                tile = tile[:, ::-1]
            tile = np.ascontiguousarray(tile)
            if self.jitter > 0:
                tile = self.jittered(tile)
            if self.grey_share > 0 and self.light_rng.random() < self.grey_share:
                tile = panchromatic(tile)
            tiles.append(tile)
        return torch.from_numpy(np.stack(tiles)).permute(0, 3, 1, 2).float() / 255.0

    def jittered(self, tile: np.ndarray) -> np.ndarray:
        """Brightness, contrast (about the tile's mean) and saturation (about its grey),
        each scaled by a factor drawn from [1 - jitter, 1 + jitter]."""
        brightness, contrast, saturation = self.light_rng.uniform(
            1 - self.jitter, 1 + self.jitter, 3
        )
        pixels = tile.astype(np.float32) * brightness
        pixels = (pixels - pixels.mean()) * contrast + pixels.mean()
        grey = pixels @ np.array([0.299, 0.587, 0.114], np.float32)
        pixels = (pixels - grey[..., None]) * saturation + grey[..., None]
        return np.clip(pixels + 0.5, 0, 255).astype(np.uint8)


HELD_OUT_TILES = 8
# The side of the maps the tiles are cut from: the system's default map size.
TRAINING_MAP_SIZE = SystemConfig().map_size


@functools.lru_cache(maxsize=2)
def held_out_tiles(tile: int, count: int = HELD_OUT_TILES) -> torch.Tensor:
    """(count, 3, tile, tile) in [0, 1]: the first UAV's tile of calibration-seed maps (held
    out from training), rural and urban in turn, at the size the system flies.

    A whole map generated at the tile's size would be cheaper, but it packs a map's fields,
    rivers and roads into one tile at four times the density of anything a UAV photographs
    (the shipped Path-SC reads 3 dB lower on it), so its figures would not be the ones users
    get. Cached, since every trainer of a process measures on the same tiles."""
    presets = ("rural", "urban")
    images = [
        generate_map(TRAINING_MAP_SIZE, seed=calibration_seed(i), preset=presets[i % 2]).image[
            :tile, :tile
        ]
        for i in tqdm(range(count), desc="held-out tiles", leave=False, disable=None)
    ]
    return torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float() / 255.0


def simulate_channel(
    symbols: torch.Tensor, keep: torch.Tensor, snr_db: torch.Tensor, rayleigh: torch.Tensor
) -> torch.Tensor:
    """Differentiable twin of :func:`pathsc.channels.transmit` for training.

    (B, N, C) unit-power reals (pairs are complex symbols); per sample AWGN or Rayleigh block
    fading with MMSE equalisation, noise CN(0, N0), N0 = 10^(−SNR/10).
    """
    batch = symbols.shape[0]
    n0 = torch.pow(10.0, -snr_db / 10.0).to(symbols)  # (B,)
    pairs = symbols.view(batch, symbols.shape[1], -1, 2)
    noise = torch.randn_like(pairs) * torch.sqrt(n0 / 2.0)[:, None, None, None]
    h = torch.randn(batch, 2, device=symbols.device) * math.sqrt(0.5)
    h = torch.where(rayleigh[:, None], h, torch.tensor([1.0, 0.0], device=symbols.device))
    hr, hi = h[:, 0, None, None], h[:, 1, None, None]
    sr, si = pairs[..., 0], pairs[..., 1]
    yr = hr * sr - hi * si + noise[..., 0]
    yi = hr * si + hi * sr + noise[..., 1]
    gain = hr * hr + hi * hi
    denominator = torch.where(
        rayleigh[:, None, None], gain + n0[:, None, None], torch.ones_like(gain)
    )
    # MMSE: conj(h)·y / (|h|² + N0); for AWGN h = 1 and no equalisation is applied.
    er = (hr * yr + hi * yi) / denominator
    ei = (hr * yi - hi * yr) / denominator
    return torch.stack([er, ei], dim=-1).view_as(symbols) * keep[..., None]


def task_loss(reconstruction: torch.Tensor, original: torch.Tensor, cell: int = 10) -> torch.Tensor:
    """Differentiable proxy of the traversability difference: per-cell dispersion and colour."""

    def cells(images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        grey = images.mean(dim=1, keepdim=True)
        mean = F.avg_pool2d(grey, cell, ceil_mode=True)
        var = F.avg_pool2d(grey * grey, cell, ceil_mode=True) - mean * mean
        return var.clamp_min(1e-6).sqrt(), F.avg_pool2d(images, cell, ceil_mode=True)

    spread_a, colour_a = cells(reconstruction)
    spread_b, colour_b = cells(original)
    return F.l1_loss(spread_a, spread_b) + F.l1_loss(colour_a, colour_b)


def cue_loss(reconstruction: torch.Tensor, original: torch.Tensor, cell: int = 10) -> torch.Tensor:
    """The estimator's colour indices per (cell x cell) cell of (B, 3, H, W) images in [0, 1],
    as a mean absolute gap weighted by the cells' cue strength (module docstring)."""
    ours = F.avg_pool2d(reconstruction, cell, ceil_mode=True).permute(0, 2, 3, 1)  # (B, R, C, 3)
    theirs = F.avg_pool2d(original, cell, ceil_mode=True).permute(0, 2, 3, 1)
    # (B, R, C): 0 on open ground, up to 1 - water_tau on water. Of the original only: a lost
    # obstacle costs a route the prohibitive cost, a painted one a detour.
    weight = 1.0 - colour_factor(theirs, EstimatorParams())
    gap = sum(
        ((a - b).abs() for a, b in zip(colour_indices(ours), colour_indices(theirs), strict=True)),
        torch.zeros_like(weight),
    )
    return (weight * gap).sum() / weight.sum().clamp_min(1e-6)


def keep_ratio_loss(stage_keep: list[torch.Tensor], delta: torch.Tensor) -> torch.Tensor:
    """DynamicViT's ratio loss: stage s of S keeps δ^(s/S) of the tokens, (B,) δ per image."""
    stages = len(stage_keep)
    return (
        sum(
            (((delta ** ((s + 1) / stages)) - keep.mean(dim=1)).square().mean())
            for s, keep in enumerate(stage_keep)
        )
        / stages
    )


def distillation_loss(
    tokens: torch.Tensor, teacher_tokens: torch.Tensor, keep: torch.Tensor
) -> torch.Tensor:
    """Mean squared token distance to the teacher over the kept (B, N) tokens only."""
    kept = keep[..., None]
    return ((tokens - teacher_tokens).square() * kept).sum() / (
        kept.sum() * tokens.shape[-1]
    ).clamp_min(1.0)


def drop_cost_ranking(
    out: EncoderOutput, reconstruction: torch.Tensor, images: torch.Tensor, patch: int
) -> torch.Tensor:
    """Teach each prediction module which tokens are costly to drop.

    The straight-through gradient of a hard decision is a weak, first-order signal of what
    keeping a token is worth; trained on it alone our predictors learnt to keep bright tokens
    and dropped whole lakes. The reconstruction error of a token that was dropped is the
    direct measure of what dropping it cost (as in hard-patch mining for MAE). Over the
    dropped tokens a stage chose among, the target distribution is their error share
    e_i / Σ e_j and the prediction the softmax of their keep-minus-drop logits; the loss is
    the cross-entropy between them, so the costliest dropped tokens rise in the ranking.
    """
    error = (reconstruction.detach() - images).square().mean(dim=1, keepdim=True)
    error = F.avg_pool2d(error, patch).flatten(1)  # (B, N) per-token MSE
    dropped = out.keep.detach() < 0.5
    losses = []
    for scores, candidates in out.stage_scores:
        pool = dropped & (candidates.detach() > 0.5)
        if not pool.any():
            continue
        target = torch.where(pool, error, torch.zeros_like(error))
        target = target / target.sum(dim=1, keepdim=True).clamp_min(1e-12)
        # A finite fill: a row with nothing dropped (δ ≈ 1) must not produce NaN gradients.
        log_q = scores.masked_fill(~pool, -1e4).log_softmax(dim=1)
        rows = pool.any(dim=1)
        cross = -(target * log_q).sum(dim=1)
        losses.append(cross[rows].mean())
    return torch.stack(losses).mean() if losses else images.new_zeros(())


class Trainer:
    def __init__(
        self, config: TrainConfig, run_dir: Path, teacher_checkpoint: Path | None = None
    ) -> None:
        self.config = config
        self.run_dir = run_dir
        torch.manual_seed(config.seed)
        self.model_config: ModelConfig = architecture(config.codec)
        self.encoder = SemanticEncoder(self.model_config).to(config.device)
        self.decoder = SemanticDecoder(self.model_config).to(config.device)
        self.teacher: tuple[SemanticEncoder, SemanticDecoder] | None = None
        if config.codec in ("path_sc", "mae_sc"):
            self._init_from_teacher(teacher_checkpoint or CHECKPOINT_DIR / "deit_sc.pt")
        if config.init_from:
            # A fine-tune: the weights of a trained checkpoint of this codec (the teacher, if
            # any, stays the one loaded above).
            load_modules(
                Path(config.init_from),
                {"encoder": self.encoder, "decoder": self.decoder},
                self.model_config,
            )
        if config.decoder_only:
            self.encoder.requires_grad_(False)
        parameters = [
            p for p in [*self.encoder.parameters(), *self.decoder.parameters()] if p.requires_grad
        ]
        self.optimiser = torch.optim.AdamW(
            parameters, lr=config.lr, weight_decay=config.weight_decay
        )
        self.step = 0
        self.wall_s = 0.0  # training time over all sessions, resumptions included
        self.history: list[dict] = []
        self.checkpoints: list[dict] = []  # per saved state: step, wall time, held-out PSNR
        self.rng = torch.Generator().manual_seed(config.seed + 1)
        self._held_out: torch.Tensor | None = None

    def _init_from_teacher(self, path: Path) -> None:
        teacher_config = architecture("deit_sc")
        encoder, decoder = SemanticEncoder(teacher_config), SemanticDecoder(teacher_config)
        load_modules(path, {"encoder": encoder, "decoder": decoder}, teacher_config)
        # The student shares every weight but the prediction modules.
        missing = self.encoder.load_state_dict(encoder.state_dict(), strict=False)
        assert all(key.startswith("predictors.") for key in missing.missing_keys), missing
        self.decoder.load_state_dict(decoder.state_dict())
        if self.config.codec == "path_sc":
            self.teacher = (
                encoder.eval().to(self.config.device),
                decoder.eval().to(self.config.device),
            )
            for p in list(encoder.parameters()) + list(decoder.parameters()):
                p.requires_grad_(False)

    def loss(self, images: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """Eq. (23)-(24): reconstruction, then (with a teacher) KL, keep ratio and
        distillation, the drop-cost ranking in the top-k phase, and the optional task term."""
        c = self.config
        snr, rayleigh, delta = self._channel_conditions(images.shape[0])
        topk_progress = self.topk_progress()
        out = self.encoder.forward_train(
            images,
            delta,
            random_keep=MAE_KEEP if c.codec == "mae_sc" else None,
            exact_count=topk_progress is not None,
            # A frozen encoder sends inference's own masks; a trained one anneals its noise.
            noise=0.0 if c.decoder_only else 1.0 - (topk_progress or 0.0),
        )
        sent = normalise_and_quantise(out.symbols, out.keep, straight_through=True)
        reconstruction = self.decoder(simulate_channel(sent, out.keep, snr, rayleigh), out.keep)
        terms = {"mse": (1.0, F.mse_loss(reconstruction, images))}
        if self.teacher is not None:
            teacher_out, teacher_reconstruction = self._teacher(images, delta, snr, rayleigh)
            terms["kl"] = (c.lambda_kl, F.mse_loss(reconstruction, teacher_reconstruction))
            terms["ratio"] = (c.lambda_delta, keep_ratio_loss(out.stage_keep, delta))
            terms["distill"] = (
                c.lambda_distill,
                distillation_loss(out.tokens, teacher_out.tokens, out.keep),
            )
            if topk_progress is not None and c.lambda_rank > 0:
                rank = drop_cost_ranking(out, reconstruction, images, self.model_config.patch)
                terms["rank"] = (c.lambda_rank, rank)
        if c.task_weight > 0:
            terms["task"] = (c.task_weight, task_loss(reconstruction, images))
        if c.cue_weight > 0:
            terms["cue"] = (c.cue_weight, cue_loss(reconstruction, images))
        total = sum((weight * value for weight, value in terms.values()), torch.zeros(()))
        parts = {name: value.item() for name, (_, value) in terms.items()}
        if self.teacher is not None:
            parts.update(keep=out.keep.mean().item(), delta=delta.mean().item())
        parts["loss"] = total.item()
        return total, parts

    def _channel_conditions(self, batch: int) -> tuple[torch.Tensor, ...]:
        """Per image: an SNR, AWGN or Rayleigh, and a target keep ratio δ."""
        c = self.config
        snr = c.snr_low + (c.snr_high - c.snr_low) * torch.rand(batch, generator=self.rng)
        rayleigh = torch.rand(batch, generator=self.rng) < 0.5
        delta = c.delta_low + (1.0 - c.delta_low) * torch.rand(batch, generator=self.rng)
        return tuple(t.to(c.device) for t in (snr, rayleigh, delta))

    @torch.no_grad()
    def _teacher(
        self, images: torch.Tensor, delta: torch.Tensor, snr: torch.Tensor, rayleigh: torch.Tensor
    ) -> tuple[EncoderOutput, torch.Tensor]:
        """The teacher's encoder output and reconstruction over the same channel."""
        assert self.teacher is not None
        encoder, decoder = self.teacher
        out = encoder.forward_train(images, delta)
        sent = normalise_and_quantise(out.symbols, out.keep)
        return out, decoder(simulate_channel(sent, out.keep, snr, rayleigh), out.keep)

    def topk_progress(self) -> float | None:
        """Share of the Gumbel-top-k phase done, None before it (and for other codecs)."""
        c = self.config
        if c.codec != "path_sc" or c.topk_steps <= 0 or self.step < c.steps:
            return None
        return (self.step - c.steps) / c.topk_steps

    def learning_rate(self) -> float:
        topk_progress = self.topk_progress()
        if topk_progress is not None:
            return self.config.topk_lr * 0.5 * (1 + math.cos(math.pi * topk_progress))
        warmup = max(1, self.config.steps // 20)
        if self.step < warmup:
            return self.config.lr * (self.step + 1) / warmup
        progress = (self.step - warmup) / max(1, self.config.steps - warmup)
        return self.config.lr * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))

    def train_step(self, images: torch.Tensor) -> dict:
        self.encoder.train(not self.config.decoder_only)
        self.decoder.train()
        for group in self.optimiser.param_groups:
            group["lr"] = self.learning_rate()
        loss, parts = self.loss(images)
        self.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(
            list(self.encoder.parameters()) + list(self.decoder.parameters()), 1.0
        )
        self.optimiser.step()
        self.step += 1
        return parts

    # -- held-out figures per checkpoint ----------------------------------------------

    @torch.no_grad()
    def held_out_psnr(self) -> dict[str, float]:
        """PSNR (dB) over held-out tiles (calibration-seed maps, never trained on) through
        12 dB AWGN, at each keep ratio the codec is used at; drawn from its own seeded stream
        so that measuring leaves the training's random streams where they were."""
        if self._held_out is None:
            self._held_out = held_out_tiles(self.model_config.tile).to(self.config.device)
        images = self._held_out
        batch = images.shape[0]
        keeps = {"path_sc": (0.25, 0.5, 1.0), "mae_sc": (MAE_KEEP,)}.get(self.config.codec, (1.0,))
        self.encoder.eval()
        self.decoder.eval()
        figures = {}
        with torch.random.fork_rng(devices=[]):
            for keep in keeps:
                torch.manual_seed(derive_seed("held-out-psnr", self.config.codec, keep))
                delta = torch.full((batch,), keep, device=images.device)
                out = self.encoder.forward_train(
                    images,
                    delta,
                    random_keep=MAE_KEEP if self.config.codec == "mae_sc" else None,
                    exact_count=True,
                    noise=0.0,
                )
                sent = normalise_and_quantise(out.symbols, out.keep)
                snr = torch.full((batch,), 12.0, device=images.device)
                rayleigh = torch.zeros(batch, dtype=torch.bool, device=images.device)
                received = simulate_channel(sent, out.keep, snr, rayleigh)  # AWGN
                reconstruction = self.decoder(received, out.keep).clamp(0.0, 1.0)
                mse = F.mse_loss(reconstruction, images).item()
                figures[f"{keep:g}"] = 10.0 * math.log10(1.0 / max(mse, 1e-12))
        return figures

    def record_checkpoint(self) -> None:
        self.checkpoints.append(
            {
                "step": self.step,
                "wall_s": round(self.wall_s, 1),
                "held_out_psnr_db": self.held_out_psnr(),
            }
        )

    # -- persistence -------------------------------------------------------------------

    @property
    def state_path(self) -> Path:
        return self.run_dir / f"{self.config.codec}-state.pt"

    def save_state(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        torch.save(
            {
                "step": self.step,
                "encoder": self.encoder.state_dict(),
                "decoder": self.decoder.state_dict(),
                "optimiser": self.optimiser.state_dict(),
                "history": self.history,
                "checkpoints": self.checkpoints,
                "rng": self.rng.get_state(),
                "wall_s": self.wall_s,
                "config": asdict(self.config),
            },
            self.state_path,
        )

    def resume(self) -> bool:
        if not self.state_path.exists():
            return False
        state = torch.load(self.state_path, map_location=self.config.device, weights_only=False)
        if state["config"]["codec"] != self.config.codec:
            raise ValueError(f"{self.state_path} belongs to another codec")
        self.encoder.load_state_dict(state["encoder"])
        self.decoder.load_state_dict(state["decoder"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.history, self.step = state["history"], state["step"]
        self.checkpoints = state.get("checkpoints", [])
        self.wall_s = state.get("wall_s", 0.0)
        self.rng.set_state(state["rng"])
        return True

    def export(self, path: Path, wall_s: float, hardware: str) -> None:
        metadata = {
            "codec": self.config.codec,
            "steps": self.step,
            "wall_s": round(wall_s, 1),
            "hardware": hardware,
            "train_config": asdict(self.config),
            "final_loss": self.history[-1] if self.history else None,
            "checkpoints": self.checkpoints,
        }
        save_checkpoint(
            path, self.model_config, {"encoder": self.encoder, "decoder": self.decoder}, metadata
        )


def run_training(
    config: TrainConfig,
    run_dir: Path,
    output: Path,
    teacher_checkpoint: Path | None = None,
    progress: bool = True,
) -> dict:
    """Train (resuming from ``run_dir`` when possible), export fp16 to ``output``."""
    trainer = Trainer(config, run_dir, teacher_checkpoint)
    resumed = trainer.resume()
    sampler = TileSampler(
        config.maps,
        trainer.model_config.tile,
        config.seed + trainer.step,
        config.real_share,
        config.grey_share,
        config.jitter,
    )
    start = time.perf_counter()
    spent_before = trainer.wall_s
    bar = tqdm(
        total=config.total_steps,
        initial=trainer.step,
        desc=f"train {config.codec}",
        disable=None if progress else True,  # None: tqdm draws on a terminal only
        dynamic_ncols=True,
    )
    while trainer.step < config.total_steps:
        parts = trainer.train_step(sampler.batch(config.batch).to(config.device))
        trainer.history.append({"step": trainer.step, **parts})
        bar.set_postfix({k: f"{v:.4f}" for k, v in parts.items() if k in ("loss", "mse", "keep")})
        bar.update(1)
        trainer.wall_s = spent_before + time.perf_counter() - start
        if trainer.step % config.checkpoint_every == 0 or trainer.step == config.total_steps:
            trainer.record_checkpoint()
            trainer.save_state()
    bar.close()
    wall = trainer.wall_s
    hardware = (
        torch.cuda.get_device_name()
        if config.device.startswith("cuda")
        else f"CPU, {torch.get_num_threads()} threads"
    )
    trainer.export(output, wall, hardware)
    summary = {
        "codec": config.codec,
        "steps": trainer.step,
        "resumed": resumed,
        "wall_s": wall,
        "first": trainer.history[0] if trainer.history else None,
        "last": trainer.history[-1] if trainer.history else None,
    }
    (run_dir / f"{config.codec}-summary.json").write_text(json.dumps(summary, indent=2))
    return summary
