"""
Frames of the pendulum, drawn by hand in numpy: no window, no plotting library.

:func:`frame` returns an (H, W, 3) uint8 image: the pivot at the centre, y up, the rods
dark and the bobs red, scaled so that l1 + l2 fills 45 % of the width. ``human`` mode
shows the same frames in a matplotlib window (:func:`show`), imported only then.
"""

import math

import numpy as np

SIZE = 400
BACKGROUND = (255, 255, 255)
ROD = (40, 40, 40)
BOB = (200, 30, 30)
PIVOT = (0, 0, 0)


def _segment(image, grid, a, b, radius, color):
    (py, px), (ay, ax), (by, bx) = grid, a, b
    dy, dx = by - ay, bx - ax
    length2 = dx * dx + dy * dy
    if length2 == 0.0:
        s = np.zeros_like(px)
    else:
        s = np.clip(((px - ax) * dx + (py - ay) * dy) / length2, 0.0, 1.0)
    near = (px - ax - s * dx) ** 2 + (py - ay - s * dy) ** 2 <= radius * radius
    image[near] = color


def frame(measured, params, size=SIZE):
    """Return the RGB image, (size, size, 3) uint8, of an absolute state (phi1, phi2, ...)."""
    image = np.empty((size, size, 3), dtype=np.uint8)
    image[:] = BACKGROUND
    scale = 0.45 * size / (params.l1 + params.l2)
    centre = size / 2.0
    phi1, phi2 = measured[0], measured[1]
    # Pixel rows grow downwards: a bob below the pivot (phi = 0) has a larger row.
    elbow = (centre + scale * params.l1 * math.cos(phi1),
             centre + scale * params.l1 * math.sin(phi1))
    tip = (elbow[0] + scale * params.l2 * math.cos(phi2),
           elbow[1] + scale * params.l2 * math.sin(phi2))
    grid = np.mgrid[0:size, 0:size].astype(float)
    width = max(2.0, size / 100.0)
    _segment(image, grid, (centre, centre), elbow, width, ROD)
    _segment(image, grid, elbow, tip, width, ROD)
    _segment(image, grid, elbow, elbow, 3.0 * width, BOB)
    _segment(image, grid, tip, tip, 3.0 * width, BOB)
    _segment(image, grid, (centre, centre), (centre, centre), 1.5 * width, PIVOT)
    return image


def show(image, window=None):
    """Show ``image`` in a matplotlib window; return the window to pass next time."""
    import matplotlib.pyplot as plt
    if window is None:
        plt.ion()
        figure, axes = plt.subplots(figsize=(4, 4))
        axes.set_axis_off()
        window = (figure, axes.imshow(image))
    else:
        window[1].set_data(image)
    window[0].canvas.draw_idle()
    plt.pause(0.001)
    return window


def close(window):
    """Close a window from :func:`show`, if there is one."""
    if window is not None:
        import matplotlib.pyplot as plt
        plt.close(window[0])
