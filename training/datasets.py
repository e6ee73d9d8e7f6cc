"""PyTorch datasets over the official layouts of the training sets, and a mixture sampler.

Every dataset yields dicts ``{"img1", "img2": float32 3×H×W in [0, 1], "flow": 2×H×W,
"valid": H×W float (1 = supervised)}`` after its transform. Readers take the dataset root
as distributed (one level above ``training/`` where the official archive has one) and
accept the root of the split itself as well, so small excerpts work unchanged.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from . import flow_io

# |flow| above this is excluded from supervision (docs/ARCHITECTURE.md §6).
MAX_FLOW = 400.0


class FlowSample(dict):
    """img1, img2: H×W×3 uint8; flow: H×W×2 float32; valid: H×W bool; sparse: bool."""


class FlowDataset(Dataset):
    """Base: a list of (img1, img2, flow, flow-reader) entries plus an optional transform.

    ``transform(sample, rng) -> sample`` receives numpy arrays and a numpy Generator;
    the result is converted to tensors.
    """

    sparse = False

    def __init__(self, transform: Callable | None = None, seed: int = 0):
        self.entries: list[tuple[Path, Path, Path | None]] = []
        self.transform = transform
        self.seed = seed
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.entries)

    def set_epoch(self, epoch: int) -> None:
        """Augmentation randomness depends on (seed, epoch, index) only, so resumed and
        distributed runs see the same draws as an uninterrupted one."""
        self.epoch = epoch

    def read_flow(self, path: Path | None, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def load(self, index: int) -> FlowSample:
        path1, path2, flow_path = self.entries[index]
        img1, img2 = flow_io.read_image(path1), flow_io.read_image(path2)
        flow, valid = self.read_flow(flow_path, img1.shape[:2])
        return FlowSample(img1=img1, img2=img2, flow=flow, valid=valid, sparse=self.sparse)

    def __getitem__(self, key) -> dict[str, torch.Tensor]:
        """key: an index, or (index, draw) where draw numbers the draw within a run, so the
        augmentation of a sample depends on (seed, draw) and not on process history."""
        index, draw = key if isinstance(key, tuple) else (key, None)
        sample = self.load(index)
        if self.transform is not None:
            rng = np.random.default_rng(
                [self.seed, self.epoch, index] if draw is None else [self.seed, draw, index]
            )
            sample = self.transform(sample, rng)
        return to_tensors(sample)


def to_tensors(sample: FlowSample) -> dict[str, torch.Tensor]:
    def image(img: np.ndarray) -> torch.Tensor:
        img = np.ascontiguousarray(img)
        scale = 255.0 if img.dtype == np.uint8 else 1.0
        return torch.from_numpy(img.astype(np.float32) / scale).permute(2, 0, 1).contiguous()

    flow = np.nan_to_num(
        np.ascontiguousarray(sample["flow"], np.float32), nan=0.0, posinf=0.0, neginf=0.0
    )
    valid = np.asarray(sample["valid"], bool) & (np.abs(flow) < MAX_FLOW).all(axis=2)
    flow[~valid] = 0.0
    return {
        "img1": image(sample["img1"]),
        "img2": image(sample["img2"]),
        "flow": torch.from_numpy(flow).permute(2, 0, 1).contiguous(),
        "valid": torch.from_numpy(valid.astype(np.float32)),
    }


class DenseFloDataset(FlowDataset):
    def read_flow(self, path, shape):
        flow = flow_io.read_flo(path)
        return flow, flow_io.flo_valid(flow)


def _split_root(root: Path, split_dir: str) -> Path:
    """Accept the dataset root or the split directory itself."""
    return root / split_dir if (root / split_dir).is_dir() else root


class FlyingChairs(DenseFloDataset):
    """FlyingChairs_release/data/NNNNN_img1.ppm, _img2.ppm, _flow.flo, with the official
    FlyingChairs_train_val.txt (1 = train, 2 = validation) beside ``data/`` or in the root.
    The ``NNNNNNN-img0.ppm / -img1.ppm / -gt.flo`` naming of some excerpts is read too."""

    def __init__(self, root, split: str = "training", transform=None, seed: int = 0):
        super().__init__(transform, seed)
        root = Path(root)
        data = _split_root(root, "data")
        pairs = []
        for flow_path in sorted(data.glob("*_flow.flo")):
            stem = flow_path.name[: -len("_flow.flo")]
            pairs.append((data / f"{stem}_img1.ppm", data / f"{stem}_img2.ppm", flow_path))
        for flow_path in sorted(data.glob("*-gt.flo")):
            stem = flow_path.name[: -len("-gt.flo")]
            pairs.append((data / f"{stem}-img0.ppm", data / f"{stem}-img1.ppm", flow_path))
        split_file = next(
            (
                p
                for p in (
                    root / "FlyingChairs_train_val.txt",
                    data.parent / "FlyingChairs_train_val.txt",
                )
                if p.exists()
            ),
            None,
        )
        if split_file is not None and split != "all":
            labels = np.loadtxt(split_file, dtype=np.int32).reshape(-1)
            if labels.size != len(pairs):
                raise ValueError(f"{split_file}: {labels.size} labels for {len(pairs)} samples")
            wanted = 1 if split == "training" else 2
            pairs = [p for p, label in zip(pairs, labels) if label == wanted]
        self.entries = pairs


class MpiSintel(DenseFloDataset):
    """MPI-Sintel: training/{clean,final}/<scene>/frame_NNNN.png, training/flow/<scene>/
    frame_NNNN.flo (flow from NNNN to NNNN+1). Pairs without a flow file are skipped."""

    def __init__(
        self,
        root,
        split: str = "training",
        passes: Sequence[str] = ("clean", "final"),
        transform=None,
        seed: int = 0,
    ):
        super().__init__(transform, seed)
        base = _split_root(Path(root), split)
        for pass_name in passes:
            for scene in sorted(p for p in (base / pass_name).iterdir() if p.is_dir()):
                for frame in sorted(scene.glob("frame_*.png")):
                    number = int(frame.stem.split("_")[1])
                    nxt = scene / f"frame_{number + 1:04d}.png"
                    flow = base / "flow" / scene.name / f"{frame.stem}.flo"
                    if nxt.exists() and flow.exists():
                        self.entries.append((frame, nxt, flow))


class FlyingThings3D(FlowDataset):
    """FlyingThings3D subset of the Scene Flow datasets: frames_{cleanpass,finalpass}/TRAIN/
    <A|B|C>/<seq>/<left|right>/NNNN.png and optical_flow/TRAIN/<A|B|C>/<seq>/into_future/
    <left|right>/OpticalFlowIntoFuture_NNNN_<L|R>.pfm (into_past likewise). Both directions
    are used, as in RAFT's training."""

    def __init__(
        self,
        root,
        split: str = "TRAIN",
        passes: Sequence[str] = ("frames_cleanpass", "frames_finalpass"),
        cameras: Sequence[str] = ("left",),
        directions: Sequence[str] = ("into_future", "into_past"),
        transform=None,
        seed: int = 0,
    ):
        super().__init__(transform, seed)
        root = Path(root)
        for pass_name in passes:
            for cam in cameras:
                letter = cam[0].upper()
                for seq in sorted((root / pass_name / split).glob(f"*/*/{cam}")):
                    rel = seq.relative_to(root / pass_name / split).parent
                    frames = sorted(seq.glob("*.png"))
                    numbers = {int(f.stem): f for f in frames}
                    for direction in directions:
                        step, tag = (
                            (1, "IntoFuture") if direction == "into_future" else (-1, "IntoPast")
                        )
                        flow_dir = root / "optical_flow" / split / rel / direction / cam
                        for n, frame in numbers.items():
                            other = numbers.get(n + step)
                            flow = flow_dir / f"OpticalFlow{tag}_{n:04d}_{letter}.pfm"
                            if other is not None and flow.exists():
                                self.entries.append((frame, other, flow))
        self.entries.sort()

    def read_flow(self, path, shape):
        flow = flow_io.read_pfm_flow(path)
        return flow, np.isfinite(flow).all(axis=2)


class SparsePngDataset(FlowDataset):
    sparse = True

    def read_flow(self, path, shape):
        return flow_io.read_kitti_png(path)


class Kitti2015(SparsePngDataset):
    """KITTI 2015: training/image_2/NNNNNN_10.png, _11.png, training/flow_occ/NNNNNN_10.png."""

    def __init__(
        self,
        root,
        split: str = "training",
        flow_dir: str = "flow_occ",
        transform=None,
        seed: int = 0,
    ):
        super().__init__(transform, seed)
        base = _split_root(Path(root), split)
        for img1 in sorted((base / "image_2").glob("*_10.png")):
            index = img1.name[: -len("_10.png")]
            flow = base / flow_dir / img1.name
            if flow.exists():
                self.entries.append((img1, base / "image_2" / f"{index}_11.png", flow))


class Hd1k(SparsePngDataset):
    """HD1K: hd1k_input/image_2/SSSSSS_FFFF.png and hd1k_flow_gt/flow_occ/SSSSSS_FFFF.png
    (flow from frame FFFF to FFFF+1 of sequence SSSSSS)."""

    def __init__(self, root, transform=None, seed: int = 0):
        super().__init__(transform, seed)
        root = Path(root)
        for flow in sorted((root / "hd1k_flow_gt" / "flow_occ").glob("*.png")):
            match = re.fullmatch(r"(\d+)_(\d+)", flow.stem)
            if match is None:
                continue
            seq, frame = match.group(1), int(match.group(2))
            width = len(match.group(2))
            img1 = root / "hd1k_input" / "image_2" / flow.name
            img2 = root / "hd1k_input" / "image_2" / f"{seq}_{frame + 1:0{width}d}.png"
            if img1.exists() and img2.exists():
                self.entries.append((img1, img2, flow))


class SynWoodScape(DenseFloDataset):
    """SynWoodScape fisheye: rgb_images/NNNNN_<CAM>.png, optical_flow/NNNNN_<CAM>.flo, with
    the flow from frame NNNNN to NNNNN+1 of the same camera (FV, MVL, MVR, RV) in Middlebury
    .flo. The GT direction is undocumented upstream (docs/ARCHITECTURE.md §7): ``backward=True``
    swaps the frames for flow that maps frame NNNNN+1 to NNNNN."""

    def __init__(
        self,
        root,
        cameras: Sequence[str] = ("FV", "MVL", "MVR", "RV"),
        backward: bool = False,
        transform=None,
        seed: int = 0,
    ):
        super().__init__(transform, seed)
        root = Path(root)
        for flow in sorted((root / "optical_flow").glob("*.flo")):
            match = re.fullmatch(r"(\d+)_([A-Z]+)", flow.stem)
            if match is None or match.group(2) not in cameras:
                continue
            number, cam = match.group(1), match.group(2)
            img1 = root / "rgb_images" / f"{number}_{cam}.png"
            img2 = root / "rgb_images" / f"{int(number) + 1:0{len(number)}d}_{cam}.png"
            if img1.exists() and img2.exists():
                self.entries.append((img2, img1, flow) if backward else (img1, img2, flow))


class Middlebury(DenseFloDataset):
    """Middlebury other-gt layout: <scene>/frame10.png, frame11.png, flow10.flo."""

    def __init__(self, root, transform=None, seed: int = 0):
        super().__init__(transform, seed)
        for scene in sorted(p for p in Path(root).iterdir() if p.is_dir()):
            if (scene / "flow10.flo").exists():
                self.entries.append(
                    (scene / "frame10.png", scene / "frame11.png", scene / "flow10.flo")
                )


DATASETS: dict[str, type[FlowDataset]] = {
    "chairs": FlyingChairs,
    "things": FlyingThings3D,
    "sintel": MpiSintel,
    "kitti": Kitti2015,
    "hd1k": Hd1k,
    "synwoodscape": SynWoodScape,
    "middlebury": Middlebury,
}


class Mixture(Dataset):
    """Concatenation of datasets; pair it with MixtureSampler to draw with given proportions."""

    def __init__(self, datasets: Sequence[FlowDataset], weights: Sequence[float]):
        if len(datasets) != len(weights) or not datasets:
            raise ValueError("one weight per dataset")
        for ds in datasets:
            if len(ds) == 0:
                raise ValueError(f"{type(ds).__name__} is empty")
        total = float(sum(weights))
        self.datasets = list(datasets)
        self.weights = [w / total for w in weights]
        self.offsets = np.cumsum([0] + [len(d) for d in datasets]).tolist()

    def __len__(self) -> int:
        return self.offsets[-1]

    def set_epoch(self, epoch: int) -> None:
        for ds in self.datasets:
            ds.set_epoch(epoch)

    def __getitem__(self, key):
        index, draw = key if isinstance(key, tuple) else (key, None)
        which = int(np.searchsorted(self.offsets, index, side="right") - 1)
        local = index - self.offsets[which]
        return self.datasets[which][local if draw is None else (local, draw)]

    def draw(self, rng: np.random.Generator, count: int) -> list[int]:
        """count global indices: dataset k with probability weights[k], then uniform in it."""
        which = rng.choice(len(self.datasets), size=count, p=self.weights)
        return [self.offsets[k] + int(rng.integers(len(self.datasets[k]))) for k in which]


class MixtureSampler(Sampler[int]):
    """Draws indices of a Mixture: each index picks dataset k with probability weights[k],
    then a uniform sample of it. Deterministic in (seed, epoch); in a distributed run every
    rank takes a disjoint stride of the same sequence."""

    def __init__(
        self,
        mixture: Mixture,
        samples_per_epoch: int,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ):
        self.mixture = mixture
        self.samples_per_epoch = samples_per_epoch
        self.seed, self.rank, self.world_size = seed, rank, world_size
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return math.ceil(self.samples_per_epoch / self.world_size)

    def __iter__(self) -> Iterator[int]:
        rng = np.random.default_rng([self.seed, self.epoch, 7])
        indices = self.mixture.draw(rng, len(self) * self.world_size)
        return iter(indices[self.rank :: self.world_size])


class StepBatchSampler(Sampler[list]):
    """The batches of training steps [start, stop): the batch of step s is drawn from
    (seed, s) alone, so a resumed run continues exactly where an uninterrupted one would be,
    and each of world_size ranks takes its own slice of one global batch."""

    def __init__(
        self,
        mixture: Mixture,
        batch_size: int,
        start: int,
        stop: int,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ):
        self.mixture, self.batch_size = mixture, batch_size
        self.start, self.stop = start, stop
        self.seed, self.rank, self.world_size = seed, rank, world_size

    def __len__(self) -> int:
        return max(0, self.stop - self.start)

    def __iter__(self):
        global_batch = self.batch_size * self.world_size
        for step in range(self.start, self.stop):
            indices = self.mixture.draw(np.random.default_rng([self.seed, step]), global_batch)
            first = self.rank * self.batch_size
            yield [
                (indices[j], step * global_batch + j) for j in range(first, first + self.batch_size)
            ]


class GeneratedShifts(FlowDataset):
    """A tiny generated set for tests and smoke runs: smooth random textures (periodic) and
    the same texture translated by an integer (u, v), so the GT flow is exact everywhere."""

    def __init__(
        self,
        root=None,
        count: int = 16,
        size: tuple[int, int] = (64, 64),
        max_shift: int = 3,
        blur_sigma: float = 2.0,
        content_seed: int | None = None,
        seed: int = 0,
        transform=None,
    ):
        super().__init__(transform, seed)
        self.count, self.size, self.max_shift, self.blur_sigma = (
            count,
            tuple(size),
            max_shift,
            blur_sigma,
        )
        self.content_seed = seed if content_seed is None else content_seed
        self.entries = [
            (Path(f"generated/{i}"), Path(f"generated/{i}"), None) for i in range(count)
        ]

    def load(self, index: int) -> FlowSample:
        rng = np.random.default_rng([self.content_seed, 99, index])
        height, width = self.size
        noise = rng.standard_normal((height, width, 3)).astype(np.float32)
        spectrum = np.fft.fft2(noise, axes=(0, 1))
        fy = np.fft.fftfreq(height)[:, None, None]
        fx = np.fft.fftfreq(width)[None, :, None]
        texture = np.real(
            np.fft.ifft2(
                spectrum * np.exp(-2 * np.pi**2 * self.blur_sigma**2 * (fx**2 + fy**2)),
                axes=(0, 1),
            )
        )
        texture = (texture - texture.min()) / (np.ptp(texture) + 1e-9)
        img1 = (texture * 255).astype(np.uint8)
        u, v = (int(s) for s in rng.integers(-self.max_shift, self.max_shift + 1, size=2))
        img2 = np.roll(img1, shift=(v, u), axis=(0, 1))  # img2(x + f) = img1(x)
        flow = np.broadcast_to(np.array([u, v], np.float32), (height, width, 2)).copy()
        return FlowSample(
            img1=img1, img2=img2, flow=flow, valid=np.ones((height, width), bool), sparse=False
        )


DATASETS["generated"] = GeneratedShifts
