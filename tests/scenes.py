"""Small hand-made scenes with known answers for the tracker's paths."""
import numpy as np

PATCH = 21


def patch(seed=0):
    """A 21x21 texture of independent pixels: sharp NCC peak, low autocorrelation."""
    return np.random.default_rng(seed).uniform(0, 255, (PATCH, PATCH))


def frame_with(rng, centres, shape=(80, 140), noise=20.0, tex=None):
    """Noise background with the patch pasted, noisy, at each integer (x, y) centre."""
    tex = patch() if tex is None else tex
    img = rng.uniform(0, 255, shape)
    h = PATCH // 2
    for x, y in centres:
        img[y - h:y + h + 1, x - h:x + h + 1] = tex + rng.normal(0, noise, tex.shape)
    return np.clip(img, 0, 255)


def moving_patch(positions, seed=1, shape=(80, 140), noise=20.0, change_at=None):
    """Frames in which the patch sits at positions[t] (None: absent).

    From frame ``change_at`` on, the patch has another texture: the abrupt
    change of appearance that no matching can follow.
    """
    rng = np.random.default_rng(seed)
    before, after = patch(0), patch(99)
    return np.stack([
        frame_with(rng, [] if p is None else [p], shape, noise,
                   after if change_at is not None and t >= change_at else before)
        for t, p in enumerate(positions)])


def write_mp4(path, frames, fps):
    """Grey frames (T, H, W) uint8 written to ``path`` as an MPEG-4 (mp4v) video."""
    import cv2
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps,
                             frames[0].shape[::-1])
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    writer.release()
