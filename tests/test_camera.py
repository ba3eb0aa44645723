"""High-speed camera files: Photron CIH/CIHX + MRAW at 8, 12 and 16 bits and
TIFF stacks, written here from their documented layouts, tracked at their own
depth with the camera's record rate."""
import json

import numpy as np
import pytest

import fantrack
from fantrack import synthetic
from fantrack.cli import main
from fantrack.io.framestore import open_store
from fantrack.io.pointfiles import write_points_json
from fantrack.io.sources import open_frames


@pytest.fixture(scope="module")
def runner():
    """A short runner at 16-bit depth: its 8-bit frames times 257 plus a
    low-order texture that 8 bits would lose."""
    seq = synthetic.runner(length=10, seed=6, size=(160, 160), figure_height=80.0)
    fine = np.random.default_rng(0).integers(0, 200, seq.frames.shape[1:], np.uint16)
    deep = seq.frames.astype(np.uint16) * 250 + fine
    return seq, deep


def pack_12bit(values):
    """Two 12-bit values in three bytes, the first's high bits first (Photron's layout)."""
    v = values.reshape(-1, 2).astype(np.uint16)
    out = np.empty((len(v), 3), np.uint8)
    out[:, 0] = v[:, 0] >> 4
    out[:, 1] = ((v[:, 0] & 0xF) << 4) | (v[:, 1] >> 8)
    out[:, 2] = v[:, 1] & 0xFF
    return out.reshape(-1)


def write_photron(folder, frames, bits, rate=5000, start=-3, xml=False):
    """A .cih (or .cihx) header and its .mraw frames; the header's path."""
    n, h, w = frames.shape
    if bits == 12:
        (folder / "run.mraw").write_bytes(pack_12bit(frames).tobytes())
    else:
        frames.astype(np.uint8 if bits == 8 else "<u2").tofile(folder / "run.mraw")
    if xml:
        path = folder / "run.cihx"
        path.write_bytes(b"\x00\x01binary lead-in" + f"""<?xml version="1.0"?>
<cih><fileInfo><date>2026/12/24</date></fileInfo>
<recordInfo><recordRate>{rate}</recordRate></recordInfo>
<frameInfo><totalFrame>{n}</totalFrame><startFrame>{start}</startFrame></frameInfo>
<imageDataInfo><resolution><width>{w}</width><height>{h}</height></resolution>
<colorInfo><type>Mono</type><bit>{bits}</bit></colorInfo>
<effectiveBit><depth>{min(bits, 12)}</depth><side>Lower</side></effectiveBit></imageDataInfo>
<imageFileInfo><fileFormat>MRaw</fileFormat></imageFileInfo></cih>""".encode())
        return path
    path = folder / "run.cih"
    path.write_text(f"#Camera Information Header\nRecord Rate(fps) : {rate}\n"
                    f"Total Frame : {n}\nStart Frame : {start}\nImage Width : {w}\n"
                    f"Image Height : {h}\nColor Type : Mono\nColor Bit : {bits}\n"
                    f"EffectiveBit Depth : {min(bits, 12)}\nEffectiveBit Side : Lower\n"
                    f"File Format : MRaw\n\nafter the empty line : ignored\n")
    return path


@pytest.mark.parametrize("bits, xml", [(8, False), (12, False), (16, False), (16, True)])
def test_photron_frames_read_back_at_their_depth(tmp_path, runner, bits, xml):
    seq, deep = runner
    frames = {8: seq.frames, 12: deep >> 4, 16: deep}[bits]
    path = write_photron(tmp_path, frames, bits, xml=xml)
    source = open_frames(path)
    got = list(source.grey_frames())
    assert len(got) == len(frames) and all(np.array_equal(a, b) for a, b in zip(got, frames))
    assert got[0].dtype == (np.uint8 if bits == 8 else np.uint16)
    assert source.fps == 5000.0
    assert source.camera["trigger_frame"] == -3 and source.camera["bits"] == bits
    store = open_store(path)                       # the review page's random access
    assert np.array_equal(store.frame(7), frames[7])
    store.close()


def test_a_16_bit_file_is_tracked_at_16_bits_with_the_record_rate(tmp_path, runner):
    seq, deep = runner
    path = write_photron(tmp_path, deep, 16)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    out = tmp_path / "out"
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out", str(out),
                 "--quiet", "--no-pictures"]) == 0
    info = json.loads((out / "result.json").read_text())
    assert info["fps"] == 5000.0 and info["camera"]["record_rate_hz"] == 5000.0
    assert info["camera"]["format"] == "Photron MRAW" and info["camera"]["trigger_frame"] == -3
    # the very tracking of the uint16 frames themselves: never squeezed to 8 bits
    saved, _ = fantrack.Result.load(out / "result.npz")
    direct = fantrack.track(deep, seq.points[0])
    assert np.array_equal(saved.points, direct.points, equal_nan=True)
    squeezed = fantrack.track((deep >> 8).astype(np.uint8), seq.points[0])
    assert not np.array_equal(saved.points, squeezed.points, equal_nan=True)


def test_capture_fps_overrides_the_header_and_says_so(tmp_path, runner, capsys):
    seq, deep = runner
    path = write_photron(tmp_path, seq.frames, 8)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    out = tmp_path / "out"
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out", str(out),
                 "--quiet", "--no-pictures", "--capture-fps", "1000"]) == 0
    assert "--capture-fps 1000 overrides the record rate of the camera's header, 5000" in \
        capsys.readouterr().err
    assert json.loads((out / "result.json").read_text())["fps"] == 1000.0


@pytest.mark.parametrize("spoil, message", [
    ("no mraw", "no run.mraw beside it"),
    ("short", "bytes, but the header announces 10 frames"),
    ("no rate", "the header has no 'Record Rate(fps)'"),
    ("colour", "fantrack reads monochrome MRAW"),
    ("bits", "fantrack reads monochrome MRAW of 8, 12, 16 bits"),
])
def test_a_bad_photron_file_is_one_line(tmp_path, runner, capsys, spoil, message):
    seq, _ = runner
    path = write_photron(tmp_path, seq.frames, 8)
    text = path.read_text()
    if spoil == "no mraw":
        (tmp_path / "run.mraw").unlink()
    elif spoil == "short":
        data = (tmp_path / "run.mraw").read_bytes()
        (tmp_path / "run.mraw").write_bytes(data[:-100])
    elif spoil == "no rate":
        path.write_text(text.replace("Record Rate(fps) : 5000\n", ""))
    elif spoil == "colour":
        path.write_text(text.replace("Color Type : Mono", "Color Type : Color"))
    else:
        path.write_text(text.replace("Color Bit : 8", "Color Bit : 10"))
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out",
                 str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_tiff_stack_is_tracked_page_by_page_at_its_depth(tmp_path, runner):
    tifffile = pytest.importorskip("tifffile")
    seq, deep = runner
    tifffile.imwrite(tmp_path / "run.tif", deep, photometric="minisblack")
    source = open_frames(tmp_path / "run.tif")
    assert source.n_frames == 10 and source.camera["bits"] == 16 and source.fps is None
    got = list(source.grey_frames())
    assert all(np.array_equal(a, b) for a, b in zip(got, deep))
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    out = tmp_path / "out"
    assert main(["track", str(tmp_path / "run.tif"), "--init", str(tmp_path / "run.json"),
                 "--out", str(out), "--quiet", "--no-pictures", "--fps", "2000"]) == 0
    saved, _ = fantrack.Result.load(out / "result.npz")
    assert np.array_equal(saved.points, fantrack.track(deep, seq.points[0]).points,
                          equal_nan=True)


def test_without_tifffile_a_tiff_stack_names_the_extra(tmp_path, runner, monkeypatch, capsys):
    import builtins
    seq, _ = runner
    (tmp_path / "run.tif").write_bytes(b"II*\x00")
    real = builtins.__import__

    def without(name, *args, **kwargs):
        if name == "tifffile":
            raise ImportError("no tifffile")
        return real(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", without)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    assert main(["track", str(tmp_path / "run.tif"), "--init", str(tmp_path / "run.json"),
                 "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert 'needs tifffile: pip install "fantrack[camera]"' in capsys.readouterr().err


def test_12_bit_frames_are_shown_stretched_not_dark(tmp_path, runner):
    import cv2
    from fantrack.io.overlay import write_overlay
    from fantrack.review.views import jpeg
    seq, deep = runner
    twelve = deep >> 4                                   # values up to 4,095 in 16-bit words
    shown = cv2.imdecode(np.frombuffer(jpeg(twelve[0], 0, 90), np.uint8), cv2.IMREAD_GRAYSCALE)
    eight = seq.frames[0].astype(float)
    assert abs(shown.mean() - eight.mean()) < 25 and shown.std() > 0.5 * eight.std()
    result = fantrack.track(twelve, seq.points[0])
    write_overlay(tmp_path / "overlay.mp4", result, twelve)
    capture = cv2.VideoCapture(str(tmp_path / "overlay.mp4"))
    ok, first = capture.read()
    capture.release()
    assert ok and abs(first.mean() - eight.mean()) < 25


# ------------------------------------------------------------------- Phantom
def pack_10bit(values):
    """Four 10-bit values in five bytes, high bits first."""
    v = values.reshape(-1, 4).astype(np.uint64)
    word = (v[:, 0] << 30) | (v[:, 1] << 20) | (v[:, 2] << 10) | v[:, 3]     # 40 bits
    return np.stack([(word >> s) & 0xFF for s in (32, 24, 16, 8, 0)], axis=1).astype(
        np.uint8).reshape(-1)


def write_cine(path, frames, bits, rate=20000, first=-5, flip=0, annotation=24, times=None):
    """A greyscale .cine file from the format's documented layout; with
    ``times`` (s), a time block after the setup."""
    import struct
    n, h, w = frames.shape
    packed = bits in (10, 12)
    setup = bytearray(0x163C)
    struct.pack_into("<HH", setup, 140, 0x5453, 0x163C)
    struct.pack_into("<I", setup, 760, flip)
    struct.pack_into("<I", setup, 768, rate)
    struct.pack_into("<I", setup, 896, bits)
    images = []
    for f in frames:
        stored = f if (flip == 0) == packed else f[::-1]       # plain: bottom row first
        if bits == 8:
            data = stored.astype(np.uint8).tobytes()
        elif bits == 16:
            data = stored.astype("<u2").tobytes()
        elif bits == 12:
            data = pack_12bit(stored).tobytes()
        else:
            data = pack_10bit(stored).tobytes()
        images.append(struct.pack("<I", annotation) + bytes(annotation - 8)
                      + struct.pack("<I", len(data)) + data)
    if times is not None:                      # an exposure block first, then the times
        setup += struct.pack("<IHH", 8 + 4 * n, 1003, 1) + bytes(4 * n)
        whole = np.floor(times)
        stamps = ((whole.astype(np.uint64) + 1_766_534_400) << np.uint64(32)) | \
            np.round((times - whole) * 2 ** 32).astype(np.uint64)
        setup += struct.pack("<IHH", 8 + 8 * n, 1002, 0) + stamps.astype("<u8").tobytes()
    off_bitmap, off_setup = 44, 84
    off_offsets = off_setup + len(setup)
    start = off_offsets + 8 * n
    offsets, at = [], start
    for image in images:
        offsets.append(at)
        at += len(image)
    head = struct.pack("<2sHHHiIiIIIIII", b"CI", 44, 0, 1, first, n, first, n, off_bitmap,
                       off_setup, off_offsets, 0, 1_766_534_400)
    bitmap = struct.pack("<IiiHHIIiiII", 40, w, h, 1, 8 if bits == 8 else 16,
                         0x100 if packed else 0, 0, 0, 0, 0, 0)
    path.write_bytes(head + bitmap + bytes(setup) + struct.pack(f"<{n}q", *offsets)
                     + b"".join(images))
    return path


@pytest.mark.parametrize("bits, flip", [(8, 0), (16, 0), (16, 1), (12, 0), (10, 0), (10, 1)])
def test_cine_frames_read_back_at_their_depth_the_right_way_up(tmp_path, runner, bits, flip):
    seq, deep = runner
    frames = {8: seq.frames, 16: deep, 12: deep >> 4, 10: deep >> 6}[bits]
    path = write_cine(tmp_path / "run.cine", frames, bits, flip=flip)
    source = open_frames(path)
    got = list(source.grey_frames())
    assert all(np.array_equal(a, b) for a, b in zip(got, frames))
    assert got[0].dtype == (np.uint8 if bits == 8 else np.uint16)
    assert source.fps == 20000.0 and source.camera["trigger_frame"] == -5
    assert source.camera["trigger_time"].startswith("2025-12-24T00:00:00")
    store = open_store(path)
    assert np.array_equal(store.frame(9), frames[9])
    store.close()


def test_a_cine_file_is_tracked_with_its_record_rate(tmp_path, runner):
    seq, deep = runner
    path = write_cine(tmp_path / "run.cine", deep >> 4, 12)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    out = tmp_path / "out"
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out", str(out),
                 "--quiet", "--no-pictures"]) == 0
    info = json.loads((out / "result.json").read_text())
    assert info["fps"] == 20000.0 and info["camera"]["format"] == "Phantom CINE"
    saved, _ = fantrack.Result.load(out / "result.npz")
    assert np.array_equal(saved.points, fantrack.track(deep >> 4, seq.points[0]).points,
                          equal_nan=True)


@pytest.mark.parametrize("spoil, message", [
    ("magic", "not a Phantom CINE file"),
    ("colour", "a colour or JPEG-compressed CINE file"),
    ("cut", "cut short"),
    ("setup", "a camera setup fantrack does not know"),
])
def test_a_bad_cine_file_is_one_line(tmp_path, runner, capsys, spoil, message):
    seq, _ = runner
    path = write_cine(tmp_path / "run.cine", seq.frames, 8)
    data = bytearray(path.read_bytes())
    if spoil == "magic":
        data[:2] = b"XX"
    elif spoil == "colour":
        data[4] = 2
    elif spoil == "cut":
        data = data[:-500]
    else:
        data[84 + 140] = 0
    path.write_bytes(bytes(data))
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out",
                 str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err


def test_a_cine_files_own_frame_times_drive_the_kinematics(tmp_path, runner):
    seq, deep = runner
    times = np.arange(10) / 20000.0
    times[5:] += 0.5 / 20000.0                          # one frame came half an interval late
    path = write_cine(tmp_path / "run.cine", seq.frames, 8, times=times)
    source = open_frames(path)
    assert np.allclose(source.frame_times, times, atol=1e-9)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    out = tmp_path / "out"
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out", str(out),
                 "--quiet", "--no-pictures"]) == 0
    info = json.loads((out / "result.json").read_text())
    assert np.allclose(info["frame_times_s"], times, atol=1e-9)
    import csv
    rows = list(csv.DictReader(open(out / "kinematics.csv")))
    assert np.allclose([float(r["time[s]"]) for r in rows], times, atol=1e-9)
    saved, _ = fantrack.Result.load(out / "result.npz")
    from fantrack.io.kinematics import derivatives_at
    from fantrack.io.kinematics_table import measured_positions
    vel, _ = derivatives_at(measured_positions(saved), times)
    head = [float(r["head_vx[px/s]"]) if r["head_vx[px/s]"] else np.nan for r in rows]
    assert np.allclose(head, vel[:, 0, 0], equal_nan=True)
    # an explicit rate overrides the file's times: even steps again
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out",
                 str(tmp_path / "even"), "--quiet", "--no-pictures", "--fps", "20000"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "even" / "kinematics.csv")))
    assert np.allclose([float(r["time[s]"]) for r in rows], np.arange(10) / 20000.0)


def test_the_nwb_file_carries_a_cine_files_own_frame_times(tmp_path, runner):
    from optional import needed
    NWBHDF5IO = needed("pynwb").NWBHDF5IO
    needed("ndx_pose")
    seq, _ = runner
    times = np.arange(10) / 20000.0
    times[5:] += 0.5 / 20000.0
    path = write_cine(tmp_path / "run.cine", seq.frames, 8, times=times)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    out = tmp_path / "out"
    assert main(["track", str(path), "--init", str(tmp_path / "run.json"), "--out", str(out),
                 "--quiet", "--no-pictures"]) == 0
    with NWBHDF5IO(str(out / "points.nwb"), "r") as io:
        series = io.read().processing["behavior"]["PoseEstimation"].pose_estimation_series
        assert np.allclose(series["head"].timestamps[:], times, atol=1e-9)
