"""Session.bidirectional, the binding of Session::estimate_bidirectional: forward, backward and
the consistency mask equal, bit for bit, what `vkflow flow --backward --consistency` writes for
the same PNGs (the C++ tool, reading the mask back from its picture), and the backward flow is
the forward flow of the swapped pair."""

import numpy as np
import pytest

from package_support import bitwise_equal, cli, golden_images, import_vkflow, small_weights
from training import flow_io

ITERS = 2


@pytest.fixture(scope="module")
def vkflow():
    return import_vkflow()


@pytest.fixture(scope="module")
def session(vkflow):
    return vkflow.Engine(small_weights()).session()


def test_equals_the_cli_bitwise(vkflow, session, tmp_path):
    first, second = golden_images("130x197")
    paths = [tmp_path / "a.png", tmp_path / "b.png"]
    for path, image in zip(paths, (first, second)):
        vkflow.io.write_png(path, image)
    forward_file, backward_file, mask_file = (tmp_path / n for n in ("f.flo", "b.flo", "m.png"))
    thresholds = ["--consistency-alpha", "0.02", "--consistency-beta", "1"]
    run = cli(
        "flow",
        *paths,
        "--weights",
        small_weights(),
        "--iters",
        ITERS,
        "-o",
        forward_file,
        "--backward",
        backward_file,
        "--consistency",
        mask_file,
        *thresholds,
    )
    assert run.returncode == 0, run.stderr

    forward, backward, consistent, timings = session.bidirectional(
        first, second, iters=ITERS, alpha=0.02, beta=1.0, timings=True
    )
    assert forward.shape == backward.shape == (130, 197, 2)
    assert consistent.shape == (130, 197) and consistent.dtype == np.bool_
    assert bitwise_equal(forward, flow_io.read_flo(str(forward_file)))
    assert bitwise_equal(backward, flow_io.read_flo(str(backward_file)))
    picture = vkflow.io.read_image(mask_file)  # white = consistent, black = not
    assert set(np.unique(picture)) <= {0, 255}
    assert np.array_equal(consistent, picture[:, :, 0] == 255)
    assert 0 < consistent.mean() < 1  # the fixture's random weights: a mixed mask
    assert "consistency" in timings and "backward iteration 2" in timings


def test_backward_is_the_swapped_forward_and_thresholds_matter(session):
    first, second = golden_images()
    forward, backward, consistent = session.bidirectional(first, second, iters=ITERS)
    assert bitwise_equal(forward, session.flow(first, second, iters=ITERS))
    assert bitwise_equal(backward, session.flow(second, first, iters=ITERS))
    # Looser thresholds can only mark more pixels consistent.
    _, _, loose = session.bidirectional(first, second, iters=ITERS, alpha=0.5, beta=50.0)
    assert np.all(loose[consistent]) and loose.sum() > consistent.sum()


def test_low_resolution_has_no_mask(session):
    first, second = golden_images()
    forward, backward, consistent = session.bidirectional(
        first, second, iters=ITERS, resolution="low"
    )
    assert forward.shape == backward.shape == (16, 20, 2)
    assert consistent is None
    assert bitwise_equal(forward, session.flow(first, second, iters=ITERS, resolution="low"))


def test_warm_start_carries_each_direction(vkflow):
    # Forward: as flow(warm_start=True) after the same previous frame; backward: from the
    # previous backward flow, so no longer the cold one.
    first, second = golden_images()
    engine = vkflow.Engine(small_weights())
    both, plain = engine.session(), engine.session()
    _, cold_backward, _ = both.bidirectional(first, second, iters=ITERS)
    forward, backward, _ = both.bidirectional(first, second, iters=ITERS, warm_start=True)
    plain.flow(first, second, iters=ITERS)
    assert bitwise_equal(forward, plain.flow(first, second, iters=ITERS, warm_start=True))
    assert not bitwise_equal(backward, cold_backward)
