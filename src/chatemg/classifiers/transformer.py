"""The transformer intent classifier: one 4-head attention block and a 3-layer MLP (paper).

Read top to bottom: attention, block, network, training loop, the classifier.

- input ``(B, L, 8)`` rescaled to ``[-1, 1]`` -> ``Linear(8, d_model)`` + a learned position
  embedding (one row per step of the training windows' length ``L``);
- one pre-LayerNorm transformer block: 4-head self-attention over all steps (not causal: the
  whole window is seen at once) and a GELU feed-forward layer, each with a residual;
- a final LayerNorm, the mean over time, then a 3-layer MLP to 3 logits.

Attention uses ``F.scaled_dot_product_attention`` without attention dropout (on CPU attention
dropout forces the slow math path); dropout sits on the residual branches and in the MLP.
Heads narrower than :data:`MIN_HEAD_WIDTH` are zero-padded to it for the kernel
(:func:`attend_padded`): the same attention, faster.

Training (Lightning, like the generators'): AdamW with weight decay on >= 2-D weights only,
cross-entropy, gradient clipping, early stopping on the loss of a validation split taken from
the classifier's *own* training data (never from a query set), only the best checkpoint kept
(in a temporary folder) and restored. The split is stratified and seeded; by default each
intent's validation windows are one contiguous run of its windows in the order given
(``val_split="blocks"``): windows cut with a small stride overlap their neighbours by most of
their steps, so a random split would validate on near-copies of training windows and stop
late; a contiguous run shares steps with training windows only at its two ends.
``val_split="random"`` is the plain stratified random split.

*Fine-tune* for the transformer is ordinary fine-tuning: ``adapt`` restores the pre-trained
weights and continues training all of them on the support windows with ``adapt_lr`` (lower than
``lr``), its own validation split of the support set and its own early stopping.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from typing import Any, Literal

import lightning as L
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F
from torch.utils.data import DataLoader, Dataset

from chatemg.classifiers.base import N_CLASSES, IntentClassifier
from chatemg.lightning_support import early_stopping_trainer, quiet_lightning
from chatemg.recording import N_CHANNELS, VALUE_MAX

#: The head width the fused attention kernel is given at least. PyTorch's CPU flash kernel
#: runs forward and backward faster on heads of 16 numbers than of 8 (the default d_model 32 /
#: 4 heads), and attention is most of a training step at that width: benchmarks/kernels.md
#: (the kernel alone) and benchmarks/session.md (whole trainings) have the measurements.
MIN_HEAD_WIDTH = 16


def attend_padded(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, width: int = MIN_HEAD_WIDTH
) -> torch.Tensor:
    """``softmax(q k^T / sqrt(hs)) v`` for ``q``, ``k``, ``v`` (B, nh, T, hs), computed on
    heads zero-padded to ``width`` numbers where they are narrower: a padded dimension adds
    an exact zero to every score and gives an output column of zeros, which is cut off
    again, so only the kernel's order of summation differs from attention on the narrow
    heads (~1e-6)."""
    hs = q.size(-1)
    if hs >= width:
        return F.scaled_dot_product_attention(q, k, v, dropout_p=0.0)
    q, k, v = (F.pad(t, (0, width - hs)) for t in (q, k, v))
    y = F.scaled_dot_product_attention(q, k, v, dropout_p=0.0, scale=hs**-0.5)
    return y[..., :hs]


class SelfAttention(nn.Module):
    """Multi-head self-attention over every step of the window (no causal mask)."""

    def __init__(
        self, d_model: int, n_heads: int, dropout: float, min_head_width: int = MIN_HEAD_WIDTH
    ) -> None:
        super().__init__()
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)
        self.dropout = nn.Dropout(dropout)
        self.n_heads, self.min_head_width = n_heads, min_head_width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, T, C = x.size()
        q, k, v = self.qkv(x).split(C, dim=2)
        q = q.view(B, T, self.n_heads, C // self.n_heads).transpose(1, 2)  # (B, nh, T, hs)
        k = k.view(B, T, self.n_heads, C // self.n_heads).transpose(1, 2)  # (B, nh, T, hs)
        v = v.view(B, T, self.n_heads, C // self.n_heads).transpose(1, 2)  # (B, nh, T, hs)
        y = attend_padded(q, k, v, self.min_head_width)  # (B, nh, T, hs)
        y = y.transpose(1, 2).contiguous().view(B, T, C)  # heads side by side again
        return self.dropout(self.proj(y))


class Block(nn.Module):
    """Pre-LayerNorm transformer block: ``x + attn(ln(x))``, then ``x + ffn(ln(x))``."""

    def __init__(
        self,
        d_model: int,
        n_heads: int,
        ffn_hidden: int,
        dropout: float,
        min_head_width: int = MIN_HEAD_WIDTH,
    ) -> None:
        super().__init__()
        self.ln_1 = nn.LayerNorm(d_model)
        self.attn = SelfAttention(d_model, n_heads, dropout, min_head_width)
        self.ln_2 = nn.LayerNorm(d_model)
        self.ffn = nn.Sequential(
            nn.Linear(d_model, ffn_hidden),
            nn.GELU(),
            nn.Linear(ffn_hidden, d_model),
            nn.Dropout(dropout),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln_1(x))
        return x + self.ffn(self.ln_2(x))


class IntentTransformer(nn.Module):
    """Scaled windows ``(B, L, 8)`` -> intent logits ``(B, 3)``."""

    def __init__(
        self,
        length: int,
        d_model: int,
        n_heads: int,
        ffn_hidden: int,
        mlp_hidden: int,
        dropout: float,
        min_head_width: int = MIN_HEAD_WIDTH,
    ) -> None:
        super().__init__()
        self.embed = nn.Linear(N_CHANNELS, d_model)
        self.position = nn.Parameter(torch.randn(length, d_model) * 0.02)
        self.drop = nn.Dropout(dropout)
        self.block = Block(d_model, n_heads, ffn_hidden, dropout, min_head_width)
        self.ln_f = nn.LayerNorm(d_model)
        self.head = nn.Sequential(  # the paper's 3-layer MLP
            nn.Linear(d_model, mlp_hidden),
            nn.GELU(),
            nn.Dropout(dropout),
            nn.Linear(mlp_hidden, mlp_hidden),
            nn.GELU(),
            nn.Dropout(dropout),
            nn.Linear(mlp_hidden, N_CLASSES),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.drop(self.embed(x) + self.position)  # (B, L, d)
        h = self.ln_f(self.block(h))  # (B, L, d)
        return self.head(h.mean(dim=1))  # (B, 3)

    def param_groups(self, weight_decay: float) -> list[dict[str, Any]]:
        """Weight decay on >= 2-D weights (matrices, position table) only, as nanoGPT."""
        params = [p for p in self.parameters() if p.requires_grad]
        return [
            {"params": [p for p in params if p.dim() >= 2], "weight_decay": weight_decay},
            {"params": [p for p in params if p.dim() < 2], "weight_decay": 0.0},
        ]


def scale_tensor(x: torch.Tensor) -> torch.Tensor:
    """:func:`chatemg.classifiers.base.scale_to_unit` for tensors (float32)."""
    return x.to(torch.float32) / VALUE_MAX * 2 - 1


# ---- training ----------------------------------------------------------------------------------
def validation_split(
    y: np.ndarray, fraction: float, seed: int, mode: Literal["blocks", "random"] = "blocks"
) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(train, val)`` of one training set, stratified by intent and seeded.

    Each intent with at least two windows gives ``round(fraction * n)`` of them (at least one,
    never all) to validation: one contiguous run in the given order at a seeded offset
    (``"blocks"``, see module doc) or a seeded random choice (``"random"``). Intents with one
    window, and everything when ``fraction`` is 0, stay in training.
    """
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"validation fraction must lie in [0, 1), got {fraction}")
    if mode not in ("blocks", "random"):
        raise ValueError(f"validation split must be 'blocks' or 'random', got {mode!r}")
    rng = np.random.default_rng(seed)
    val = []
    for k in np.unique(y):
        members = np.flatnonzero(y == k)
        n = members.size
        if fraction == 0 or n < 2:
            continue
        n_val = min(n - 1, max(1, round(fraction * n)))
        if mode == "blocks":
            start = int(rng.integers(0, n - n_val + 1))
            val.append(members[start : start + n_val])
        else:
            val.append(np.sort(rng.choice(members, n_val, replace=False)))
    val_index = np.sort(np.concatenate(val)) if val else np.zeros(0, dtype=np.int64)
    return np.setdiff1d(np.arange(y.size), val_index), val_index


class WindowSet(Dataset):
    """Windows and labels as tensors, fetched a batch at a time (one gather per batch)."""

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.x = torch.from_numpy(np.ascontiguousarray(x))
        self.y = torch.from_numpy(np.asarray(y, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.y.numel())

    def __getitems__(self, indices: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        index = torch.as_tensor(indices)
        return self.x[index], self.y[index]

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self.x[index], self.y[index]


def _identity_collate(batch: Any) -> Any:
    return batch


class ClassifierModule(L.LightningModule):
    """Cross-entropy training of an :class:`IntentTransformer` on raw envelope windows."""

    def __init__(
        self, network: IntentTransformer, lr: float, weight_decay: float, betas: tuple
    ) -> None:
        super().__init__()
        self.network, self.lr, self.weight_decay, self.betas = network, lr, weight_decay, betas

    def _loss(self, batch: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        x, y = batch
        return F.cross_entropy(self.network(scale_tensor(x)), y)

    def training_step(self, batch: tuple[torch.Tensor, torch.Tensor], _: int) -> torch.Tensor:
        loss = self._loss(batch)
        self.log("train_loss", loss, prog_bar=True, batch_size=len(batch[1]))
        return loss

    def validation_step(self, batch: tuple[torch.Tensor, torch.Tensor], _: int) -> None:
        loss = self._loss(batch)
        self.log("val_loss", loss, prog_bar=True, batch_size=len(batch[1]))

    def configure_optimizers(self) -> torch.optim.Optimizer:
        groups = self.network.param_groups(self.weight_decay)
        return torch.optim.AdamW(groups, lr=self.lr, betas=self.betas)


@dataclass(frozen=True)
class FitResult:
    """What one training run (``fit``, ``pretrain`` or ``adapt``) leaves."""

    best_val_loss: float | None
    val_losses: tuple[float, ...]
    epochs: int
    n_train: int
    n_val: int


# ---- the classifier ----------------------------------------------------------------------------
@dataclass
class TransformerClassifier(IntentClassifier):
    """The paper's transformer classifier behind the sklearn-style interface.

    Defaults are sized for a CPU (d_model 32: ~24k parameters for 256-step windows); the
    position embedding takes the length of the training windows, so windows of any length
    work, but predictions need windows of that length. ``max_epochs``/``patience`` bound
    ``fit`` and ``pretrain``, ``adapt_max_epochs``/``adapt_patience`` bound ``adapt``.
    ``val_fraction=0`` trains without validation for all the epochs and keeps the last weights.
    """

    d_model: int = 32
    n_heads: int = 4
    ffn_hidden: int = 64
    mlp_hidden: int = 64
    dropout: float = 0.1
    lr: float = 1e-3
    adapt_lr: float = 3e-4
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.99)
    grad_clip: float = 1.0
    batch_size: int = 64
    max_epochs: int = 100
    patience: int = 5
    adapt_max_epochs: int = 50
    adapt_patience: int = 5
    val_fraction: float = 0.2
    val_split: Literal["blocks", "random"] = "blocks"
    predict_batch_size: int = 1024
    accelerator: str = "cpu"
    devices: int | str = 1
    precision: str = "32-true"
    deterministic: bool = True
    progress_bar: bool = False
    seed: int = 0
    min_head_width: int = MIN_HEAD_WIDTH  # how attention runs, not what it computes (0: as is)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model {self.d_model} must be a multiple of n_heads {self.n_heads}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must lie in [0, 1), got {self.val_fraction}")
        self.network_: IntentTransformer | None = None
        self.result_: FitResult | None = None
        self._pretrained_state: dict[str, torch.Tensor] | None = None

    def _new_network(self, length: int) -> IntentTransformer:
        torch.manual_seed(self.seed)  # the initial weights are part of what the seed fixes
        return IntentTransformer(
            length, self.d_model, self.n_heads, self.ffn_hidden, self.mlp_hidden, self.dropout,
            self.min_head_width,
        )  # fmt: skip

    def _fit(self, x: np.ndarray, y: np.ndarray) -> None:
        self._pretrained_state = None
        network = self._new_network(x.shape[1])
        self.result_ = self._train(network, x, y, self.lr, self.max_epochs, self.patience)
        self.network_ = network

    def _pretrain(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> None:
        self._fit(x, y)  # one model over all recordings: groups play no part
        self._pretrained_state = {
            k: v.detach().cpu().clone() for k, v in self.network_.state_dict().items()
        }

    def _adapt(self, x: np.ndarray, y: np.ndarray) -> None:
        network = self._new_network(x.shape[1])
        network.load_state_dict(self._pretrained_state)
        self.result_ = self._train(
            network, x, y, self.adapt_lr, self.adapt_max_epochs, self.adapt_patience
        )
        self.network_ = network

    def network_arrays(self) -> dict[str, np.ndarray]:
        """The trained network's weights as named arrays (a bundle stores them without pickle)."""
        return {k: v.detach().cpu().numpy() for k, v in self.network_.state_dict().items()}

    def load_network_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Rebuild the network from :meth:`network_arrays` (its length is the position table's)."""
        network = IntentTransformer(
            arrays["position"].shape[0], self.d_model, self.n_heads, self.ffn_hidden,
            self.mlp_hidden, self.dropout, self.min_head_width,
        )  # fmt: skip
        network.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in arrays.items()})
        self.network_ = network.eval()

    @torch.no_grad()
    def _predict_proba(self, x: np.ndarray) -> np.ndarray:
        network = self.network_.eval()
        device = next(network.parameters()).device
        out = []
        for start in range(0, len(x), self.predict_batch_size):
            batch = torch.from_numpy(
                np.ascontiguousarray(x[start : start + self.predict_batch_size])
            )
            logits = network(scale_tensor(batch.to(device)))
            out.append(torch.softmax(logits.float(), dim=1).cpu().numpy())
        return np.concatenate(out).astype(np.float64)

    def _train(
        self,
        network: IntentTransformer,
        x: np.ndarray,
        y: np.ndarray,
        lr: float,
        max_epochs: int,
        patience: int,
    ) -> FitResult:
        """Train ``network`` in place; it ends holding the best validation weights."""
        train_index, val_index = validation_split(y, self.val_fraction, self.seed, self.val_split)
        x = x if np.issubdtype(x.dtype, np.floating) else x.astype(np.int16)
        train_set, val_set = WindowSet(x[train_index], y[train_index]), None
        train_loader = DataLoader(
            train_set,
            batch_size=self.batch_size,
            shuffle=True,
            collate_fn=_identity_collate,
            generator=torch.Generator().manual_seed(self.seed),
        )
        val_loader = None
        if val_index.size:
            val_set = WindowSet(x[val_index], y[val_index])
            val_loader = DataLoader(
                val_set, batch_size=self.predict_batch_size, collate_fn=_identity_collate
            )
        module = ClassifierModule(network, lr, self.weight_decay, self.betas)
        with quiet_lightning(), tempfile.TemporaryDirectory() as tmp:
            L.seed_everything(self.seed, workers=True, verbose=False)
            training = early_stopping_trainer(
                root=tmp,
                validating=val_set is not None,
                patience=patience,
                stage="transformer training",
                progress_bar=self.progress_bar,
                checkpoint_args={"save_weights_only": True},
                max_epochs=max_epochs,
                gradient_clip_val=self.grad_clip,
                accelerator=self.accelerator,
                devices=self.devices,
                precision=self.precision,
                deterministic=self.deterministic,
            )
            trainer, checkpoint = training.trainer, training.checkpoint
            trainer.fit(module, train_loader, val_loader)
            best = None
            if checkpoint is not None and checkpoint.best_model_path:
                state = torch.load(
                    checkpoint.best_model_path, map_location="cpu", weights_only=True
                )
                module.load_state_dict(state["state_dict"])
                best = float(checkpoint.best_model_score)
        network.eval()
        return FitResult(
            best_val_loss=best,
            val_losses=tuple(training.history.losses),
            epochs=int(trainer.current_epoch),
            n_train=len(train_index),
            n_val=len(val_index),
        )
