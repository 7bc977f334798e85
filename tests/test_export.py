"""chatemg-export: a controller's formats predict what the bundle predicts; bundles load without
pickle, and an altered classifier file is refused."""

import json
import re
import shutil
import subprocess
from dataclasses import dataclass

import numpy as np
import pytest
import skops.io as sio

from chatemg.classifiers.linear import LDAClassifier
from chatemg.cli.export import main as export_main
from chatemg.cli.infer import main as infer_main
from chatemg.session.bundle import Bundle, BundleError, _own_class, sha256
from chatemg.session.export import export, lda_predict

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
    "name", ["lda", "lda_shrinkage_two_intents", "rf_finetuned", "transformer"]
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


def test_an_lda_on_window_features_is_not_exported_as_a_window_lda(recording, tmp_path):
    """``lda_features`` is an LDAClassifier whose coefficients weigh features, not samples:
    the window formula would predict wrong intents, so every format refuses it in one line."""
    from chatemg.classifiers.features import FeatureLDAClassifier

    envelope, labels, _ = recording
    x, y = training_set(envelope, labels)
    folder = tmp_path / "bundle"
    Bundle(FeatureLDAClassifier().fit(x, y), "lda_features", LENGTH, {}).save(folder)
    for fmt in ("json", "onnx"):
        with pytest.raises(BundleError, match=r"lda_features|FeatureLDAClassifier"):
            export(Bundle.load(folder), fmt, tmp_path / f"out.{fmt}")
