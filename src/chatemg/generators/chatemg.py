"""ChatEMG behind the benchmark's generator interface: train with Lightning, sample cached.

One :class:`ChatEMGGenerator` is one intent's model. ``fit`` trains it on the intent's chunks
(:mod:`chatemg.generators.networks.training`, imported by the first fit); ``complete`` prompts
it with the first ``prompt_length`` steps of real windows and samples the rest with the
key-value-cached sampler
(:func:`chatemg.generators.decoding.sampling.sample`, checked against the reference algorithm).

:class:`NetworkGenerator` is what every generator around one trained network shares (the flow
generator, :class:`chatemg.generators.flow.FlowGenerator`, among them): seeded training with
the project's Lightning recipe, snapshots, completion, save, load and settings; a subclass
names its network and how it samples. :class:`TwoBranchGenerator` is one that samples a
two-branch network step by step with the cached decoder, what ChatEMG shares with the
variational alternative (:class:`chatemg.generators.variational.VariationalGenerator`); a
subclass names its network and its draw.

``generator=chatemg_joint`` is ChatEMG with the channels of a step drawn jointly
(``model.joint_channels``, :mod:`chatemg.generators.networks.model`): trained, stored and
reloaded like the others, its option part of its reuse key (left out of the key while off, so
the models stored before it keep theirs). It decodes with the eager step only: ``compile``
``auto`` decodes it eagerly, and an engine's name is refused when the generator is made.
``coupling`` draws a step's channels jointly another way, through a Gaussian copula fitted on
the training chunks (:mod:`chatemg.generators.coupling`), the network and its decoding as the
plain model's.
"""

from __future__ import annotations

import json
from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from chatemg.generators.coupling import CoupledDraw, fit_coupling
from chatemg.generators.decoding.draws import CategoricalDraw, Draw
from chatemg.generators.decoding.engines import CompileMode, compile_mode
from chatemg.generators.decoding.sampling import sample
from chatemg.generators.interface import TrainedGenerator, check_windows
from chatemg.generators.networks.channels import rotate_channels
from chatemg.generators.networks.model import ChatEMG, ChatEMGConfig, TwoBranchBackbone, preset
from chatemg.generators.networks.recipe import TrainConfig, TrainResult
from chatemg.generators.scoring.scores import momentum_floor, step_change_log_probs

WEIGHTS = "model.pt"
CONFIG = "config.json"
SNAPSHOTS = "snapshots"  # a run's raw weights at train.snapshot_steps: step_<s>.pt
COUPLING = "coupling.npy"  # a coupled ChatEMG's copula correlation (generators.coupling)


def _recorded(model: Any) -> dict[str, Any]:
    """The fields of a network's config that say which model it is (a reuse key's and a
    stored config's): its ``recorded()`` where it has one (``ChatEMGConfig``'s leaves the joint
    draw out while it is off), else all of them."""
    recorded = getattr(model, "recorded", None)
    return recorded() if recorded is not None else asdict(model)


class NetworkGenerator(TrainedGenerator):
    """A generator around one network trained by
    :func:`~chatemg.generators.networks.training.train_generator`; subclasses are dataclasses
    with the fields ``model`` (the network's config: a frozen dataclass with a ``block_size``),
    ``train`` (a :class:`TrainConfig`) and ``device``, and say how the network is built
    (:meth:`_build`) and how it completes prompts (:meth:`_sample`)."""

    model: Any
    train: TrainConfig
    device: str

    def __post_init__(self) -> None:
        self.network: torch.nn.Module | None = None
        self.result: TrainResult | None = None
        self.snapshots: dict[int, dict[str, torch.Tensor]] = {}  # filled by fit, saved
        chosen = self.chosen_snapshot()
        if chosen is not None and chosen not in self.train.snapshot_steps:
            raise ValueError(
                f"snapshot {chosen} is not among train.snapshot_steps {self.train.snapshot_steps}"
            )

    def chosen_snapshot(self) -> int | None:
        """The step of the training run whose raw weights this generator is (None: the
        run's best weights); a subclass with a ``snapshot`` field chooses one."""
        return getattr(self, "snapshot", None)

    @abstractmethod
    def _build(self) -> torch.nn.Module:
        """A freshly initialised network for ``self.model``."""

    @abstractmethod
    def _sample(
        self, prompts: torch.Tensor, length: int, generator: torch.Generator, n_per_prompt: int
    ) -> torch.Tensor:
        """Complete ``prompts`` (N, P, 8) tokens on the device ``n_per_prompt`` times each to
        (N * n_per_prompt, length, 8) tokens, prompt-major, the prompts kept; every random
        draw from ``generator``."""

    def settings(self) -> dict[str, Any]:
        """Everything that determines the trained model (part of the reuse key); a snapshot
        is a model of its own (the run without it is the one trained)."""
        chosen = self.chosen_snapshot()
        snapshot = {"snapshot": chosen} if chosen is not None else {}
        train = asdict(self.train)
        if not train["snapshot_steps"]:  # a run without snapshots keeps the key it always had
            del train["snapshot_steps"]
        return {"model": _recorded(self.model), "train": train} | snapshot

    def context_length(self) -> int:
        """The network's ``block_size``: the steps it attends over."""
        return self.model.block_size

    def training_result(self) -> TrainResult | None:
        """The fit's result, or the saved one after :meth:`load` (None if it saved none)."""
        return self.result

    def fit(
        self,
        chunks: Sequence[np.ndarray],
        seed: int,
        logger: Any = False,
        checkpoint_dir: Path | None = None,
    ) -> None:
        # Lightning is imported by the first fit, not with the package: sampling a stored
        # generator never pays for it (chatemg.generators.networks.recipe)
        from chatemg.generators.networks.training import train_generator

        torch.manual_seed(seed)  # the initial weights are part of what the seed fixes
        network = self._build()
        self._start_from(network, chunks)
        self.snapshots = {}
        self.result = train_generator(
            network, chunks, self.train, seed, logger=logger, checkpoint_dir=checkpoint_dir,
            snapshots=self.snapshots,
        )  # fmt: skip
        self.network = network.to(self.device).eval()
        if self.chosen_snapshot() is not None:
            self._use_snapshot(self.snapshots.get(self.chosen_snapshot()), "the training run")
        self._after_training(chunks, seed)

    def _use_snapshot(self, state: dict[str, torch.Tensor] | None, where: str) -> None:
        """The network takes the chosen snapshot's weights, or a ValueError says it is not in
        ``where`` (an early stop before its step leaves it out)."""
        if state is None:
            raise ValueError(
                f"{where} has no snapshot at step {self.chosen_snapshot()} (it ran"
                f" {self.result.steps if self.result else '?'} steps; raise train.patience so"
                " that a dose-response run reaches its last snapshot)"
            )
        self.network.load_state_dict(state)
        self.network.to(self.device).eval()

    def _start_from(self, network: torch.nn.Module, chunks: Sequence[np.ndarray]) -> None:
        """Data-dependent initialisation before training; none unless a subclass adds one."""

    def _after_training(self, chunks: Sequence[np.ndarray], seed: int) -> None:
        """What a fit does once the network is trained (the chunks and seed it trained on);
        nothing unless a subclass adds something."""

    def generate(
        self, prompts: np.ndarray, length: int, seed: int, n_per_prompt: int = 1
    ) -> np.ndarray:
        """Prompts ``(N, P, 8)`` completed ``n_per_prompt`` times each to ``(N * n_per_prompt,
        length, 8)`` integer windows, prompt-major; the same windows as ``n_per_prompt``
        repeats of each prompt, computed faster (each prompt's keys and values shared)."""
        if self.network is None:
            raise RuntimeError(f"{type(self).__name__}.generate() before fit() or load()")
        tokens = torch.from_numpy(np.asarray(prompts, dtype=np.int64)).to(self.device)
        out = self._sample(tokens, length, torch.Generator().manual_seed(seed), n_per_prompt)
        return out.cpu().numpy().astype(np.int16)

    def complete(self, windows: np.ndarray, prompt_length: int, seed: int) -> np.ndarray:
        """Only the prompt is read: :meth:`generate` on ``windows[:, :prompt_length]``."""
        return self.complete_grouped(windows, prompt_length, seed, 1)

    def complete_grouped(
        self, windows: np.ndarray, prompt_length: int, seed: int, n_per_window: int
    ) -> np.ndarray:
        windows = check_windows(windows, prompt_length)
        return self.generate(windows[:, :prompt_length], windows.shape[1], seed, n_per_window)

    def save(self, directory: Path) -> None:
        if self.network is None:
            raise RuntimeError(f"{type(self).__name__}.save() before fit()")
        torch.save(self.network.state_dict(), directory / WEIGHTS)
        result = asdict(self.result) if self.result else None
        saved = {"model": _recorded(self.model), "result": result}
        (directory / CONFIG).write_text(json.dumps(saved))
        if self.snapshots:
            (directory / SNAPSHOTS).mkdir()
            for step, state in self.snapshots.items():
                torch.save(state, directory / SNAPSHOTS / f"step_{step}.pt")

    def load(self, directory: Path) -> None:
        """The saved weights; with a chosen snapshot and a run's folder that holds it, that
        snapshot's (a snapshot's own folder holds its weights as the saved ones)."""
        network = self._build()
        state = torch.load(directory / WEIGHTS, map_location="cpu", weights_only=True)
        network.load_state_dict(state)
        saved = json.loads((directory / CONFIG).read_text())
        self.result = TrainResult(**saved["result"]) if saved["result"] else None
        self.network = network.to(self.device).eval()
        runs = directory / SNAPSHOTS
        if self.chosen_snapshot() is not None and runs.is_dir():
            path = runs / f"step_{self.chosen_snapshot()}.pt"
            kept = (
                torch.load(path, map_location="cpu", weights_only=True) if path.is_file() else None
            )
            self._use_snapshot(kept, str(directory))


class TwoBranchGenerator(NetworkGenerator):
    """A generator around one two-branch network, sampled value by value with the cached
    decoder; subclasses are dataclasses with :class:`NetworkGenerator`'s fields and the
    decoding settings ``max_batch``, ``max_cache_bytes`` and ``compile``."""

    model: ChatEMGConfig
    max_batch: int | None
    max_cache_bytes: int
    compile: CompileMode

    def __post_init__(self) -> None:
        # checked here, not at the first sampling call: a mode that names nothing fails
        # before the training run, not after it
        self.compile = compile_mode(self.compile)
        if getattr(self.model, "joint_channels", False) and self.compile not in ("off", "auto"):
            raise ValueError(
                f"compile {self.compile!r}: model.joint_channels (channels drawn jointly)"
                " decodes with the eager step only; use compile off"
            )
        super().__post_init__()

    @abstractmethod
    def _build(self) -> TwoBranchBackbone:
        """A freshly initialised network for ``self.model``."""

    @abstractmethod
    def _draw(self) -> Draw:
        """How a next value is drawn from the network's outputs (the sampling settings)."""

    def _sample(
        self, prompts: torch.Tensor, length: int, generator: torch.Generator, n_per_prompt: int
    ) -> torch.Tensor:
        """:meth:`NetworkGenerator._sample` with the subclass's draw and the decoding settings
        every two-branch generator has (``max_batch``, ``max_cache_bytes``, ``compile``)."""
        return sample(
            self.network,
            prompts,
            length,
            self._draw(),
            generator=generator,
            n_per_prompt=n_per_prompt,
            max_batch=self.max_batch,
            max_cache_bytes=self.max_cache_bytes,
            compile=self.compile,
        )


@dataclass
class ChatEMGGenerator(TwoBranchGenerator):
    """One intent's ChatEMG model with its training and sampling settings."""

    model: ChatEMGConfig = field(default_factory=lambda: preset("chatemg"))
    train: TrainConfig = field(default_factory=TrainConfig)
    temperature: float = 0.8
    top_k: int | None = 200
    max_batch: int | None = None
    max_cache_bytes: int = 1 << 30
    compile: CompileMode = "off"  # the decoding step: see sampling.sample
    completions_per_prompt: int = 16
    device: str = "cpu"
    # a step of train.snapshot_steps: this generator is the run's raw weights at that step
    # (a dose-response point); None: the run's best weights
    snapshot: int | None = None
    # the channels of a step drawn jointly, through a Gaussian copula fitted on the training
    # chunks (chatemg.generators.coupling); off: each channel drawn alone, as the paper's
    coupling: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        self.correlation: np.ndarray | None = None  # the copula's, fitted with the network

    def _build(self) -> ChatEMG:
        return ChatEMG(self.model)

    def settings(self) -> dict[str, Any]:
        """The network's settings, and the coupling where it is on (a model stored before the
        option keeps its key)."""
        return super().settings() | ({"coupling": True} if self.coupling else {})

    def _after_training(self, chunks: Sequence[np.ndarray], seed: int) -> None:
        """With ``coupling``, the copula fitted on the chunks the network trained on."""
        self.correlation = fit_coupling(chunks, seed) if self.coupling else None

    def save(self, directory: Path) -> None:
        super().save(directory)
        if self.correlation is not None:
            np.save(directory / COUPLING, self.correlation)

    def load(self, directory: Path) -> None:
        super().load(directory)
        self.correlation = None
        if self.coupling:
            path = directory / COUPLING
            if not path.is_file():
                raise ValueError(f"{path}: a coupled ChatEMG's folder lacks its copula")
            self.correlation = np.load(path, allow_pickle=False)

    def _start_from(self, network: TwoBranchBackbone, chunks: Sequence[np.ndarray]) -> None:
        """The step prior starts at the floor it must beat: the change histogram, or with a
        ``momentum_reach`` the momentum floor's rows (a previous change each; its last row,
        for a chunk's first change, has no place in a model that counts that one as 0)."""
        if not self.model.step_prior:
            return
        assert isinstance(network, ChatEMG)
        reach = self.model.momentum_reach
        log_probs = (
            momentum_floor(chunks, reach=reach).log_probs[:-1]
            if reach
            else step_change_log_probs(chunks)
        )
        network.start_step_prior(torch.from_numpy(log_probs).float())

    def sampling_settings(self) -> dict[str, Any]:
        return {"temperature": self.temperature, "top_k": self.top_k}

    @torch.no_grad()
    def nll(self, windows: np.ndarray, batch_size: int = 64) -> float:
        """Teacher-forced cross-entropy (nats) per predicted value on real windows.

        ``windows`` is ``(N, L <= block_size + 1, 8)``; every channel takes its turn at index 0
        (the rotations generation uses), and every step after the first is predicted from the
        steps before it: the same targets as
        :meth:`~chatemg.generators.scoring.scores.StepChangeFloor.nll` on the same windows. A
        joint model predicts channel ``r`` also from channels ``0..r-1`` of the same step, as it
        draws them, so its mean over the channels is the joint likelihood of a step per value.
        """
        if self.network is None:
            raise RuntimeError(f"{type(self).__name__}.nll() before fit() or load()")
        x = torch.from_numpy(np.asarray(windows, dtype=np.int64))
        if x.ndim != 3 or not 1 < x.shape[1] <= self.model.block_size + 1:
            raise ValueError(
                f"windows must be (N, 2..{self.model.block_size + 1}, 8), got {tuple(x.shape)}"
            )
        total, count = 0.0, 0
        self.network.eval()
        joint = self.model.joint_channels
        for r in range(x.shape[2]):
            rotated = rotate_channels(x, r)
            for part in rotated.to(self.device).split(batch_size):
                if joint:  # channels 0..r-1 of each next step drawn before channel r
                    logits, _ = self.network(part[:, :-1], part[:, 1:], drawn=r)
                else:
                    logits, _ = self.network(part[:, :-1])
                total += float(
                    F.cross_entropy(
                        logits.reshape(-1, logits.size(-1)), part[:, 1:, 0].reshape(-1),
                        reduction="sum",
                    )
                )  # fmt: skip
                count += part[:, 1:, 0].numel()
        return total / count

    def _draw(self) -> CategoricalDraw:
        if not self.coupling:
            return CategoricalDraw(self.temperature, self.top_k)
        if self.correlation is None:
            raise RuntimeError(f"{type(self).__name__}: coupling on but no copula fitted")
        return CoupledDraw(self.temperature, self.top_k, torch.from_numpy(self.correlation))
