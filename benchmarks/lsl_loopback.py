"""Source sample -> published intent through chatemg-infer's live loop, on an LSL loopback.

A child process (this script with ``--source``) plays a simulated recording on an LSL outlet
at 100 Hz, one sample at its time, each stamped with ``local_clock()`` as it is pushed, and
reads the loop's ``<name>-intent`` outlet, noting when each intent arrives. This process runs
the loop (:func:`chatemg.session.live.run_lsl`, what ``chatemg-infer BUNDLE --lsl NAME`` runs)
on an LDA bundle (``classifier=lda``, Ledoit-Wolf shrinkage) trained on the causal envelope of
another recording of the simulator. Per prediction, in ms (median, p95, max):

- ``delay_ms``: the intent's arrival at the reader minus the push time of the source sample
  that completed its window (the intent's stamp), both ways through LSL included;
- ``classifier_ms``: the classifier call alone (the loop's ``latency_ms``);
- ``added_delay_ms``: ``delay_ms - classifier_ms``, what the loop and LSL add;
- ``loop_delay_ms``: the loop's own ``delay_ms`` column (published minus source stamp);

``--echo`` measures the floor instead: in place of the loop, a bare pylsl republisher (each
sample pulled as it arrives and pushed straight back out with its stamp, no chatemg code), so
``delay_ms`` is what two LSL hops and the machine's scheduler cost with nothing in between. On
a busy machine the tail (p95) is mostly that floor.
with the machine (CPU model, cores, load average before and after), the command, git sha and
date, as one JSON line (``--json``) or ``key: value`` lines. The acceptance of issue 50 is
``added_delay_ms`` median < 5 and p95 < 10 (``meets_target``).

LSL is confined to this machine by a liblsl config ($LSLAPICFG, written to a temporary file
unless set: IPv6 off, ``ResolveScope = machine``, ``KnownPeers = {127.0.0.1}``) set before
pylsl loads. The run is bounded: ``--seconds`` of recording (default 20), a deadline on every
wait, the child killed if it outlives its deadline; it stops by itself in about
``--seconds`` + 10 s.

    python benchmarks/lsl_loopback.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from types import SimpleNamespace

import numpy as np

RATE_HZ = 100


# ---- the child: the device's outlet and the controller's reader -----------------------------
def serve(name: str, samples: np.ndarray, deadline: float, expect: int) -> dict:
    """Push ``samples`` at 100 Hz once the loop and the reader are connected; read the
    intents until ``expect`` have come, or 5 s pass without one after the last push, or
    ``deadline`` s pass."""
    import pylsl

    ends = time.monotonic() + deadline
    outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "EMG", 8, RATE_HZ, "float32", name))
    ready, done, arrivals = threading.Event(), threading.Event(), []

    def read() -> None:
        found = pylsl.resolve_byprop("name", name + "-intent", minimum=1, timeout=deadline)
        if not found:
            return
        inlet = pylsl.StreamInlet(found[0], max_buflen=60)
        inlet.open_stream(timeout=10)
        ready.set()
        quiet_since = None
        while len(arrivals) < expect and time.monotonic() < ends:
            values, stamp = inlet.pull_sample(timeout=0.2)  # returns as an intent arrives
            now = pylsl.local_clock()
            if values is not None:
                arrivals.append((stamp, now))  # one machine: one clock, no correction
                quiet_since = None
            elif done.is_set():
                quiet_since = quiet_since or now
                if now - quiet_since > 5.0:
                    break

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    pushed: list[float] = []
    if outlet.wait_for_consumers(deadline / 3) and ready.wait(deadline / 3):
        time.sleep(0.2)  # the loop's first clock query
        start = pylsl.local_clock() + 0.05
        for i, sample in enumerate(samples.astype(np.float32).tolist()):
            pause = start + i / RATE_HZ - pylsl.local_clock()
            if pause > 0:
                time.sleep(pause)
            stamp = pylsl.local_clock()
            outlet.push_sample(sample, stamp)
            pushed.append(stamp)
            if time.monotonic() > ends:
                break
    done.set()
    reader.join(max(ends - time.monotonic(), 0.0))
    return {"pushed": pushed, "arrivals": arrivals}


# ---- the loop under test ---------------------------------------------------------------------
def recordings(seconds: float, window: int, bundled: bool = True) -> tuple:
    """A bundle trained on one simulated recording (``bundled``) and ``seconds`` of another
    to stream."""
    from chatemg.data.causal import StreamRecipe
    from chatemg.data.datasets import causal_options, read_dataset

    unfiltered = causal_options("simulated", median=False)  # the stream filters it itself
    train, test = read_dataset(
        "simulated", n_subjects=1, sessions=("1",), conditions=("A",),
        recordings_per_condition=2, **unfiltered,
    )  # fmt: skip
    samples = test.envelope[: int(seconds * RATE_HZ)]
    if not bundled:
        return None, samples
    from chatemg.classifiers import LDAClassifier
    from chatemg.session.bundle import Bundle

    recipe = StreamRecipe()
    envelope = recipe.apply(train.envelope)
    starts = np.arange(0, len(envelope) - window, 4)
    x = np.stack([envelope[s : s + window] for s in starts])
    classifier = LDAClassifier(shrinkage="auto").fit(x, train.labels[starts + window - 1])
    return Bundle(classifier, "lda", window, {"stream": recipe.params()}), samples


def spread(values) -> dict[str, float] | None:
    values = np.asarray(values, dtype=np.float64)
    if not values.size:
        return None
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(values.max()),
    }


def echo(name: str, max_samples: int, max_seconds: float, **_) -> object:
    """The floor: each sample republished as it arrives, nothing computed (module doc)."""
    import pandas as pd
    import pylsl

    found = pylsl.resolve_byprop("name", name, minimum=1, timeout=10)
    inlet = pylsl.StreamInlet(found[0], max_buflen=360)
    info = pylsl.StreamInfo(name + "-intent", "Intent", 5, pylsl.IRREGULAR_RATE, "float32", name)
    outlet, stamps = pylsl.StreamOutlet(info), []
    inlet.open_stream(timeout=10)
    ends = pylsl.local_clock() + max_seconds
    while len(stamps) < max_samples and pylsl.local_clock() < ends:
        sample, stamp = inlet.pull_sample(timeout=0.1)
        if sample is not None:
            outlet.push_sample([0.0] * 5, stamp)
            stamps.append(stamp)
    inlet.close_stream()
    return SimpleNamespace(predictions=pd.DataFrame({"lsl_time": stamps, "latency_ms": 0.0}))


def measure(seconds: float, window: int, every: int, floor: bool = False) -> dict:
    bundle, samples = recordings(seconds, window, bundled=not floor)
    if floor:
        loop = echo
    else:
        from chatemg.session.live import run_lsl

        loop = partial(run_lsl, bundle)
    name = f"chatemg-bench-{uuid.uuid4().hex[:8]}"
    deadline = seconds + 20
    expect = len(samples) if floor else len(range(window - 1, len(samples), every))
    with tempfile.TemporaryDirectory() as folder:
        np.save(Path(folder) / "samples.npy", samples)
        out = Path(folder) / "child.json"
        child = subprocess.Popen(
            [sys.executable, __file__, "--source", name, "--samples", f"{folder}/samples.npy",
             "--child-out", str(out), "--deadline", str(deadline),
             "--expect", str(expect)],
        )  # fmt: skip
        try:
            result = loop(
                name, every=every, resolve_timeout=10, silence_timeout=5,
                max_seconds=deadline, max_samples=len(samples),
            )  # fmt: skip
            child.wait(timeout=deadline)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
        served = json.loads(out.read_text()) if out.exists() else {"pushed": [], "arrivals": []}
    rows = result.predictions
    arrived = dict(map(tuple, served["arrivals"]))  # stamps travel as exact doubles
    matched = rows[rows["lsl_time"].isin(arrived)]
    delay = (matched["lsl_time"].map(arrived) - matched["lsl_time"]) * 1000.0
    has_loop = "delay_ms" in rows  # the loop's own measure (absent before issue 50)
    return {
        "samples_pushed": len(served["pushed"]),
        "predictions": len(rows),
        "intents_received": len(matched),
        "delay_ms": spread(delay),
        "classifier_ms": spread(matched["latency_ms"]),
        "added_delay_ms": spread(delay - matched["latency_ms"]),
        "loop_delay_ms": spread(rows["delay_ms"]) if has_loop else None,
        "time_correction_ms": (
            float(np.median(rows["lsl_time"] - rows["source_time"]) * 1000.0)
            if "source_time" in rows and len(rows)
            else None
        ),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="one JSON line")
    p.add_argument("--seconds", type=float, default=20.0, help="recording streamed (default 20)")
    p.add_argument("--window", type=int, default=256, help="the bundle's window (default 256)")
    p.add_argument("--every", type=int, default=1, help="predict every N steps (default 1)")
    p.add_argument("--echo", action="store_true", help="the floor: a bare republisher, no loop")
    for hidden in ("--source", "--samples", "--child-out"):
        p.add_argument(hidden, help=argparse.SUPPRESS)
    p.add_argument("--deadline", type=float, default=60.0, help=argparse.SUPPRESS)
    p.add_argument("--expect", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.source:  # the child
        served = serve(args.source, np.load(args.samples), args.deadline, args.expect)
        Path(args.child_out).write_text(json.dumps(served))
        return 0
    if "LSLAPICFG" not in os.environ:
        from chatemg.session.live import MACHINE_ONLY_CONFIG  # imports no pylsl

        config = Path(tempfile.mkdtemp(prefix="chatemg-lsl-")) / "lsl_api.cfg"
        config.write_text(MACHINE_ONLY_CONFIG)
        os.environ["LSLAPICFG"] = str(config)  # before pylsl loads, here and in the child
    from chatemg.provenance import git_sha, machine

    load_before, started = os.getloadavg(), time.perf_counter()
    measured = measure(args.seconds, args.window, args.every, floor=args.echo)
    added = measured["added_delay_ms"]
    ran_on = machine()  # provenance.machine(): CPU model, cores, load average, versions
    row = {
        **measured,
        "meets_target": bool(added and added["median"] < 5 and added["p95"] < 10),
        "loop": "echo (bare pylsl republisher)" if args.echo else "chatemg.session.live.run_lsl",
        "options": {"seconds": args.seconds, "window": args.window, "every": args.every},
        "machine": {
            **ran_on,
            "load_before": [round(v, 2) for v in load_before],
            "load_after": ran_on["load_average"],
        },
        "seconds": time.perf_counter() - started,
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": shlex.join(["python", "benchmarks/lsl_loopback.py", *(argv or sys.argv[1:])]),
        "git_sha": git_sha(),
    }
    if args.json:
        print(json.dumps(row))
    else:
        for key, value in row.items():
            print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
