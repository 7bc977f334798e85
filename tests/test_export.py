"""chatemg-export: a controller's formats predict what the bundle predicts, checked by the export
itself before it writes; bundles load without pickle, and an altered classifier file is
refused."""

import json
import re
import shutil
import subprocess
from dataclasses import dataclass

import numpy as np
import pytest
import skops.io as sio

from chatemg.classifiers.features import FeatureLDAClassifier
from chatemg.classifiers.linear import LDAClassifier
from chatemg.cli.export import main as export_main
from chatemg.cli.infer import main as infer_main
from chatemg.session import export as export_module
from chatemg.session.bundle import Bundle, BundleError, _own_class, sha256
from chatemg.session.export import (
    FEATURES_JSON_FORMAT,
    check_batch,
    lda_predict,
    lda_spec,
)

from builders import (
    envelope_for,
    protocol_labels,
    small_forest,
    tiny_transformer,
    write_authors_csv,
)

LENGTH = 64


@pytest.fixture(scope="module")
def recording() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A simulated recording (envelope, labels) and its windows every 5 steps, as a replay."""
    labels = protocol_labels()
    envelope = envelope_for(labels).astype(np.int16)
    windows = np.stack(
        [envelope[s - LENGTH + 1 : s + 1] for s in range(LENGTH - 1, len(labels), 5)]
    )
    return envelope, labels, windows


def training_set(envelope, labels, n=300, seed=0):
    starts = np.random.default_rng(seed).integers(0, len(labels) - LENGTH, n)
    return np.stack([envelope[s : s + LENGTH] for s in starts]), labels[starts + LENGTH - 1]


def trained(name, envelope, labels):
    x, y = training_set(envelope, labels)
    if name == "lda":
        return LDAClassifier().fit(x, y)
    if name == "lda_shrinkage_two_intents":  # an intent absent: the export's absent row
        keep = y != 2
        return LDAClassifier(shrinkage="auto").fit(x[keep], y[keep])
    if name == "lda_features":  # classifier=lda_features: MAV, RMS, WL, SSC, shrinkage auto
        return FeatureLDAClassifier(shrinkage="auto").fit(x, y)
    if name == "lda_features_finetuned":  # three of the features, svd, mean-adaptive
        px, py = training_set(envelope, labels, 200, seed=1)
        features = ("WL", "SSC", "MAV")
        return FeatureLDAClassifier(features=features).pretrain(px, py).adapt(x[:150], y[:150])
    if name == "rf_finetuned":  # two forests, the support one without "close"
        px, py = training_set(envelope, labels, 200, seed=1)
        keep = y[:150] != 2
        return (
            small_forest(n_estimators=7, adapt_trees=5)
            .pretrain(px, py)
            .adapt(x[:150][keep], y[:150][keep])
        )
    return tiny_transformer(max_epochs=4, lr=3e-3, val_fraction=0.0).fit(x, y)


@pytest.fixture(scope="module")
def saved(recording, tmp_path_factory):
    """Bundles of each classifier, saved and loaded again: (loaded bundle, its folder)."""
    envelope, labels, _ = recording
    made = {}

    def get(name):
        if name not in made:
            folder = tmp_path_factory.mktemp(name) / "bundle"
            Bundle(trained(name, envelope, labels), name, LENGTH, {"recipe": "test"}).save(folder)
            made[name] = Bundle.load(folder), folder
        return made[name]

    return get


def onnx_intents(path, windows):
    ort = pytest.importorskip("onnxruntime")
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    probabilities, intents = session.run(None, {"windows": windows.astype(np.float32)})
    np.testing.assert_array_equal(intents, np.argmax(probabilities, axis=1))
    return intents


@pytest.mark.parametrize(
    "name",
    [
        "lda",
        "lda_shrinkage_two_intents",
        "lda_features",
        "lda_features_finetuned",
        "rf_finetuned",
        "transformer",
    ],
)
def test_onnxruntime_predicts_what_the_bundle_predicts(name, saved, recording, tmp_path, capsys):
    bundle, folder = saved(name)
    windows = recording[2]
    out = tmp_path / "c.onnx"
    assert export_main([str(folder), "--format", "onnx", "--out", str(out)]) == 0, (
        capsys.readouterr().err
    )
    expected = bundle.predict(windows)
    assert len(np.unique(expected)) >= 2  # a classifier that learnt something
    np.testing.assert_array_equal(onnx_intents(out, windows), expected)


@pytest.mark.parametrize("name", ["lda", "lda_shrinkage_two_intents"])
def test_the_json_formula_and_the_c_header_predict_what_the_bundle_predicts(
    name, saved, recording, tmp_path, capsys
):
    bundle, folder = saved(name)
    windows = recording[2]
    out = tmp_path / "lda.json"
    assert export_main([str(folder), "--format", "json", "--out", str(out)]) == 0
    assert str(tmp_path / "lda.h") in capsys.readouterr().out
    spec = json.loads(out.read_text())
    assert np.shape(spec["coef"]) == (3, LENGTH * 8) and len(spec["intercepts"]) == 3
    assert spec["preprocessing"] == {"recipe": "test"} and spec["window_length"] == LENGTH
    assert spec["labels"] == {"0": "relax", "1": "open", "2": "close"}
    np.testing.assert_array_equal(lda_predict(spec, windows), bundle.predict(windows))

    header = (tmp_path / "lda.h").read_text()
    body = header.split("chatemg_coef[CHATEMG_INTENTS][CHATEMG_FEATURES] = {")[1].split("};")[0]
    numbers = np.array([float(v) for v in re.findall(r"(-?[\d.e+-]+)f", body)], np.float32)
    np.testing.assert_array_equal(numbers, np.asarray(spec["coef"], np.float32).ravel())


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) to build the header")
@pytest.mark.parametrize("name", ["lda", "lda_shrinkage_two_intents"])
def test_the_c_headers_predict_function_compiled_predicts_what_the_bundle_predicts(
    name, saved, recording, tmp_path
):
    bundle, folder = saved(name)
    windows = recording[2]
    assert export_main([str(folder), "--format", "json", "--out", str(tmp_path / "lda.json")]) == 0
    compiler = shutil.which("cc")
    # the header's predict function, compiled, on the recording's windows read from stdin
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "lda.h"\n'
        "int main(void) { short w[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS];\n"
        '  while (fread(w, sizeof w, 1, stdin) == 1) printf("%d\\n", chatemg_predict(w));\n'
        "  return 0; }\n"
    )
    subprocess.run(
        [compiler, "-O1", "-std=c99", "-o", str(tmp_path / "predict"), str(tmp_path / "main.c")],
        check=True, cwd=tmp_path,
    )  # fmt: skip
    printed = subprocess.run(
        [str(tmp_path / "predict")], input=windows.astype("<i2").tobytes(),
        capture_output=True, check=True,
    ).stdout.split()  # fmt: skip
    agree = np.mean(np.array(printed, dtype=np.int64) == bundle.predict(windows))
    assert agree >= 0.99  # float32 sums against the bundle's float64: ties may round apart


def test_the_json_export_is_for_lda_only(saved, tmp_path, capsys):
    _, folder = saved("rf_finetuned")
    assert export_main([str(folder), "--format", "json", "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "use --format onnx" in err


def copy_of(folder, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    return copy


@pytest.mark.parametrize("name", ["lda", "transformer"])
def test_a_bundle_with_an_altered_classifier_file_is_refused(
    name, saved, recording, tmp_path, capsys
):
    _, folder = saved(name)
    for altered in (
        ("classifier.skops", "network.npz") if name == "transformer" else ("classifier.skops",)
    ):
        copy = copy_of(folder, tmp_path / altered)
        data = bytearray((copy / altered).read_bytes())
        data[len(data) // 2] ^= 0x01
        (copy / altered).write_bytes(bytes(data))
        with pytest.raises(BundleError, match=f"{altered} does not match the SHA-256"):
            Bundle.load(copy)
        csv = write_authors_csv(tmp_path / altered / "rec.csv", recording[1], recording[0])
        assert infer_main([str(copy), str(csv), "--out", str(tmp_path / "p.csv")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "does not match the SHA-256" in err
        assert export_main([str(copy), "--format", "onnx", "--out", str(tmp_path / "x")]) == 2
        assert "does not match the SHA-256" in capsys.readouterr().err


@dataclass
class Payload:
    """A type no bundle holds: what a crafted classifier file would carry."""

    command: str = "echo owned"


def test_a_classifier_file_with_an_untrusted_type_is_refused_even_with_its_hash(saved, tmp_path):
    _, folder = saved("lda")
    copy = copy_of(folder, tmp_path)
    sio.dump(Payload(), copy / "classifier.skops")
    meta = json.loads((copy / "bundle.json").read_text())
    meta["files"]["classifier.skops"] = sha256(copy / "classifier.skops")  # hash rewritten too
    (copy / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match=r"types chatemg does not trust \(test_export.Payload\)"):
        Bundle.load(copy)


def test_a_pickled_format_1_bundle_is_refused_with_what_to_do(tmp_path):
    (tmp_path / "bundle.json").write_text(json.dumps({"format": 1}))
    (tmp_path / "classifier.pkl").write_bytes(b"not loaded")
    with pytest.raises(BundleError, match=r"format 1 .*pickled.*re-run chatemg-adapt"):
        Bundle.load(tmp_path)


def test_a_bundle_without_recorded_hashes_is_refused(saved, tmp_path):
    _, folder = saved("lda")
    copy = copy_of(folder, tmp_path)
    meta = json.loads((copy / "bundle.json").read_text())
    del meta["files"]
    (copy / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="records no SHA-256"):
        Bundle.load(copy)


def test_only_classes_the_classifiers_package_defines_are_trusted():
    assert _own_class("chatemg.classifiers.linear.LDAClassifier")
    assert _own_class("chatemg.classifiers.shrinkage.ShrinkageLDA")
    assert not _own_class("chatemg.classifiers.transformer.DataLoader")  # imported, not defined
    assert not _own_class("chatemg.classifiers.linear.np")
    assert not _own_class("chatemg.classifiersx.Payload")
    assert not _own_class("chatemg.session.bundle.Bundle")


def test_an_lda_on_window_features_exports_its_features_not_the_window_formula(saved):
    """``lda_features`` is an LDAClassifier whose coefficients weigh features, not samples:
    its JSON names the features and carries 3 x 32 coefficients, which the window formula
    (scaling, time-major flattening) would apply to the wrong numbers."""
    bundle, _ = saved("lda_features")
    spec = lda_spec(bundle)
    assert spec["format"] == FEATURES_JSON_FORMAT and "scaling" not in spec
    assert spec["features"] == ["MAV", "RMS", "WL", "SSC"] and spec["ssc_threshold"] == 1.0
    assert set(spec["definitions"]) == {"MAV", "RMS", "WL", "SSC"}
    assert np.shape(spec["coef"]) == (3, 4 * 8) and len(spec["intercepts"]) == 3


def compile_header(header_path, tmp_path):
    """The header's predict function, compiled: a program reading windows from stdin."""
    compiler = shutil.which("cc")
    if compiler is None:
        return None
    (tmp_path / "main.c").write_text(
        f'#include <stdio.h>\n#include "{header_path.name}"\n'
        "int main(void) { short w[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS];\n"
        '  while (fread(w, sizeof w, 1, stdin) == 1) printf("%d\\n", chatemg_predict(w));\n'
        "  return 0; }\n"
    )
    program = tmp_path / "predict"
    subprocess.run(
        [compiler, "-O1", "-std=c99", "-Wall", "-Werror", "-o", str(program),
         str(tmp_path / "main.c"), "-lm"],
        check=True, cwd=header_path.parent,
    )  # fmt: skip
    return program


@pytest.mark.parametrize("name", ["lda_features", "lda_features_finetuned"])
def test_the_features_json_and_c_header_predict_exactly_what_the_bundle_predicts(
    name, saved, recording, tmp_path, capsys
):
    """Features of integer windows are exact in float64, so the JSON formula and the compiled
    header (double throughout, the JSON's numbers exactly) agree on every window."""
    bundle, folder = saved(name)
    windows = recording[2]
    out = tmp_path / "features.json"
    assert export_main([str(folder), "--format", "json", "--out", str(out)]) == 0
    assert str(tmp_path / "features.h") in capsys.readouterr().out
    spec = json.loads(out.read_text())
    assert spec["format"] == FEATURES_JSON_FORMAT and spec["preprocessing"] == {"recipe": "test"}
    expected = bundle.predict(windows)
    assert len(np.unique(expected)) >= 2
    np.testing.assert_array_equal(lda_predict(spec, windows), expected)

    header = (tmp_path / "features.h").read_text()
    np.testing.assert_array_equal(
        export_module._header_numbers(header, "chatemg_coef"), np.ravel(spec["coef"])
    )
    program = compile_header(tmp_path / "features.h", tmp_path)
    if program is None:
        return
    printed = subprocess.run(
        [str(program)], input=windows.astype("<i2").tobytes(), capture_output=True, check=True
    ).stdout.split()
    np.testing.assert_array_equal(np.array(printed, dtype=np.int64), expected)


@pytest.mark.parametrize("name", ["lda", "lda_features"])
@pytest.mark.parametrize("fmt", ["json", "c", "onnx"])
def test_an_export_that_predicts_unlike_the_bundle_is_one_line_and_writes_nothing(
    name, fmt, saved, tmp_path, capsys, monkeypatch
):
    """The parity check runs at export time: coefficients swapped between two intents (an
    exporter bug) make every format fail, naming the bundle, before any file is written."""
    _, folder = saved(name)
    weights = export_module.lda_weights

    def swapped(classifier):
        coef, intercepts = weights(classifier)
        return coef[[1, 0, 2]], intercepts[[1, 0, 2]]

    monkeypatch.setattr(export_module, "lda_weights", swapped)
    out = tmp_path / f"x.{fmt}"
    assert export_main([str(folder), "--format", fmt, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"chatemg-export: error: {folder}: ")
    assert re.search(r"predicts \d+ of 256 check windows unlike the bundle", err[0])
    assert err[0].endswith("nothing written")
    assert not list(tmp_path.glob("x.*"))


@pytest.mark.parametrize(
    ("compiler", "said"), [(None, "no C compiler found"), (["false"], "false failed")]
)
def test_without_a_working_c_compiler_the_header_is_checked_on_its_own_numbers(
    compiler, said, saved, tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr(export_module, "c_compiler", lambda: compiler)
    for name in ("lda", "lda_features"):
        _, folder = saved(name)
        out = tmp_path / f"{name}.h"
        assert export_main([str(folder), "--format", "c", "--out", str(out)]) == 0
        assert f"the C header (its numbers in numpy: {said}" in capsys.readouterr().out
        bundle = Bundle.load(folder)
        windows = check_batch(LENGTH)
        agree = export_module.header_intents(lda_spec(bundle), out.read_text(), windows)
        assert np.mean(agree == bundle.predict(windows)) >= 0.99


@pytest.mark.parametrize("name", ["lda", "lda_features", "rf_finetuned"])
def test_the_check_batch_makes_the_bundle_call_every_intent(name, saved):
    """A check on windows the bundle calls one intent would miss a swapped row: the batch
    spans rest and activity on every channel group."""
    bundle, _ = saved(name)
    windows = check_batch(LENGTH)
    assert windows.shape == (256, LENGTH, 8) and windows.dtype == np.int16
    assert windows.min() >= 0 and windows.max() <= 999
    np.testing.assert_array_equal(windows, check_batch(LENGTH))  # seeded
    counts = np.bincount(bundle.predict(windows), minlength=3)
    assert (counts >= 10).all(), counts


def test_a_near_tie_may_differ_and_is_counted(capsys):
    proba = np.array([[0.4999, 0.5001, 0.0], [0.1, 0.2, 0.7]])
    parity = export_module.compare("b", "the JSON formula", proba, np.array([0, 2]))
    assert parity.ties == 1 and "1 near-tie apart" in parity.line()
    with pytest.raises(BundleError, match=r"^b: the JSON formula predicts 1 of 2 check windows"):
        export_module.compare("b", "the JSON formula", proba, np.array([1, 1]))
