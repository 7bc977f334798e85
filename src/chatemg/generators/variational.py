"""The variational regression alternative (docs/method.md section 4, the paper's footnote).

The same two-branch backbone as ChatEMG (both branches, the head's latent layer), but instead
of logits over the 1000 values the head predicts a mean and a log-variance of the next value of
channel 0 in normalised units ``u = v / 999 * 2 - 1``. The self branch keeps its own token
embedding: there is no LM head to tie it to.

Training (``forward(idx, targets)``, the contract :class:`~chatemg.generators.networks.training.
GeneratorModule` uses) draws ``z = mu + exp(logvar / 2) * eps`` (the reparameterisation trick)
and minimises ``reconstruction + kl_weight * KL``: the mean squared error between ``z`` and the
normalised target, plus ``KL(N(mu, sigma^2) || N(0, 1))``, both averaged over all B * T steps.

The KL weight is the ablation the paper points at, and this objective shows why it is hard to
balance. Per step its expectation is ``(mu - y)^2 + sigma^2 + w / 2 (mu^2 + sigma^2 - log
sigma^2 - 1)``, minimised at ``sigma^2 = w / (w + 2)`` and ``mu = 2 E[y] / (2 + w)``, whatever
the data: the predicted spread is set by ``kl_weight`` alone, not learned from the data's
uncertainty. A small weight drives sigma to 0 (deterministic regression to the conditional mean,
samples without variety); a large one pulls mu to 0 and sigma to 1, i.e. samples to the prior
(the whole range, mid-scale on average).

Sampling draws from the predicted Gaussian (variance scaled by ``temperature``: the Gaussian
analogue of a softmax temperature, ``N(mu, sigma^2)^(1 / T)`` is ``N(mu, T sigma^2)``), maps
back to ``0..999``, rounds and clips: a :class:`GaussianDraw`, which the one sampler
(:func:`~chatemg.generators.decoding.sampling.sample`, cached or the reference) takes in place of
ChatEMG's categorical draw. :class:`VariationalGenerator` puts the model behind the
benchmark's generator interface.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from chatemg.generators.chatemg import TwoBranchGenerator
from chatemg.generators.decoding.engines import CompileMode
from chatemg.generators.decoding.sampling import Draw
from chatemg.generators.networks.model import ChatEMGConfig, TwoBranchBackbone, preset
from chatemg.generators.networks.recipe import TrainConfig


@dataclass(frozen=True)
class VariationalConfig(ChatEMGConfig):
    """A ChatEMG configuration plus the weight of the KL term (see the module doc)."""

    kl_weight: float = 0.01  # optimum sigma = sqrt(w / (w + 2)) ~ 0.07 normalised ~ 35 values

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.kl_weight >= 0:
            raise ValueError(f"kl_weight must be >= 0, got {self.kl_weight}")
        if self.step_prior:
            raise ValueError("step_prior biases ChatEMG's value logits; the variational has none")


def variational_preset(name: str, **overrides: Any) -> VariationalConfig:
    """ChatEMG's preset ``name`` (:data:`~chatemg.generators.networks.model.PRESETS`) as a
    variational configuration, with fields (``kl_weight`` among them) optionally overridden."""
    return VariationalConfig(**{**asdict(preset(name)), **overrides})


def to_unit(tokens: torch.Tensor, value_max: int) -> torch.Tensor:
    """Tokens ``0..value_max`` -> normalised units in ``[-1, 1]``: ``v / value_max * 2 - 1``."""
    return tokens / value_max * 2 - 1


def to_tokens(units: torch.Tensor, value_max: int) -> torch.Tensor:
    """Normalised units -> tokens: back to ``0..value_max``, rounded, clipped, int64."""
    return ((units + 1) / 2 * value_max).round().clamp(0, value_max).long()


class VariationalEMG(TwoBranchBackbone):
    """Mean and log-variance (normalised units) of the next channel-0 value at every step."""

    config: VariationalConfig

    def _make_readout(self) -> None:
        self.gauss_head = nn.Linear(self.config.n_embd, 2)  # (mu, logvar); wte stays untied

    def readout(
        self, latent: torch.Tensor, current: torch.Tensor, previous: torch.Tensor
    ) -> torch.Tensor:
        del current, previous  # the Gaussian is predicted from the latent alone
        return self.gauss_head(latent)

    @property
    def n_outputs(self) -> int:
        return 2

    @property
    def value_max(self) -> int:
        return self.config.vocab_size - 1

    def forward(
        self, idx: torch.Tensor, targets: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(mu, logvar)`` as (B, T, 2) at every step; with ``targets`` (B, T) tokens also
        ``reconstruction + kl_weight * KL`` (:meth:`loss_terms`, noise from torch's RNG)."""
        output = self.gauss_head(self.head(self.features(idx)))  # (B, T, 2)
        if targets is None:
            return output, None
        reconstruction, kl = self.loss_terms(output, targets)
        return output, reconstruction + self.config.kl_weight * kl

    def loss_terms(
        self, output: torch.Tensor, targets: torch.Tensor, eps: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reconstruction and KL terms, each averaged over all B * T steps.

        ``z = mu + exp(logvar / 2) * eps`` with ``eps`` standard normal (drawn here when not
        given); reconstruction is the mean squared error between ``z`` and the normalised
        targets; KL is ``KL(N(mu, sigma^2) || N(0, 1)) = (mu^2 + sigma^2 - logvar - 1) / 2``.
        """
        mu, logvar = output.unbind(dim=-1)  # (B, T) each
        if eps is None:
            eps = torch.randn_like(mu)
        z = mu + torch.exp(0.5 * logvar) * eps
        reconstruction = F.mse_loss(z, to_unit(targets, self.value_max).to(z.dtype))
        kl = 0.5 * (mu.square() + logvar.exp() - logvar - 1).mean()
        return reconstruction, kl

    def next_params(self, idx: torch.Tensor) -> torch.Tensor:
        """``(mu, logvar)`` (B, 2) at the last step only."""
        return self.next_output(idx)


@dataclass(frozen=True)
class GaussianDraw(Draw):
    """Token from ``(mu, logvar)``: ``mu + sqrt(temperature) * sigma * eps``, back to tokens.

    ``temperature`` scales the variance (0: the rounded mean, deterministic). One standard
    normal per (sample, new step, channel), drawn up front like
    :class:`~chatemg.generators.decoding.sampling.CategoricalDraw`'s uniforms. ``value_max``: the
    model's (:attr:`VariationalEMG.value_max`).
    """

    temperature: float = 1.0
    value_max: int = 999

    def __post_init__(self) -> None:
        if not self.temperature >= 0:
            raise ValueError(f"temperature must be >= 0, got {self.temperature}")

    def random(
        self, shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device
    ) -> torch.Tensor:
        return torch.randn(shape, generator=generator, device=device)  # standard normals

    def __call__(self, outputs: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        mu, logvar = outputs.unbind(dim=-1)  # (R,) each
        std = torch.exp(0.5 * logvar) * math.sqrt(self.temperature)
        return to_tokens(mu + std * noise.to(mu.dtype), self.value_max)


@dataclass
class VariationalGenerator(TwoBranchGenerator):
    """One intent's variational regression model with its training and sampling settings.

    Its context length and training result are :class:`TwoBranchGenerator`'s; it answers no
    :meth:`~chatemg.generators.interface.IntentGenerator.nll` (None): a Gaussian density of
    continuous values is not comparable with a likelihood of the envelope's integers.
    """

    model: VariationalConfig = field(default_factory=lambda: variational_preset("chatemg"))
    train: TrainConfig = field(default_factory=TrainConfig)
    temperature: float = 1.0
    max_batch: int | None = None
    max_cache_bytes: int = 1 << 30
    compile: CompileMode = "off"  # the decoding step: see sampling.sample
    completions_per_prompt: int = 16
    device: str = "cpu"

    def _build(self) -> VariationalEMG:
        return VariationalEMG(self.model)

    def sampling_settings(self) -> dict[str, Any]:
        return {"temperature": self.temperature}

    def _draw(self) -> GaussianDraw:
        return GaussianDraw(self.temperature, self.network.value_max)
