"""The joint-channel head: what lets ChatEMG draw a step's channels one after another.

Kept apart from :mod:`~chatemg.generators.networks.model` because it is an option (``ChatEMGConfig.
joint_channels``, off in every preset) with a job of its own, beside the transformer and the
plain head every ChatEMG has. :class:`JointChannels` is mixed into
:class:`~chatemg.generators.networks.model.ChatEMG`; it holds no module of its own, so its table
and offsets are the model's own attributes and a stored model's state_dict keys stay
``joint_table`` (the offsets are not stored).

*Channels drawn jointly*: the rotation draws each channel alone at every step, so the changes
of two channels at one step are independent given the past, where real ones correlate. A joint
model draws the channels of a step in the fixed order 0..7 and lets channel ``k`` read the
changes of channels ``0..k-1`` already drawn at that step. In the frame of rotation ``k`` (which
predicts channel ``k``) those are the last ``k`` positions ``n - k .. n - 1``, so the model
reads, per position ``j = 1..n-1`` of the next step, the change ``x[t+1, j] - x[t, j]`` clipped
to ``-joint_reach..joint_reach`` where ``j >= n - drawn``, and a "not drawn yet" mark elsewhere
(position 0, the one predicted, is never read). One row of ``joint_table`` per (position, change
or mark) holds two things, summed over the positions: a shift of the head's latent layer's
output (what the rest of the head and the LM head read), and a logit per change
``-joint_reach..joint_reach`` from the current value (added like the step prior's). The second
is what makes the draw follow the channels before it: a tied LM head reads the latent as a
function of the *value*, and no fixed latent shift moves a peaked distribution by ``+d`` from
wherever the current value is. The table starts at zero, so an untrained joint model is its
plain twin. Training is teacher-forced (the true same-step changes,
:meth:`JointChannels.teacher_forced`), the transformer pass and its cache are unchanged, and
sampling re-runs only the head per channel (:func:`chatemg.generators.decoding.sampling.sample`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F


class JointChannels:
    """The joint draw's table and the logits that read it, for a two-branch model to mix in.

    The model provides ``config`` (``n_channels``, ``n_embd``, ``vocab_size``,
    ``joint_reach``), ``head`` (its first layer the latent one) and ``readout``; it calls
    :meth:`_make_joint_table` where it registers its final projection (before the weight init,
    which leaves the table's zeros alone).
    """

    config: Any
    head: nn.Sequential
    readout: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
    joint_table: nn.Parameter
    joint_offsets: torch.Tensor

    def _make_joint_table(self) -> None:
        n, reach = self.config.n_channels, self.config.joint_reach
        # a row per (position 1..n-1, change -reach..reach or "not drawn yet"); columns: the
        # latent shift (n_embd), then a logit per change -reach..reach from the current
        # value; zeros, which the weight init leaves alone: untrained, the plain model
        width = self.config.n_embd + 2 * reach + 1
        self.joint_table = nn.Parameter(torch.zeros((n - 1) * (2 * reach + 2), width))
        offsets = torch.arange(n - 1) * (2 * reach + 2)
        self.register_buffer("joint_offsets", offsets, persistent=False)

    def joint_rows(
        self, current: torch.Tensor, following: torch.Tensor, drawn: int | torch.Tensor
    ) -> torch.Tensor:
        """The rows of ``joint_table`` (..., n - 1) that positions ``1 .. n - 1`` read.

        ``current`` (..., n) holds the tokens of the step predicted from, ``following`` (..., n)
        the next step's, read only at the ``drawn`` (an int, or (...) int64) last positions:
        the channels drawn before position 0 (rotation ``k`` draws after channels ``0..k-1``,
        which it puts at positions ``n - k .. n - 1``). The others read "not drawn yet".
        """
        n, reach = self.config.n_channels, self.config.joint_reach
        change = (following[..., 1:] - current[..., 1:]).clamp(-reach, reach) + reach
        drawn = torch.as_tensor(drawn, device=current.device)
        known = torch.arange(1, n, device=current.device) >= n - drawn[..., None]
        return torch.where(known, change, 2 * reach + 1) + self.joint_offsets

    def joint_logits(
        self,
        z: torch.Tensor,
        current: torch.Tensor,
        previous: torch.Tensor,
        following: torch.Tensor,
        drawn: int | torch.Tensor,
    ) -> torch.Tensor:
        """A joint model's logits (..., vocab) from ``z`` (..., n_embd), the output of the
        head's first (latent) layer, ``current`` (..., n) the tokens predicted from,
        ``previous`` (...) the channel-0 value before ``current``'s
        (:func:`~chatemg.generators.networks.model.previous_values`), and ``following`` and
        ``drawn`` as :meth:`joint_rows` takes them."""
        C, V, reach = self.config.n_embd, self.config.vocab_size, self.config.joint_reach
        rows = self.joint_rows(current, following, drawn)
        term = F.embedding(rows, self.joint_table).sum(dim=-2)  # (..., C + 2 reach + 1)
        logits = self.readout(self.head[1:](z + term[..., :C]), current[..., 0], previous)
        values = current[..., :1] + torch.arange(-reach, reach + 1, device=current.device)
        inside = (values >= 0) & (values < V)  # changes that stay in the vocabulary
        return logits.scatter_add(-1, values.clamp(0, V - 1), term[..., C:] * inside)

    def teacher_drawn(self, idx: torch.Tensor) -> torch.Tensor:
        """(B, T) int64: how many channels precede channel 0 at each training position,
        ``(b + t) % n``: every count ``0 .. n - 1`` equally often, as generation draws them,
        staggered over a batch's rows so that no position always has the same."""
        B, T = idx.shape[:2]
        rows, steps = torch.arange(B, device=idx.device), torch.arange(T, device=idx.device)
        return (rows[:, None] + steps) % self.config.n_channels

    def teacher_forced(
        self,
        features: torch.Tensor,
        idx: torch.Tensor,
        previous: torch.Tensor,
        targets: torch.Tensor | None,
        drawn: int | torch.Tensor | None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The logits (B, T, vocab) of ``forward`` and its channel-0 targets (B, T), from the
        branch ``features`` (B, T, 2 * n_embd): taught on the whole next step ``targets``
        (B, T, n), its last ``drawn`` channels (:meth:`teacher_drawn` by default) the ones
        drawn before channel 0; without targets no channel is drawn."""
        if targets is not None and targets.dim() != 3:
            raise ValueError(
                "a joint model (joint_channels) is taught with the whole next step as"
                f" targets (B, T, {self.config.n_channels}), got {tuple(targets.shape)}"
            )
        if drawn is None:
            drawn = 0 if targets is None else self.teacher_drawn(idx)
        following = idx if targets is None else targets  # read only where drawn
        logits = self.joint_logits(self.head[0](features), idx, previous, following, drawn)
        return logits, None if targets is None else targets[..., 0]
