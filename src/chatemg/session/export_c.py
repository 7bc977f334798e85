"""The exported LDA as a C header, and the check that the header predicts as its JSON does.

A controller's firmware includes the header and calls ``chatemg_predict`` on one window; the
arithmetic is :mod:`chatemg.session.export_spec`'s (float32 for the window LDA, float64 for
the features LDA). The check compiles the header with the machine's C compiler and runs it;
where there is none, or it fails, it reads the header's numbers back from its text and does
its arithmetic in numpy, so an export never depends on a compiler being installed.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from chatemg.recording import VALUE_MAX
from chatemg.session.export_spec import FEATURE_DEFINITIONS, FEATURES_JSON_FORMAT, lda_inputs


def _c_array(values: np.ndarray, double: bool = False) -> str:
    """C initialiser numbers, 8 a line: float32 (``1.0e+00f``) or exact doubles (``repr``)."""
    if double:
        numbers = [repr(float(v)) for v in np.asarray(values, np.float64).ravel()]
    else:
        numbers = [f"{float(v):.8e}f" for v in np.asarray(values, np.float32).ravel()]
    return ",\n    ".join(", ".join(numbers[i : i + 8]) for i in range(0, len(numbers), 8))


def lda_c_header(spec: dict[str, Any]) -> str:
    """The JSON export's numbers as a C header: const arrays and a ``chatemg_predict``."""
    if spec.get("format") == FEATURES_JSON_FORMAT:
        return _features_c_header(spec)
    return _window_c_header(spec)


def _window_c_header(spec: dict[str, Any]) -> str:
    """The window LDA's header: float32 arrays, the scaling and the dot product in float."""
    length, channels = spec["window_length"], spec["channels"]
    n_features, n_intents = length * channels, len(spec["intents"])
    coef = "},\n  {\n    ".join(_c_array(row) for row in spec["coef"])
    labels = ", ".join(json.dumps(spec["labels"][str(k)]) for k in spec["intents"])
    return f"""\
/* chatemg-export: the {spec["classifier"]!s} intent classifier of a chatemg bundle (LDA).
 *
 * Input: one window of the envelope, window[t][c] for step t (0 oldest) and channel c,
 * integers 0..{VALUE_MAX}, after the bundle's preprocessing (see the JSON export).
 * Predict: s_j = x_j / {VALUE_MAX} * 2 - 1 with j = t * {channels} + c;
 *          z_k = chatemg_intercepts[k] + sum_j chatemg_coef[k][j] * s_j;
 *          intent = chatemg_intents[argmax_k z_k] (the first on a tie).
 * The numbers are float32 roundings of the JSON export's (which are float64).
 */
#ifndef CHATEMG_LDA_H
#define CHATEMG_LDA_H

#define CHATEMG_WINDOW_LENGTH {length}
#define CHATEMG_CHANNELS {channels}
#define CHATEMG_FEATURES {n_features}
#define CHATEMG_INTENTS {n_intents}

static const int chatemg_intents[CHATEMG_INTENTS] = {{{", ".join(map(str, spec["intents"]))}}};
static const char *const chatemg_labels[CHATEMG_INTENTS] = {{{labels}}};

static const float chatemg_intercepts[CHATEMG_INTENTS] = {{
    {_c_array(spec["intercepts"])}
}};

static const float chatemg_coef[CHATEMG_INTENTS][CHATEMG_FEATURES] = {{
  {{
    {coef}}}
}};

/* The intent code of one window (see above). */
static inline int chatemg_predict(const short window[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS])
{{
    int best = 0;
    float best_score = 0.0f;
    for (int k = 0; k < CHATEMG_INTENTS; ++k) {{
        float z = chatemg_intercepts[k];
        for (int t = 0; t < CHATEMG_WINDOW_LENGTH; ++t)
            for (int c = 0; c < CHATEMG_CHANNELS; ++c)
                z += chatemg_coef[k][t * CHATEMG_CHANNELS + c]
                     * ((float)window[t][c] / {VALUE_MAX}.0f * 2.0f - 1.0f);
        if (k == 0 || z > best_score) {{
            best = k;
            best_score = z;
        }}
    }}
    return chatemg_intents[best];
}}

#endif /* CHATEMG_LDA_H */
"""


#: the C statement that stores each feature of channel ``c`` from the loop's sums
_C_FEATURE = {
    "MAV": "total / CHATEMG_WINDOW_LENGTH",
    "RMS": "sqrt(squares / CHATEMG_WINDOW_LENGTH)",
    "WL": "length",
    "SSC": "turns",
}


def _features_c_header(spec: dict[str, Any]) -> str:
    """The features LDA's header: the features and the LDA in double, as the bundle."""
    length, channels, names = spec["window_length"], spec["channels"], spec["features"]
    n_features, n_intents = len(names) * channels, len(spec["intents"])
    coef = "},\n  {\n    ".join(_c_array(row, double=True) for row in spec["coef"])
    labels = ", ".join(json.dumps(spec["labels"][str(k)]) for k in spec["intents"])
    stores = "\n".join(
        f"        f[{i} * CHATEMG_CHANNELS + c] = {_C_FEATURE[name]}; /* {name} */"
        for i, name in enumerate(names)
    )
    definitions = "\n".join(f" *   {name} = {FEATURE_DEFINITIONS[name]}" for name in names)
    return f"""\
/* chatemg-export: the {spec["classifier"]!s} intent classifier of a chatemg bundle (LDA on
 * per-channel window features).
 *
 * Input: one window of the envelope, window[t][c] for step t (0 oldest) and channel c,
 * integers 0..{VALUE_MAX}, after the bundle's preprocessing (see the JSON export).
 * Features of channel c, with x_t = window[t][c] (unscaled) over the L steps, feature-major
 * (f[i * {channels} + c] is the i-th of {", ".join(names)}):
{definitions}
 *   (ssc_threshold = CHATEMG_SSC_THRESHOLD)
 * Predict: z_k = chatemg_intercepts[k] + sum_j chatemg_coef[k][j] * f_j;
 *          intent = chatemg_intents[argmax_k z_k] (the first on a tie).
 * All in double, as the bundle computes it; the numbers are the JSON export's, exactly.
 */
#ifndef CHATEMG_LDA_H
#define CHATEMG_LDA_H

#include <math.h>

#define CHATEMG_WINDOW_LENGTH {length}
#define CHATEMG_CHANNELS {channels}
#define CHATEMG_FEATURES {n_features}
#define CHATEMG_INTENTS {n_intents}
#define CHATEMG_SSC_THRESHOLD {float(spec["ssc_threshold"])!r}

static const int chatemg_intents[CHATEMG_INTENTS] = {{{", ".join(map(str, spec["intents"]))}}};
static const char *const chatemg_labels[CHATEMG_INTENTS] = {{{labels}}};

static const double chatemg_intercepts[CHATEMG_INTENTS] = {{
    {_c_array(spec["intercepts"], double=True)}
}};

static const double chatemg_coef[CHATEMG_INTENTS][CHATEMG_FEATURES] = {{
  {{
    {coef}}}
}};

/* The features of one window (see above). */
static inline void chatemg_features(
    const short window[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS], double f[CHATEMG_FEATURES])
{{
    for (int c = 0; c < CHATEMG_CHANNELS; ++c) {{
        double total = 0.0, squares = 0.0, length = 0.0, turns = 0.0;
        for (int t = 0; t < CHATEMG_WINDOW_LENGTH; ++t) {{
            double x = window[t][c];
            total += fabs(x);
            squares += x * x;
            if (t > 0)
                length += fabs(x - window[t - 1][c]);
            if (t > 0 && t + 1 < CHATEMG_WINDOW_LENGTH
                && (x - window[t - 1][c]) * (x - window[t + 1][c]) >= CHATEMG_SSC_THRESHOLD)
                turns += 1.0;
        }}
{stores}
    }}
}}

/* The intent code of one window (see above). */
static inline int chatemg_predict(const short window[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS])
{{
    double f[CHATEMG_FEATURES];
    int best = 0;
    double best_score = 0.0;
    chatemg_features(window, f);
    for (int k = 0; k < CHATEMG_INTENTS; ++k) {{
        double z = chatemg_intercepts[k];
        for (int j = 0; j < CHATEMG_FEATURES; ++j)
            z += chatemg_coef[k][j] * f[j];
        if (k == 0 || z > best_score) {{
            best = k;
            best_score = z;
        }}
    }}
    return chatemg_intents[best];
}}

#endif /* CHATEMG_LDA_H */
"""


def c_compiler() -> list[str] | None:
    """``$CC`` (split as a shell would), else ``cc``, ``gcc`` or ``clang`` on the PATH."""
    if os.environ.get("CC"):
        return shlex.split(os.environ["CC"])
    found = next(filter(None, map(shutil.which, ("cc", "gcc", "clang"))), None)
    return [found] if found else None


_C_MAIN = """\
#include <stdio.h>
#include "chatemg.h"
int main(void)
{
    short w[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS];
    while (fread(w, sizeof w, 1, stdin) == 1)
        printf("%d\\n", chatemg_predict(w));
    return 0;
}
"""


def compiled_intents(header: str, windows: np.ndarray, compiler: list[str]) -> np.ndarray:
    """The header's ``chatemg_predict``, compiled and run on ``windows`` (little-endian int16,
    the layout ``short window[L][8]`` has on the machines chatemg runs on). A compiler or
    program that fails is a :class:`RuntimeError` with its first line of complaint."""
    with tempfile.TemporaryDirectory(prefix="chatemg-export-") as folder:
        (Path(folder) / "chatemg.h").write_text(header)
        (Path(folder) / "main.c").write_text(_C_MAIN)
        program = str(Path(folder) / "predict")
        try:
            subprocess.run(
                [*compiler, "-O1", "-std=c99", "-o", program, "main.c", "-lm"],
                cwd=folder, capture_output=True, check=True, timeout=120,
            )  # fmt: skip
            printed = subprocess.run(
                [program], input=np.asarray(windows, "<i2").tobytes(), capture_output=True,
                check=True, timeout=120,
            ).stdout  # fmt: skip
        except subprocess.CalledProcessError as exc:
            lines = exc.stderr.decode(errors="replace").strip().splitlines()
            raise RuntimeError(lines[0] if lines else f"exit status {exc.returncode}") from None
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise RuntimeError(str(exc)) from None
    return np.array(printed.split(), dtype=np.int64)


def c_intents(spec: dict[str, Any], header: str, windows: np.ndarray) -> tuple[str, np.ndarray]:
    """How the header was checked and its intents for ``windows``: compiled and run
    (:func:`c_compiler`), else, with no compiler or one that fails, its numbers in numpy
    (:func:`header_intents`)."""
    compiler = c_compiler()
    if compiler is not None:
        try:
            intents = compiled_intents(header, windows, compiler)
        except RuntimeError as exc:
            why = f"{Path(compiler[0]).name} failed: {exc}"
        else:
            return f"the C header (compiled with {Path(compiler[0]).name})", intents
    else:
        why = "no C compiler found"
    return f"the C header (its numbers in numpy: {why})", header_intents(spec, header, windows)


def _header_numbers(header: str, name: str) -> np.ndarray:
    """The numbers of the C array ``name`` as the header writes them."""
    body = header.split(f"{name}[CHATEMG_INTENTS]", 1)[1].split("= {", 1)[1].split("};", 1)[0]
    return np.array(re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", body), np.float64)


def header_intents(spec: dict[str, Any], header: str, windows: np.ndarray) -> np.ndarray:
    """The header's arithmetic in numpy on its own numbers, read back from its text: float32
    for the window LDA, float64 for the features LDA (where no C compiler is at hand)."""
    intercepts = _header_numbers(header, "chatemg_intercepts")
    coef = _header_numbers(header, "chatemg_coef").reshape(len(intercepts), -1)
    inputs = lda_inputs(spec, windows)
    if spec.get("format") != FEATURES_JSON_FORMAT:
        inputs, coef, intercepts = (a.astype(np.float32) for a in (inputs, coef, intercepts))
    scores = inputs @ coef.T + intercepts
    return np.asarray(spec["intents"], dtype=np.int64)[np.argmax(scores, axis=1)]
