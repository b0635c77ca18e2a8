"""Test images for the viewil_vision detectors, drawn with OpenCV in RGB: shapes of known colour at known places."""

from __future__ import annotations

import numpy as np

W, H = 640, 480
GREY = (110, 110, 110)
GLOVE = (40, 180, 60)  # HSV about (64, 198, 180): inside the marker's default green
PALM = (13, 178, 204)  # the simulated glove's palm patch, rgba (0.05, 0.70, 0.80): inside the marker's palm cyan
RED = (217, 20, 20)  # the simulated cup, rgba (0.85, 0.08, 0.08)
ORANGE = (230, 110, 20)  # hue about 13: the distractor nearest the cup's hue
YELLOW = (220, 200, 30)
BLUE = (30, 60, 200)
PURPLE = (150, 40, 200)
SKIN = (224, 172, 138)


def canvas(width: int = W, height: int = H, rgb: tuple[int, int, int] = GREY) -> np.ndarray:
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = rgb
    return img


def rect(img: np.ndarray, box: tuple[int, int, int, int], rgb: tuple[int, int, int]) -> np.ndarray:
    """Fill columns x0..x1-1 and rows y0..y1-1 (box in pixel edges, as the detectors report it)."""
    x0, y0, x1, y1 = box
    img[y0:y1, x0:x1] = rgb
    return img


def disc(img: np.ndarray, centre: tuple[float, float], radius: float, rgb: tuple[int, int, int]) -> np.ndarray:
    """Fill the pixels whose centres (u + 0.5, v + 0.5) lie within ``radius`` of ``centre``."""
    h, w = img.shape[:2]
    vv, uu = np.mgrid[0:h, 0:w] + 0.5
    img[(uu - centre[0]) ** 2 + (vv - centre[1]) ** 2 <= radius**2] = rgb
    return img


def noisy(img: np.ndarray, std: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(img.astype(np.float64) + rng.normal(0.0, std, img.shape), 0, 255).astype(np.uint8)


def truth_box(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], dtype=np.float64)


def truth_centroid(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean() + 0.5, rows.mean() + 0.5])


# the test colours are what the tests say they are (OpenCV's HSV scale) ------------------------------------------------
def hsv(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    import cv2

    h, s, v = cv2.cvtColor(np.array([[rgb]], dtype=np.uint8), cv2.COLOR_RGB2HSV)[0, 0]
    return int(h), int(s), int(v)


def test_the_test_colours_have_the_hues_the_palette_expects():
    assert hsv(RED)[0] in (0, 179) and hsv(RED)[1] > 200
    assert 9 <= hsv(ORANGE)[0] <= 20
    assert 22 <= hsv(YELLOW)[0] <= 35
    assert 100 <= hsv(BLUE)[0] <= 130
    assert 135 <= hsv(PURPLE)[0] <= 160
    assert 40 <= hsv(GLOVE)[0] <= 85
    assert 87 <= hsv(PALM)[0] <= 98 and hsv(PALM)[1] > 90
    assert hsv(SKIN)[1] < 120 and hsv(GREY)[1] == 0


def test_the_drawing_helpers_cover_the_pixels_they_say():
    img = rect(canvas(20, 10), (2, 3, 7, 9), RED)
    mask = np.all(img == RED, axis=2)
    np.testing.assert_array_equal(truth_box(mask), [2, 3, 7, 9])
    np.testing.assert_allclose(truth_centroid(mask), [4.5, 6.0])
    d = np.all(disc(canvas(40, 40), (20.0, 20.0), 8.0, RED) == RED, axis=2)
    np.testing.assert_allclose(truth_centroid(d), [20.0, 20.0])
