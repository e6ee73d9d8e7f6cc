"""Writes small valid seed files for the flow-reader fuzzers (one folder per format)."""
import struct
import sys
from pathlib import Path

import cv2
import numpy as np


def main(out: Path) -> None:
    rng = np.random.default_rng(0)
    for name in ("flo", "pfm", "kitti"):
        (out / name).mkdir(parents=True, exist_ok=True)
    for w, h in ((1, 1), (3, 2), (8, 5)):
        uv = rng.uniform(-20, 20, (h, w, 2)).astype("<f4")
        uv[0, 0, 0] = 1e10  # an unknown value
        flo = struct.pack("<fii", 202021.25, w, h) + uv.tobytes()
        (out / "flo" / f"seed_{w}x{h}.flo").write_bytes(flo)
        rgb = np.concatenate([uv, np.zeros((h, w, 1), "<f4")], axis=2)[::-1]
        (out / "pfm" / f"seed_{w}x{h}_le.pfm").write_bytes(
            f"PF\n{w} {h}\n-1.0\n".encode() + rgb.astype("<f4").tobytes()
        )
        (out / "pfm" / f"seed_{w}x{h}_be.pfm").write_bytes(
            f"PF {w} {h} 1\n".encode() + rgb.astype(">f4").tobytes()
        )
        (out / "pfm" / f"seed_{w}x{h}_2ch.pfm").write_bytes(
            f"PF\n{w} {h}\n-1\n".encode() + uv[::-1].astype("<f4").tobytes()
        )
        bgr = (
            np.stack(
                [np.ones((h, w)), uv[..., 1] * 64 + 2**15, uv[..., 0] * 64 + 2**15], axis=2
            )
            .clip(0, 65535)
            .astype(np.uint16)
        )
        ok, png = cv2.imencode(".png", bgr)
        assert ok
        (out / "kitti" / f"seed_{w}x{h}.png").write_bytes(png.tobytes())


if __name__ == "__main__":
    main(Path(sys.argv[1]))
