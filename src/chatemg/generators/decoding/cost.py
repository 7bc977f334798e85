"""What generating one window costs the machine: bytes moved and arithmetic, by hand count.

The cached sampler (:mod:`chatemg.generators.decoding.sampling`) is judged against the hardware: a
roofline says how many windows per second the algorithm *as configured* could reach if it moved
its bytes at the machine's memory bandwidth and did its arithmetic at its dense matmul rate,
whichever takes longer. These functions are that algorithm's bill, per generated window.

Arithmetic (:func:`window_flops`) counts the multiply-adds of the matmuls and of attention,
2 FLOPs each; norms, activations, softmax, embedding sums and the draw are left out (about 1%
for the CPU preset). Per row (one branch of one rotation of one sample) and layer a position
costs ``24 C^2`` in its four Linears (``C x 3C``, ``C x C``, ``C x 4C``, ``4C x C``) and
``4 C`` per key it attends to (``q . k`` and ``w v`` over all heads). Every step, each of the
``n`` rotations goes through the head (``2C x C``, plus ``C x C`` for ``mlp3``) and the readout
(``C x n_outputs``). The prompt is prefilled once per prompt (its last layer takes only the last
position past the keys and values) and that cost is split over the prompt's completions.

Memory traffic (:func:`window_bytes`) counts what a decoding step must move from memory when
nothing survives in the processor's caches between steps: every key and value it attends to
(the prompt's once per step for all ``shared`` completions decoded together, each completion's
own generated positions once), the new position's keys and values written, the outputs
(written and read once), and the weights (read once per step for the whole chunk of
``chunk_windows`` windows). Attention scores are not traffic: on CPU the fused attention
kernel keeps them in per-thread blocks (:mod:`chatemg.generators.decoding.attention`). The prefill
writes and reads its prompt's keys and values once. A key or value takes ``cache_itemsize``
bytes; activations are float32.
"""

from __future__ import annotations

from dataclasses import dataclass

from chatemg.generators.networks.model import ChatEMGConfig

BRANCHES = 2  # self, context: the leading axis of every stacked weight and activation
ACTIVATION_BYTES = 4  # float32 outputs and weights


@dataclass(frozen=True)
class Grouping:
    """How a sampling call is laid out: ``prompts`` prompts with ``completions`` each, of which
    ``shared`` are decoded together (so read each prompt's keys and values in one pass)."""

    prompts: int
    completions: int
    shared: int | None = None  # None: all completions of a prompt together

    def __post_init__(self) -> None:
        if self.prompts < 1 or self.completions < 1:
            raise ValueError(f"need >= 1 prompt and completion, got {self}")
        if self.shared is not None and not 1 <= self.shared <= self.completions:
            raise ValueError(f"shared must lie in 1..completions, got {self}")

    @property
    def windows(self) -> int:
        return self.prompts * self.completions

    @property
    def together(self) -> int:
        """Completions of one prompt that share each read of its keys and values."""
        return self.completions if self.shared is None else self.shared


def kv_bytes_per_position(config: ChatEMGConfig, cache_itemsize: int = 4) -> int:
    """Keys and values of one time step of one sample: all layers, branches and rotations."""
    return config.n_layer * 2 * BRANCHES * config.n_channels * config.n_embd * cache_itemsize


def cache_bytes_per_sample(config: ChatEMGConfig, length: int, cache_itemsize: int = 4) -> int:
    """Keys and values one sample needs to be completed to ``length`` steps, its prompt's
    included (a prompt completed once)."""
    return (length - 1) * kv_bytes_per_position(config, cache_itemsize)


def head_flops(config: ChatEMGConfig, n_outputs: int) -> int:
    """FLOPs of the head and readout for one rotation of one step (a step prior adds one
    logit per output)."""
    C = config.n_embd
    mlp = 2 * C * C if config.head == "mlp3" else 0
    prior = n_outputs if config.step_prior else 0
    return 2 * (2 * C) * C + mlp + 2 * C * n_outputs + prior


def weight_bytes(config: ChatEMGConfig, n_outputs: int) -> int:
    """The weights a decoding step reads: both branches' blocks, the head, the readout."""
    C = config.n_embd
    blocks = BRANCHES * config.n_layer * (12 * C * C + 9 * C)
    mlp = C * C + C if config.head == "mlp3" else 0
    return (blocks + 2 * C * C + mlp + C * n_outputs) * ACTIVATION_BYTES


def prefill_flops(config: ChatEMGConfig, prompt_length: int, n_outputs: int) -> int:
    """FLOPs of feeding one prompt (all rotations, both branches) and its first outputs."""
    C, L, P, n = config.n_embd, config.n_layer, prompt_length, config.n_channels
    full = P * 24 * C * C + 2 * C * P * (P + 1)  # a layer over all P positions, causal
    last = P * 6 * C * C + 4 * C * P + 18 * C * C  # K, V (and q) for all; the rest for one
    return BRANCHES * n * ((L - 1) * full + last) + n * head_flops(config, n_outputs)


def decode_flops(config: ChatEMGConfig, prompt_length: int, length: int, n_outputs: int) -> int:
    """FLOPs of the decoding steps of one completion (positions P .. length - 2); every key
    attended to, the prompt's or the completion's own, costs ``4 C``."""
    C, L, n, P = config.n_embd, config.n_layer, config.n_channels, prompt_length
    steps = length - 1 - P
    own_keys = sum(t + 1 - P for t in range(P, length - 1))
    per_row = L * (steps * 24 * C * C + 4 * C * (steps * P + own_keys))
    return BRANCHES * n * per_row + n * steps * head_flops(config, n_outputs)


def window_flops(
    config: ChatEMGConfig,
    prompt_length: int,
    length: int,
    grouping: Grouping,
    n_outputs: int | None = None,
) -> float:
    """FLOPs per generated window, the prompt's prefill split over its completions."""
    K = config.vocab_size if n_outputs is None else n_outputs
    prefill = prefill_flops(config, prompt_length, K) / grouping.completions
    return prefill + decode_flops(config, prompt_length, length, K)


def window_bytes(
    config: ChatEMGConfig,
    prompt_length: int,
    length: int,
    grouping: Grouping,
    chunk_windows: int,
    n_outputs: int | None = None,
    cache_itemsize: int = 4,
) -> float:
    """Bytes moved per generated window (see the module doc for what is counted)."""
    K = config.vocab_size if n_outputs is None else n_outputs
    n, P = config.n_channels, prompt_length
    pos = kv_bytes_per_position(config, cache_itemsize)
    positions = range(P, length - 1)  # decoding steps: position t attends to keys 0..t
    kv_read = sum(P / grouping.together + (t + 1 - P) for t in positions) * pos
    kv_write = len(positions) * pos
    outputs = (len(positions) + 1) * n * K
    weights = len(positions) * weight_bytes(config, K) / chunk_windows
    prefill = 2 * P * pos / grouping.completions
    return kv_read + kv_write + 2 * outputs * ACTIVATION_BYTES + weights + prefill


def roofline_windows_per_s(
    bytes_per_window: float, flops_per_window: float, bandwidth: float, flop_rate: float
) -> float:
    """Windows per second if the slower of moving the bytes (at ``bandwidth`` bytes/s) and
    doing the arithmetic (at ``flop_rate`` FLOP/s) were the only cost."""
    return 1.0 / max(bytes_per_window / bandwidth, flops_per_window / flop_rate)
