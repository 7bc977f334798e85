"""The figures a synthetic job leaves in its run: t-SNE, real-vs-synthetic windows and the
generators' learning curves.

t-SNE follows docs/method.md section 8: synthetic windows of every intent and real query windows of
one recording, each channel's 256-step sequence embedded in 2-D on its own; channels 1 and 2
are plotted. The sample panel draws, per intent and for a few prompts, all 8 channels of a
generated continuation over the real window the prompt was cut from, with the prompt boundary
marked, so a reader sees at once whether the continuations move like the real ones.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from sklearn.manifold import TSNE

from chatemg.generators import TrainResult
from chatemg.intents import INTENTS
from chatemg.protocol.windows import Windows
from chatemg.zoo import GeneratorStore, chunks_digest, content_key

#: A palette the learning curves take in turn (curves are runs of a fold, not named things).
CURVE_COLOURS = ("tab:gray", "tab:green", "tab:red", "tab:blue", "tab:orange", "tab:purple")


def _subsample(windows: Windows, per_intent: int, rng: np.random.Generator) -> Windows:
    keep = np.concatenate(
        [rng.permutation(np.flatnonzero(windows.y == i))[:per_intent] for i in INTENTS]
    )
    keep.sort()
    return Windows(windows.x[keep], windows.y[keep], windows.ends[keep])


def tsne_embedding(points: np.ndarray, seed: int, max_iter: int = 1000) -> np.ndarray:
    """2-D t-SNE of the rows of ``points`` (PCA start; ``max_iter`` >= 250, sklearn's least).

    Barnes-Hut t-SNE of ~1200 windows is seconds to tens of seconds of one core, the largest
    cost of a synthetic job after sampling, hence the iteration budget and the cache in
    :func:`tsne_figure`'s caller.
    """
    perplexity = float(min(30, max(2, len(points) // 4)))
    tsne = TSNE(2, perplexity=perplexity, random_state=seed, init="pca", max_iter=max_iter)
    return tsne.fit_transform(points)


def cached_tsne(
    store: GeneratorStore, seed: int, max_iter: int = 1000
) -> Callable[[np.ndarray], np.ndarray]:
    """:func:`tsne_embedding` through ``store``, keyed by the points' content: the classifiers
    of a sweep draw the same synthetic windows, so one embedding serves them all."""

    def embed(points: np.ndarray) -> np.ndarray:
        key = content_key({"tsne": chunks_digest([points]), "seed": seed, "max_iter": max_iter})
        return store.windows(key, lambda: tsne_embedding(points, seed, max_iter))

    return embed


def tsne_figure(
    synthetic: Windows,
    real: Windows,
    title: str,
    seed: int,
    embed: Callable[[np.ndarray], np.ndarray] | None = None,
    synthetic_per_intent: int = 300,
    real_per_intent: int = 100,
) -> Figure:
    """Channels 1 and 2: synthetic (dots) and real query windows (crosses) in t-SNE space.

    ``embed`` maps a channel's points to 2-D (default: :func:`tsne_embedding` with ``seed``);
    a caller passes a cached one, since every classifier of a sweep draws the same figure.
    """
    embed = embed or (lambda points: tsne_embedding(points, seed))
    rng = np.random.default_rng(seed)
    synthetic = _subsample(synthetic, synthetic_per_intent, rng)
    real = _subsample(real, real_per_intent, rng)
    figure = Figure(figsize=(10, 4.5))  # no pyplot: no global backend state in a library
    axes = figure.subplots(1, 2)
    for channel, ax in enumerate(axes):
        points = np.concatenate([synthetic.x[:, :, channel], real.x[:, :, channel]]).astype(float)
        embedded = embed(points)
        n = len(synthetic)
        for intent in INTENTS:
            s, r = synthetic.y == intent, real.y == intent
            colour = intent.colour
            ax.scatter(*embedded[:n][s].T, s=6, c=colour, alpha=0.4, label=f"{intent.label} syn")
            ax.scatter(*embedded[n:][r].T, s=22, c=colour, marker="x", label=f"{intent.label} real")
        ax.set_title(f"channel {channel + 1}")
        ax.set_xticks([])
        ax.set_yticks([])
    axes[1].legend(fontsize=7, loc="best")
    figure.suptitle(title)
    figure.tight_layout()
    return figure


def prompt_pairs(
    support: Windows, synthetic: Windows, intent: int, prompt_length: int, n: int
) -> list[tuple[np.ndarray | None, np.ndarray]]:
    """Up to ``n`` synthetic windows of ``intent`` with distinct prompts, each beside the real
    support window its prompt was cut from (None when that window left the intent, so is not
    among ``support``'s single-intent ones): a synthetic window keeps its prompt verbatim, so
    the prompt finds it."""
    real = support.x[support.y == intent].astype(np.int64)
    by_prompt = {w[:prompt_length].tobytes(): w for w in real}
    pairs, seen = [], set()
    for window in synthetic.x[synthetic.y == intent].astype(np.int64):
        prompt = window[:prompt_length].tobytes()
        if prompt not in seen:
            seen.add(prompt)
            pairs.append((by_prompt.get(prompt), window))
    pairs.sort(key=lambda pair: pair[0] is None)  # those with a real continuation first
    return pairs[:n]


def samples_figure(
    support: Windows, synthetic: Windows, prompt_length: int, title: str, per_intent: int = 3
) -> Figure:
    """Per intent, ``per_intent`` prompts: all 8 channels of the real window (faint) and of a
    generated continuation of its prompt (solid), so the eye compares the two after the
    dashed prompt end (bursts, spread, how channels move together; docs/method.md section 8)."""
    figure = Figure(figsize=(3.6 * per_intent, 2.5 * len(INTENTS) + 0.5))
    axes = figure.subplots(len(INTENTS), per_intent, sharex=True, squeeze=False)
    colours = [f"C{c}" for c in range(support.x.shape[2])]
    for row, intent in enumerate(INTENTS):
        pairs = prompt_pairs(support, synthetic, intent, prompt_length, per_intent)
        for col in range(per_intent):
            ax = axes[row, col]
            if col >= len(pairs):
                ax.text(0.5, 0.5, f"no {intent.label} prompt", ha="center", va="center",
                        fontsize=8, transform=ax.transAxes)  # fmt: skip
                ax.set_yticks([])
                continue
            real, generated = pairs[col]
            faint = generated[:prompt_length] if real is None else real  # the prompt at least
            steps = np.arange(generated.shape[0])
            for channel, colour in enumerate(colours):
                ax.plot(steps[: len(faint)], faint[:, channel], color=colour, lw=0.8, alpha=0.35)
                ax.plot(steps[prompt_length - 1 :], generated[prompt_length - 1 :, channel],
                        color=colour, lw=0.9)  # fmt: skip
            ax.axvline(prompt_length, color="black", linestyle="--", linewidth=0.8)
            what = "real (faint) vs generated" if real is not None else "generated (no real)"
            ax.set_title(f"{intent.label}, prompt {col + 1}: {what}", fontsize=8)
        axes[row, 0].set_ylabel("envelope (bins)", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time step (10 ms)", fontsize=8)
    handles = [Line2D([], [], color=c, lw=1.5) for c in colours]
    labels = [f"ch {c + 1}" for c in range(len(colours))]
    figure.legend(handles, labels, loc="lower center", ncol=len(colours), fontsize=7)
    figure.suptitle(f"{title} (dashed: end of the prompt)", fontsize=10)
    figure.tight_layout(rect=(0, 0.04, 1, 1))
    return figure


def learning_curves_figure(curves: dict[str, TrainResult], title: str) -> Figure:
    """Validation loss per step of each trained generator, its step-change floor dashed.

    The floor (:func:`chatemg.generators.scoring.scores.step_change_floor` fitted on the training
    split, scored on the validation chunks) is what "the next value is near this one" alone
    achieves: a curve above it has not learned more than that.
    """
    figure = Figure(figsize=(6.5, 3.8))
    ax = figure.subplots()
    for (name, result), colour in zip(curves.items(), CURVE_COLOURS, strict=False):
        every = result.val_every_steps or 1
        steps = every * np.arange(1, len(result.val_losses) + 1)
        ax.plot(steps, result.val_losses, marker="o", color=colour, label=f"{name} val loss")
        if result.val_floor is not None:
            ax.axhline(result.val_floor, color=colour, ls="--", lw=1, label=f"{name} floor")
    ax.set_xlabel("optimizer step")
    ax.set_ylabel("cross-entropy per value (nats)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    figure.tight_layout()
    return figure
