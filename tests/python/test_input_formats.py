"""The package's input formats: grayscale, 16-bit and NV12 arrays go to the engine's own
formats (no conversion in Python), each checked bit for bit against a picture that means the
same in 8-bit RGB, computed by the C++ tool `vkflow flow` from a PNG where it can be (the tool
reads RGB, so it is an independent path through the engine)."""

import numpy as np
import pytest

from package_support import bitwise_equal, cli, golden_images, import_vkflow, small_weights
from training import flow_io

ITERS = 2  # the equalities hold bit for bit at any count


@pytest.fixture(scope="module")
def vkflow():
    return import_vkflow()


@pytest.fixture(scope="module")
def session(vkflow):
    return vkflow.Engine(small_weights()).session()


@pytest.fixture(scope="module")
def gray_pair():
    """The green channel of the golden 128x160 pair: any channel is a valid gray picture."""
    first, second = golden_images()
    return first[:, :, 1].copy(), second[:, :, 1].copy()


def replicated(gray):
    return np.repeat(gray[:, :, None], 3, axis=2)


def test_gray8_is_the_cli_flow_of_the_rgb_picture(vkflow, session, gray_pair, tmp_path):
    paths = []
    for i, gray in enumerate(gray_pair):
        paths.append(tmp_path / f"gray{i}.png")
        vkflow.io.write_png(paths[-1], replicated(gray))
    out = tmp_path / "cli.flo"
    run = cli("flow", *paths, "--weights", small_weights(), "--iters", ITERS, "-o", out)
    assert run.returncode == 0, run.stderr
    gray = session.flow(*gray_pair, iters=ITERS)
    assert bitwise_equal(gray, flow_io.read_flo(str(out)))
    # A crop with padded rows is read in place and means the same.
    wide = [np.pad(g, ((0, 0), (0, 7)), constant_values=99) for g in gray_pair]
    assert wide[0][:, :160].strides[0] == 167
    assert bitwise_equal(gray, session.flow(wide[0][:, :160], wide[1][:, :160], iters=ITERS))


def test_sixteen_bit_times_257_is_the_eight_bit_flow(session, gray_pair):
    gray16 = [g.astype(np.uint16) * 257 for g in gray_pair]
    assert bitwise_equal(session.flow(*gray16, iters=ITERS), session.flow(*gray_pair, iters=ITERS))
    rgb = golden_images()
    rgb16 = [im.astype(np.uint16) * 257 for im in rgb]
    assert bitwise_equal(session.flow(*rgb16, iters=ITERS), session.flow(*rgb, iters=ITERS))
    bgr16 = [np.ascontiguousarray(im[:, :, ::-1]) for im in rgb16]
    assert bitwise_equal(
        session.flow(*bgr16, iters=ITERS, channels="bgr"), session.flow(*rgb, iters=ITERS)
    )
    # Big-endian arrays are read by value, not by byte.
    swapped = [g.astype(">u2") for g in gray16]
    assert bitwise_equal(session.flow(*swapped, iters=ITERS), session.flow(*gray16, iters=ITERS))
    # 16-bit values that are not multiples of 257 reach the device as they are: another flow.
    assert not bitwise_equal(
        session.flow(*[g + 128 for g in gray16], iters=ITERS), session.flow(*gray16, iters=ITERS)
    )


def nv12_black_and_white(gray, stride_pad=0):
    """Y 16 (black) or 235 (white) and neutral chroma: exactly RGB 0 or 255 in BT.601 limited
    range; and that RGB picture."""
    height, width = gray.shape
    bright = gray >= 128
    planes = np.full((height + height // 2, width + stride_pad), 0x5A, dtype=np.uint8)
    planes[:height, :width] = np.where(bright, 235, 16)
    planes[height:, :width] = 128
    return planes[:, :width], replicated(np.where(bright, 255, 0).astype(np.uint8))


def test_nv12_is_the_flow_of_its_rgb_picture(session, gray_pair):
    (nv1, rgb1), (nv2, rgb2) = (nv12_black_and_white(g, stride_pad=6) for g in gray_pair)
    assert nv1.strides[0] == 166  # padded rows, read in place
    nv12 = session.flow(nv1, nv2, iters=ITERS, layout="nv12")
    assert bitwise_equal(nv12, session.flow(rgb1, rgb2, iters=ITERS))
    # The same Y bytes read as gray mean another picture: the format really reaches the engine.
    assert not bitwise_equal(nv12, session.flow(nv1[:128], nv2[:128], iters=ITERS))


def test_refused_inputs_say_why(vkflow, session, gray_pair):
    def refused(*args, **kwargs):
        with pytest.raises(vkflow.Error) as caught:
            session.flow(*args, iters=1, **kwargs)
        assert caught.value.code == vkflow.ErrorCode.kInvalidArgument
        return str(caught.value)

    gray1, gray2 = gray_pair
    rgb1, _ = golden_images()
    assert "give one kind" in refused(gray1, rgb1)
    assert "uint16" in refused(gray1.astype(np.int32), gray2.astype(np.int32))
    assert "(H + H/2) x W uint8" in refused(gray1.astype(np.uint16), gray2, layout="nv12")
    assert "H + H/2 rows" in refused(gray1[:127], gray2[:127], layout="nv12")
    odd = np.zeros((192, 161), dtype=np.uint8)  # 128 + 64 rows, odd width
    assert "even" in refused(odd, odd, layout="nv12")
    assert "layout" in refused(gray1, gray2, layout="yuv")
