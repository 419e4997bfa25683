import inspect

import cv2
import numpy as np
import pytest

from perception.pipeline import RobotPerception, clip_box
from perception.proposals import ProposalConfig, ProposalExtractor


def _scene(light=(1.0, 1.0, 1.0), scale=1.0):
    """A non-square synthetic frame: white sky, beige wall, grey floor, a red car-like
    block and a blue block, lit by a tinted, scaled light."""
    img = np.zeros((96, 128, 3), np.float64)
    img[:30] = 255
    img[30:45] = (200, 194, 184)
    img[45:] = (130, 130, 128)
    img[50:64, 20:50] = (215, 30, 25)
    img[52:66, 80:100] = (30, 60, 210)
    img[30:] *= np.asarray(light) * scale
    return np.clip(img, 0, 255).astype(np.uint8)


def _contains(boxes, box):
    return any(np.allclose(b[:3], box[:3], atol=1) and abs(b[3] - box[3]) <= 4 for b in boxes)


@pytest.mark.parametrize(
    "light, scale",
    [((1, 1, 1), 1.0), ((1.0, 0.75, 0.7), 0.8), ((0.7, 0.85, 1.0), 0.5), ((1, 1, 1), 1.3)],
)
def test_finds_the_coloured_objects_under_changed_light(light, scale):
    boxes = ProposalExtractor()(_scene(light, scale))
    assert len(boxes) == 2
    assert _contains(boxes, (20, 50, 30, 14))
    assert _contains(boxes, (80, 52, 20, 14))


def test_sectors_are_centred_on_the_hue_centre():
    """Two touching blocks of hues 100 and 110 (OpenCV units): with 6 sectors of 30 around
    hue 0 they fall in sectors [75, 105) and [105, 135), two boxes; centred on 105 they
    share the sector [90, 120), one box. Red (hue 0) splits the other way round."""
    hsv = np.zeros((96, 128, 3), np.uint8)
    hsv[..., 2] = 200  # grey background (saturation 0)
    hsv[40:60, 20:50] = (100, 220, 200)
    hsv[40:60, 50:80] = (110, 220, 200)
    img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    assert len(ProposalExtractor()(img)) == 2
    merged = ProposalExtractor(ProposalConfig(hue_centre=105))(img)
    np.testing.assert_array_equal(merged, [[20, 40, 60, 20]])
    hsv[40:60, 20:50, 0], hsv[40:60, 50:80, 0] = 175, 5  # red on both sides of 0
    red = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    assert len(ProposalExtractor()(red)) == 1
    assert len(ProposalExtractor(ProposalConfig(hue_centre=15))(red)) == 2  # [150, 0), [0, 30)
    with pytest.raises(ValueError, match="hue_centre"):
        ProposalConfig(hue_centre=180)


def test_adjacent_objects_of_different_hue_stay_apart():
    img = _scene()
    img[50:64, 50:70] = (240, 220, 20)  # yellow block touching the red one
    boxes = ProposalExtractor()(img)
    assert _contains(boxes, (20, 50, 30, 14)) and _contains(boxes, (50, 50, 20, 14))


def test_background_only_gives_no_box_and_input_is_the_image_only():
    img = _scene()
    img[45:] = (130, 130, 128)
    assert len(ProposalExtractor()(img)) == 0
    params = list(inspect.signature(ProposalExtractor.__call__).parameters)
    assert params == ["self", "image"]


@pytest.mark.parametrize("corner", [(0, 0), (95, 127), (40, 60)])
def test_a_lone_foreground_pixel_gives_no_box(corner):
    # (the foreground's bounding rectangle is then 1 x 1, which OpenCV's compare would
    # take for a scalar)
    img = np.full((96, 128, 3), (130, 130, 128), dtype=np.uint8)
    img[corner] = (220, 20, 20)
    assert ProposalExtractor()(img).shape == (0, 4)
    img[corner[0], min(corner[1] + 1, 127)] = (220, 20, 20)  # 1 x 2
    assert ProposalExtractor()(img).shape == (0, 4)


def test_bad_input_and_config():
    with pytest.raises(ValueError, match="image must be"):
        ProposalExtractor()(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="min_saturation"):
        ProposalConfig(min_saturation=300)


def test_clip_box():
    assert np.allclose(clip_box(np.array([-5.0, 10, 20, 10]), 128, 96), [0, 10, 15, 10])
    assert clip_box(np.array([130.0, 10, 20, 10]), 128, 96) is None


def test_pipeline_scores_batched_equals_per_box(tmp_path):
    from perception.classifier import LinearScoreModel
    from perception.features import HOG_DIM, HS_DIM, feature_parameters

    rng = np.random.default_rng(0)
    hog = LinearScoreModel(
        rng.normal(size=HOG_DIM), 0.1, 1.5, -0.2, "hog", feature_parameters("hog")
    )
    hs = LinearScoreModel(rng.normal(size=HS_DIM), -0.3, 2.0, 0.1, "hs", feature_parameters("hs"))
    perception = RobotPerception((hog, hs))
    img = _scene()
    m = perception.measure(img)
    assert m.tracked_index is None and m.tracking_confidence == 0.0
    for i, box in enumerate(m.boxes):
        single = perception.score(img, box[None, :], perception.proposals.last_hsv)
        assert np.allclose(single[0], m.scores[i])
    perception.start_tracking(img, m.boxes[0])
    m2 = perception.measure(img)
    assert m2.tracked_index == len(m2.boxes) - 1
    assert 0.5 < m2.tracking_confidence <= 1.0


def test_no_tracker_on_a_sliver_and_no_sliver_proposals():
    img = _scene()
    img[50:64, 126:128] = (215, 30, 25)  # a 2-px-wide red sliver at the image edge
    boxes = ProposalExtractor()(img)
    assert all(min(b[2], b[3]) >= 3 for b in boxes)
    perception = RobotPerception(_random_models())
    perception.start_tracking(img, np.array([126.0, 50.0, 1.0, 14.0]))
    assert not perception.tracking


def _random_models(seed=1):
    from perception.classifier import LinearScoreModel
    from perception.features import HOG_DIM, HS_DIM, feature_parameters

    rng = np.random.default_rng(seed)
    return (
        LinearScoreModel(rng.normal(size=HOG_DIM), 0.0, 1.0, 0.0, "hog", feature_parameters("hog")),
        LinearScoreModel(rng.normal(size=HS_DIM), 0.0, 1.0, 0.0, "hs", feature_parameters("hs")),
    )


def _reference_proposals(image, cfg):
    """The stage written plainly: every sector on the whole image, Python filtering."""
    import cv2

    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    fg = cv2.inRange(hsv, (0, cfg.min_saturation, cfg.min_value), (180, 255, 255))
    sky = cv2.inRange(image, (cfg.sky_level,) * 3, (255, 255, 255))
    fg = fg & ~sky
    hue = hsv[..., 0].astype(int)
    sector = (((hue + 90 // cfg.hue_bins) % 180) * cfg.hue_bins) // 180
    kernel = np.ones((cfg.close_px, cfg.close_px), np.uint8)
    boxes = []
    for b in range(cfg.hue_bins):
        mask = np.where((fg > 0) & (sector == b), 255, 0).astype(np.uint8)
        if np.count_nonzero(mask) < cfg.min_area_px:
            continue
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
        _, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for x, y, w, h, area in stats[1:].tolist():
            if area >= cfg.min_area_px and min(w, h) >= cfg.min_side_px:
                boxes.append((x, y, w, h, area))
    boxes.sort(key=lambda r: -r[4])  # stable: ties keep sector, then label order
    out = np.array(boxes[: cfg.max_boxes], dtype=np.float64).reshape(-1, 5)[:, :4]
    return out


@pytest.mark.parametrize(
    "cfg",
    [
        ProposalConfig(),
        ProposalConfig(min_saturation=3),  # the sky mask matters
        ProposalConfig(close_px=5, hue_bins=9, min_area_px=4),
        ProposalConfig(sky_level=200, min_saturation=60, max_boxes=3),
        ProposalConfig(min_area_px=4, min_side_px=2, max_boxes=256),  # many small ties
    ],
)
def test_matches_a_plain_reference_on_noisy_blob_images(cfg):
    # Blobs of random hue on a grey/white background plus heavy noise: many components,
    # many equal areas (ties), blobs at the image border.
    rng = np.random.default_rng(7)
    for _ in range(40):
        img = np.full((96, 128, 3), 130, np.uint8)
        img[: rng.integers(0, 30)] = 255  # sky
        for _ in range(rng.integers(1, 9)):
            x, y = rng.integers(-10, 128), rng.integers(-10, 96)
            w, h = rng.integers(2, 40), rng.integers(2, 30)
            img[max(y, 0) : y + h, max(x, 0) : x + w] = rng.integers(0, 256, 3)
        noisy = np.clip(img.astype(int) + rng.integers(-70, 70, img.shape), 0, 255)
        for image in (img, noisy.astype(np.uint8)):
            np.testing.assert_array_equal(
                ProposalExtractor(cfg)(image), _reference_proposals(image, cfg)
            )


def test_team_measurement_equals_each_robot_alone():
    from perception.pipeline import measure_team

    models = _random_models()
    scenes = [
        _scene(),
        np.ascontiguousarray(_scene()[:, ::-1]),
        np.full((96, 128, 3), 128, np.uint8),
    ]
    team = [RobotPerception(models) for _ in scenes]
    alone = [RobotPerception(models) for _ in scenes]
    for group in (team, alone):
        group[0].start_tracking(scenes[0], np.array([40.0, 40.0, 20.0, 12.0]))
    for _ in range(3):
        together = measure_team(team, scenes)
        for p, img, m in zip(alone, scenes, together, strict=True):
            single = p.measure(img)
            np.testing.assert_array_equal(m.boxes, single.boxes)
            assert (m.tracked_index, m.tracking_confidence) == (
                single.tracked_index,
                single.tracking_confidence,
            )
            # one matrix product for all robots: equal up to float32 rounding
            np.testing.assert_allclose(m.scores, single.scores, atol=1e-5)
    assert together[0].tracked_index is not None and len(together[2].boxes) == 0
    with pytest.raises(ValueError, match="one image per perception"):
        measure_team(team, scenes[:2])
    with pytest.raises(ValueError, match="other models"):
        measure_team([team[0], RobotPerception(_random_models())], scenes[:2])


def test_tracker_reanchors_on_the_proposal_of_its_object_when_it_scores_higher():
    img = _scene()
    red = next(b for b in ProposalExtractor()(img) if b[0] < 60)  # the red block's box
    start = red + np.array([2.0, 1.0, -4.0, -2.0])  # a tracker box a little off (IoU ~0.7)
    for models in (_random_models(seed) for seed in range(6)):
        alone = RobotPerception(models, reanchor_iou=None)
        alone.start_tracking(img, start)
        m = alone.measure(img)
        kcf_box = m.boxes[m.tracked_index]
        np.testing.assert_allclose(kcf_box, start, atol=0.5)  # a still image
        both = alone.score(img, np.vstack([red, kcf_box]), alone.proposals.last_hsv)
        perception = RobotPerception(models, reanchor_iou=0.5)
        perception.start_tracking(img, start)
        m = perception.measure(img)
        assert len(m.boxes) == 2  # the red block is one candidate, the blue one the other
        assert m.tracked_index == 1
        assert m.tracking_confidence == pytest.approx(alone.tracker.confidence)  # KCF's own
        if both[0].sum() >= both[1].sum() + perception.reanchor_margin:  # the proposal wins
            np.testing.assert_array_equal(m.boxes[1], red)
            np.testing.assert_allclose(m.scores[1], both[0], atol=1e-6)
            np.testing.assert_allclose(perception.tracker.box, red)
        else:
            np.testing.assert_array_equal(m.boxes[1], kcf_box)
            np.testing.assert_allclose(m.scores[1], both[1], atol=1e-6)


def test_settle_keeps_the_higher_scoring_of_proposal_and_kcf_box():
    img = _scene()
    boxes = np.array([[80.0, 52, 20, 14], [20.0, 50, 30, 16], [22.0, 51, 26, 14]])
    # KCF box scores 0.25 + 0.0; the proposal must reach 0.25 + margin.
    for margin, proposal_scores, kept in (
        (0.0, (0.25, 0.0), 1),
        (0.0, (0.25, -0.01), 2),
        (0.5, (0.5, 0.25), 1),
        (0.5, (0.5, 0.2), 2),
        (0.0, (-0.2, 0.1), 2),
    ):
        perception = RobotPerception(_random_models(), reanchor_margin=margin)
        perception.start_tracking(img, boxes[2])
        scores = np.array([[0.9, 0.9], proposal_scores, [0.25, 0.0]])
        b, s = perception._settle(img, boxes, scores)
        np.testing.assert_array_equal(b, boxes[[0, kept]])
        np.testing.assert_array_equal(s, scores[[0, kept]])
        np.testing.assert_allclose(perception.tracker.box, boxes[kept])  # restarted or not


def test_tracker_keeps_its_box_when_the_overlap_is_under_the_threshold():
    img = _scene()
    red = next(b for b in ProposalExtractor()(img) if b[0] < 60)
    half = np.array([red[0], red[1], red[2] / 2, red[3]])  # IoU 0.5 with the proposal
    perception = RobotPerception(_random_models(), reanchor_iou=0.6)
    perception.start_tracking(img, half)
    m = perception.measure(img)
    assert len(m.boxes) == 2  # IoU >= 0.2: still the same object, dropped as a duplicate
    np.testing.assert_allclose(m.boxes[m.tracked_index], half, atol=0.5)


@pytest.mark.parametrize(
    "name, value",
    [
        ("reanchor_iou", 0.0),
        ("reanchor_iou", -0.1),
        ("reanchor_iou", 1.5),
        ("reanchor_iou", True),
        ("reanchor_iou", "0.5"),
        ("reanchor_iou", float("nan")),
        ("reanchor_margin", -0.1),
        ("reanchor_margin", 5.0),
        ("reanchor_margin", None),
        ("reanchor_margin", float("nan")),
    ],
)
def test_reanchor_settings_are_validated(name, value):
    with pytest.raises(ValueError, match=name) as info:
        RobotPerception(_random_models(), **{name: value})
    assert repr(value) in str(info.value)


def test_perception_follows_its_models_target_hue():
    """Models of a blue target (hue anchor 112): the H-S histograms are taken with hue
    offset (6 - 112) mod 180 = 74 and the proposal sectors centred on 112; switching to
    the default red models (anchor 0) brings back offset 6 and sectors around 0."""
    from perception.classifier import LinearScoreModel
    from perception.features import HOG_DIM, HS_DIM, extract_features, feature_parameters
    from perception.target import TargetSpec

    rng = np.random.default_rng(4)
    blue = TargetSpec((0.1, 0.3, 0.85))
    models = (
        LinearScoreModel(rng.normal(size=HOG_DIM), 0.0, 1.0, 0.0, "hog", target=blue),
        LinearScoreModel(
            rng.normal(size=HS_DIM), 0.1, 1.5, 0.0, "hs", feature_parameters("hs", 74), target=blue
        ),
    )
    perception = RobotPerception(models)
    assert perception.hue_offset == 74 and perception.proposals.config.hue_centre == 112
    image = _scene()
    m = perception.measure(image)
    assert len(m.boxes) == 2
    _, hs = extract_features(image, m.boxes, hue_offset=74)
    np.testing.assert_array_equal(m.scores[:, 1], models[1].score(hs))
    _, hs_red_bins = extract_features(image, m.boxes)
    assert not np.array_equal(hs, hs_red_bins)  # the offset matters
    red = tuple(
        LinearScoreModel(mod.weights, 0.0, 1.0, 0.0, mod.feature, feature_parameters(mod.feature))
        for mod in models
    )
    perception.use_models(red)
    assert perception.hue_offset == 6 and perception.proposals.config.hue_centre == 0
    # a given proposal config is kept whatever the models' target
    fixed = RobotPerception(models, proposal_config=ProposalConfig(hue_centre=3))
    assert fixed.proposals.config.hue_centre == 3 and fixed.hue_offset == 74
