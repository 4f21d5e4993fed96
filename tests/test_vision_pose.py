"""ViTPose: heatmap decoding against known answers, and a tiny random model through the user code path."""

from __future__ import annotations

import numpy as np
import pytest

from activevital.services.vision.pose import vitpose

INPUT_WH = (192, 256)


def blob_heatmaps(
    centres_xy: np.ndarray, height: int = 64, width: int = 48, sigma: float = 2.0
) -> np.ndarray:
    yy, xx = np.mgrid[0:height, 0:width]
    return np.stack(
        [np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2)) for x, y in centres_xy]
    ).astype(np.float32)


def test_box_is_grown_to_the_model_aspect_and_padded():
    # A 200x400 box is narrower than 192:256 = 0.75, so its width grows to 300; padding 1.25.
    center, size = vitpose.box_center_size((100.0, 50.0, 300.0, 450.0), INPUT_WH)
    np.testing.assert_allclose(center, [200.0, 250.0])
    np.testing.assert_allclose(size, [375.0, 500.0])
    _, wide = vitpose.box_center_size((0.0, 0.0, 600.0, 100.0), INPUT_WH)
    np.testing.assert_allclose(wide, [750.0, 1000.0])
    with pytest.raises(ValueError):
        vitpose.box_center_size((10.0, 0.0, 10.0, 5.0), INPUT_WH)


def test_decode_heatmaps_maps_sub_pixel_peaks_through_the_box():
    # Heatmap 48x64 over the region [12.5, 387.5] x [0, 500]: one heatmap px = 375/47 by 500/63 image px.
    centres = np.array([[23.5, 31.5], [10.3, 20.7], [30.6, 5.2], [40.25, 55.75]])
    points, scores = vitpose.decode_heatmaps(blob_heatmaps(centres), (100.0, 50.0, 300.0, 450.0), INPUT_WH)
    expected = np.column_stack([12.5 + centres[:, 0] * 375.0 / 47.0, centres[:, 1] * 500.0 / 63.0])
    assert points.dtype == np.float32 and points.shape == (4, 2)
    # The middle of the heatmap is the middle of the box.
    np.testing.assert_allclose(expected[0], [200.0, 250.0])
    np.testing.assert_allclose(points, expected, atol=0.01)
    assert scores.shape == (4,) and np.all(scores > 0.8) and np.all(scores <= 1.0)


def test_decode_heatmaps_keeps_the_integer_peak_of_a_flat_map():
    maps = np.zeros((1, 8, 6), dtype=np.float32)
    maps[0, 3, 2] = 1.0
    maps[0, 3, 3] = 1.0  # a plateau: no curvature along x at the first maximum
    points, _ = vitpose.decode_heatmaps(maps, (0.0, 0.0, 5.0, 7.0), (6, 8), padding=1.0)
    assert np.isfinite(points).all()
    assert abs(points[0, 0] - (-0.75 + 2.0 * 7.5 / 5.0)) <= 7.5 / 5.0  # within a heatmap pixel of the peak


def test_decode_heatmaps_agrees_with_the_transformers_post_processing():
    pytest.importorskip("transformers")
    from transformers import VitPoseImageProcessorPil
    from transformers.models.vitpose.image_processing_pil_vitpose import box_to_center_and_scale

    centres = np.array([[10.3, 20.7], [30.6, 5.2], [24.25, 31.75]])
    heatmaps = blob_heatmaps(centres)
    box = (100.0, 50.0, 300.0, 450.0)
    processor = VitPoseImageProcessorPil(size={"height": 256, "width": 192})
    center, scale = box_to_center_and_scale([100.0, 50.0, 200.0, 400.0], image_width=192, image_height=256)
    theirs, _ = processor.keypoints_from_heatmaps(heatmaps[None], center[None], scale[None], kernel=11)
    ours, _ = vitpose.decode_heatmaps(heatmaps, box, INPUT_WH)
    np.testing.assert_allclose(ours, theirs[0], atol=1e-3)


@pytest.fixture(scope="module")
def tiny_model_dir(tmp_path_factory):
    pytest.importorskip("torch")
    pytest.importorskip("transformers")
    path = tmp_path_factory.mktemp("vitpose_tiny")
    vitpose.save_tiny_random_model(path)
    return path


def test_tiny_random_model_loads_like_a_checkpoint_and_estimates(tiny_model_dir):
    estimator = vitpose.VitPoseEstimator(str(tiny_model_dir))
    assert estimator.input_size_wh == (48, 64)
    assert estimator.model.config.num_labels == 17
    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, size=(120, 160, 3), dtype=np.uint8)
    box = (10.0, 5.0, 130.0, 115.0)
    points, scores = estimator.estimate(bgr, box)
    assert points.shape == (17, 2) and points.dtype == np.float32
    assert scores.shape == (17,) and scores.dtype == np.float32
    # Every keypoint lies in the padded region the model saw, give or take the one heatmap pixel
    # (16x12 heatmap) that sub-pixel refinement may step past an edge peak.
    center, size = vitpose.box_center_size(box, estimator.input_size_wh)
    heatmap_px = size / np.array([12 - 1, 16 - 1])
    assert np.all(np.abs(points - center) <= 0.5 * size + heatmap_px + 1e-3)
    # The result is exactly decode_heatmaps of the model's heatmaps: one code path.
    maps = estimator.heatmaps(estimator.preprocess(bgr, box))
    assert maps.shape == (17, 16, 12)
    expected, _ = vitpose.decode_heatmaps(maps, box, estimator.input_size_wh)
    np.testing.assert_allclose(points, expected)


def test_estimator_refuses_a_missing_checkpoint_and_a_bad_dtype(tmp_path, tiny_model_dir):
    from activevital.common.errors import ConfigError, DriverError

    with pytest.raises(DriverError, match="cannot load"):
        vitpose.VitPoseEstimator(str(tmp_path / "nothing-here"))
    with pytest.raises(ConfigError):
        vitpose.VitPoseEstimator(str(tiny_model_dir), dtype="int8")


def test_missing_backend_is_a_driver_error_naming_the_extra(monkeypatch):
    import builtins

    from activevital.common.errors import DriverError

    real_import = builtins.__import__

    def no_torch(name, *args, **kwargs):
        if name == "torch" or name.startswith("torch."):
            raise ImportError("No module named 'torch'", name="torch")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_torch)
    with pytest.raises(DriverError, match=r"activevital\[vision\]"):
        vitpose.VitPoseEstimator("anything")
