"""LDA on window features: the features on a hand-made window, and the classifier's settings."""

import math

import mlflow
import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from chatemg.classifiers.features import FeatureLDAClassifier, ssc, window_features

from builders import bench, make_windows


def hand_window() -> np.ndarray:
    """One 4-step window: channel 0 is 1 3 2 2, channel 2 is 5 1 5 1, channel 7 is 0 9 0 9."""
    x = np.zeros((1, 4, 8), dtype=np.int16)
    x[0, :, 0] = [1, 3, 2, 2]
    x[0, :, 2] = [5, 1, 5, 1]
    x[0, :, 7] = [0, 9, 0, 9]
    return x


def test_the_features_of_a_hand_made_window():
    f = window_features(hand_window())
    assert f.shape == (1, 32)  # MAV, RMS, WL, SSC of each of 8 channels, feature-major
    mav, rms, wl, ssc_ = f[0].reshape(4, 8)
    np.testing.assert_allclose(mav[[0, 1, 2, 7]], [2.0, 0.0, 3.0, 4.5])
    # (1 + 9 + 4 + 4) / 4 = 4.5; (25 + 1 + 25 + 1) / 4 = 13; (81 + 81) / 4 = 40.5
    np.testing.assert_allclose(
        rms[[0, 1, 2, 7]], [math.sqrt(4.5), 0.0, math.sqrt(13), math.sqrt(40.5)]
    )
    np.testing.assert_allclose(wl[[0, 1, 2, 7]], [2 + 1 + 0, 0.0, 4 * 3, 9 * 3])
    # channel 0: at step 2 (3-1)(3-2) = 2 counts, at step 3 (2-3)(2-2) = 0 does not (a flat);
    # channel 2: 16 and 16; channel 7: 81 and 81; the silent channel none
    np.testing.assert_array_equal(ssc_[[0, 1, 2, 7]], [1, 0, 2, 2])


def test_the_slope_sign_threshold_is_libemgs_product_rule():
    x = hand_window().astype(np.float64)
    np.testing.assert_array_equal(ssc(x, threshold=2)[0, [0, 2, 7]], [1, 2, 2])  # 2 >= 2
    np.testing.assert_array_equal(ssc(x, threshold=3)[0, [0, 2, 7]], [0, 2, 2])
    np.testing.assert_array_equal(ssc(x, threshold=17)[0, [0, 2, 7]], [0, 0, 2])
    # threshold 0 (LibEMG's default) counts the flat at channel 0 and every step of a silent one
    np.testing.assert_array_equal(ssc(x, threshold=0)[0, [0, 1]], [2, 2])


def test_a_subset_of_features_in_the_order_given():
    f = window_features(hand_window(), ("WL", "MAV"))
    np.testing.assert_allclose(f[0, [0, 8, 2, 10]], [3.0, 2.0, 12.0, 3.0])


def test_the_classifier_sees_the_features_and_checks_its_settings():
    x, y = make_windows(120, seed=0)
    classifier = FeatureLDAClassifier(shrinkage="auto", features=["mav", "wl"]).fit(x, y)
    assert classifier.features == ("MAV", "WL") and classifier.model_.means_.shape == (3, 16)
    xq, yq = make_windows(120, seed=1)
    assert np.mean(classifier.predict(xq) == yq) >= 0.9
    for bad in (("MAV", "ZC"), (), ("RMS", "RMS")):
        with pytest.raises(ValueError, match="features must be distinct names"):
            FeatureLDAClassifier(features=bad)


def test_lda_features_runs_a_smoke_job(tmp_path):
    """``classifier=lda_features`` composes in ``experiment=smoke`` and one of its jobs (Self,
    no generators) finishes; its per-recording table has what a patient feels, since the
    simulator's recordings are continuous. The whole smoke sweep runs it with every method."""
    result = bench(
        tmp_path, "experiment=smoke", "hydra.mode=RUN", "method=self", "classifier=lda_features"
    )
    assert result.returncode == 0, result.stderr[-3000:]
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/m.db")
    (run,) = (row for _, row in mlflow.search_runs(experiment_names=["chatemg"]).iterrows())
    assert run["status"] == "FINISHED" and run["tags.classifier"] == "lda_features"
    assert run["tags.classifier_label"] == "LDA (features)"
    assert run["metrics.accuracy"] > 0.5  # chance is 1/3
    path = MlflowClient(tracking_uri=f"sqlite:///{tmp_path}/m.db").download_artifacts(
        run["run_id"], "results/recordings.csv", str(tmp_path)
    )
    table = pd.read_csv(path)
    assert np.isfinite(table[["onset_latency_ms", "false_activations_per_min"]]).all().all()
    assert run["metrics.onset_latency_ms"] == pytest.approx(table["onset_latency_ms"].mean())
