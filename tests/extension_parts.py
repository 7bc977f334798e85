"""A method and a generator the package does not ship, for tests/test_extension.py: each one
class here and one yaml in a test's own config folder, as a newcomer would add them.

Importable by Hydra (``class:`` / ``_target_: extension_parts.<Name>``) because tests/ is on
``sys.path`` under pytest.
"""

from __future__ import annotations

import numpy as np

from chatemg.bench.spec import ScoredRecording, Trained, TrainingMethod
from chatemg.generators.interface import UntrainedGenerator, check_windows, to_envelope
from chatemg.protocol.windows import Windows

METHOD, GENERATOR = "half_support", "prompt_mean"
#: The yaml files a test writes under its config folder (``hydra.searchpath``): the method
#: between Self (10) and Self (balanced) (20), the generator between Variational (20) and
#: Jitter (30).
CONFIGS = {
    f"method/{METHOD}.yaml": f"""\
# Every other support window: half the data, every intent kept.
name: {METHOD}
class: extension_parts.HalfSupportMethod
display:
  label: Half support
  order: 15
  colour: C5
""",
    f"generator/{GENERATOR}.yaml": """\
# Each channel's mean over the prompt, held for every generated step.
_target_: extension_parts.PromptMean
display:
  label: Prompt mean
  order: 25
  colour: olive
""",
}
LABELS = {"method": "Half support", "generator": "Prompt mean"}


class HalfSupportMethod(TrainingMethod):
    """A fresh classifier on every other window of the recording's support set."""

    def train(self, item: ScoredRecording) -> Trained:
        support = item.split.support
        half = Windows(support.x[::2], support.y[::2], support.ends[::2])
        return Trained(self.cell.make_classifier().fit(half.x, half.y))


class PromptMean(UntrainedGenerator):
    """Each channel's mean over the prompt, held after it (learns nothing)."""

    def complete(self, windows: np.ndarray, prompt_length: int, seed: int) -> np.ndarray:
        x = check_windows(windows, prompt_length)
        out = x.astype(np.float64)
        out[:, prompt_length:, :] = x[:, :prompt_length, :].mean(axis=1, keepdims=True)
        return to_envelope(out)
