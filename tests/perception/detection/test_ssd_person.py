"""The SSDLite person detector's ONNX format and runtime (perception.detection.ssd_person)."""
from pathlib import Path

import numpy as np
import pytest

from perception.detection.ssd_person import FAMILY, INPUT_HW_PX, SsdPersonDetector, is_ssd_person_onnx, letterbox
from perception.errors import WeightsError

REPO = Path(__file__).resolve().parents[3]
SSDLITE = REPO / "assets" / "weights" / "ssdlite_mobilenet_v2_coco.onnx"


@pytest.fixture(scope="module")
def coco_person_onnx(tmp_path_factory):
    """The COCO SSDLite cut to its person channel and exported, not fine-tuned."""
    from perception.detection.ssd_net import make_person_net
    from perception.detection.ssd_person import export_person_onnx
    return export_person_onnx(make_person_net(SSDLITE), tmp_path_factory.mktemp("ssd") / "coco_person.onnx")


def test_letterbox_keeps_the_aspect_and_pads_right_and_bottom():
    img, s = letterbox(np.zeros((360, 640, 3), np.uint8) + 200)
    assert img.shape == (*INPUT_HW_PX, 3) and s == pytest.approx(352 / 360)
    assert img[:, 627:].max() == 127 and img[:352, :625].min() == 200
    img, s = letterbox(np.zeros((1000, 500, 3), np.uint8))
    assert s == pytest.approx(0.352) and img[:, 177:].min() == 127


def test_export_carries_the_family_and_loads(coco_person_onnx):
    assert is_ssd_person_onnx(coco_person_onnx) and not is_ssd_person_onnx(SSDLITE)
    det = SsdPersonDetector(coco_person_onnx, conf=0.3, threads=1)
    assert det.info.family == FAMILY and det.info.input_hw_px == INPUT_HW_PX and det.info.class_name == "person"
    from perception.detection.families import open_detector, sniff_family
    assert sniff_family(coco_person_onnx) == FAMILY
    assert isinstance(open_detector(coco_person_onnx, detector_class="person"), SsdPersonDetector)
    with pytest.raises(WeightsError, match="only class"):
        open_detector(coco_person_onnx, detector_class="car")


@pytest.mark.slow
def test_coco_start_finds_the_people_of_a_street_photo(coco_person_onnx):
    """Even before fine-tuning, the cut-down COCO net finds the bus photo's two whole pedestrians (score > 0.9)."""
    import cv2
    from twin.scenarios.real_photos import bundled_photos
    bus = [p for p in bundled_photos() if p.name == "bus"][0]
    rgb = np.ascontiguousarray(cv2.imread(str(bus.path))[:, :, ::-1])
    boxes = SsdPersonDetector(coco_person_onnx, conf=0.5, threads=1).detect(rgb)
    tall = [b for b in boxes if b.score > 0.9 and b.height_px > 400]
    assert len(tall) >= 2
    assert all(0 <= b.x_min_px < b.x_max_px <= rgb.shape[1] and 0 <= b.y_min_px < b.y_max_px <= rgb.shape[0]
               for b in boxes)


def test_other_onnx_files_are_refused(tmp_path):
    with pytest.raises(WeightsError, match="not an SSDLite person detector"):
        SsdPersonDetector(SSDLITE)
    bad = tmp_path / "x.onnx"
    bad.write_bytes(b"\x08\x01garbage")
    with pytest.raises(WeightsError):
        SsdPersonDetector(bad)
    with pytest.raises(WeightsError):
        SsdPersonDetector(tmp_path / "missing.onnx")
