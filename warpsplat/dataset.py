"""The on-disk layout of warpsplat data sets, and readers that validate every file they touch.

A *sequence* folder (a traverse, or one scene of the spirals set; see docs/dataset.md)::

    meta.json                 format, version, kind, image size, K, baseline, classes, sun, ground-truth grids
    poses.json                per frame: index, timestamp (s), c2w of the left camera (4x4, OpenCV axes)
    left/NNNNNN.png           RGB uint8
    right/NNNNNN.png          RGB uint8, the left camera moved +baseline along its x axis
    depth/NNNNNN.npy          float32 [H, W] metric z-depth of the left camera, inf where it sees sky
    labels/NNNNNN.png         uint8 [H, W] class ids (warpsplat.constants.CLASS_NAMES)
    gt_points.ply             traverse only: surface samples seen within the mapping range (x, y, z, label)
    gt_dem.npy, prior_dem.npy traverse only: float32 elevation grids, described in meta.json

A data set imported from a recording (``warpsplat import``) holds only what the recording had: meta.json's
``frame_folders`` lists the frame folders present (``left`` always; ``right``, ``depth``, ``labels`` when
recorded; a folder without the key holds all four), and there is no scene ground truth. Frames of a folder
that is absent read as None.

Errors are :class:`DatasetError` (a ``ValueError``) whose message starts with the offending file.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from .camera import check_rigid
from .constants import CLASS_NAMES, NUM_CLASSES
from .dem import Dem
from .frame import Frame
from .ply import read_ply

FORMAT = "warpsplat-sequence"
SPIRALS_FORMAT = "warpsplat-spirals"
VERSION = 1
META_FILE = "meta.json"
RUN_SETTINGS_FILE = "run.json"  # what 'warpsplat map' writes into a run folder (its data set and settings)
POSES_FILE = "poses.json"
FRAME_FOLDERS = {"left": ".png", "right": ".png", "depth": ".npy", "labels": ".png"}
FRAME_FOLDERS_KEY = "frame_folders"  # meta.json: the frame folders present (absent key: all of FRAME_FOLDERS)
GT_POINTS_FILE = "gt_points.ply"
GT_DEM_FILE = "gt_dem.npy"
PRIOR_DEM_FILE = "prior_dem.npy"
CONTACT_SHEET_FILE = "contact_sheet.png"
MAP_FILE = "map.png"
SPLITS = ("train", "val", "test")
# every entry a data set folder may hold: what replacing a data set (--overwrite) removes, and nothing else
DATASET_ENTRIES = tuple(FRAME_FOLDERS) + (META_FILE, POSES_FILE, GT_POINTS_FILE, GT_DEM_FILE, PRIOR_DEM_FILE,
                                          CONTACT_SHEET_FILE, MAP_FILE) + SPLITS
MAKE_ONE = "make one with 'warpsplat simulate --preset tiny --out FOLDER'"


class DatasetError(ValueError):
    """A data set file is missing or wrong; the message names the file and what is wrong (``path``)."""

    def __init__(self, message: str, path=None):
        super().__init__(message)
        self.path = None if path is None else Path(path)



def refuse_run_folder(root, name: str = "--out") -> None:
    """A data set is not written into a mapping run's folder (``--overwrite`` or not: its files would go in
    among the run's): ``ValueError`` naming ``name``, the option."""
    if (Path(root) / RUN_SETTINGS_FILE).is_file():
        raise ValueError(f"{name}: {root} is a mapping run folder ({RUN_SETTINGS_FILE}); a data set goes into a "
                         "folder of its own")


def frame_file(folder: str, index: int) -> str:
    """Relative path of one frame's file, e.g. ``left/000012.png``."""
    if folder not in FRAME_FOLDERS:
        raise ValueError(f"folder must be one of {sorted(FRAME_FOLDERS)}, got {folder!r}")
    return f"{folder}/{int(index):06d}{FRAME_FOLDERS[folder]}"


def _fail(path: Path, what: str):
    raise DatasetError(f"{path}: {what}", path)


def read_json(path: Path) -> dict:
    if not path.is_file():
        _fail(path, "missing file")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        _fail(path, f"not valid JSON ({exc})")
    if not isinstance(data, dict):
        _fail(path, "must hold a JSON object")
    return data


def write_png(path: Path, image: np.ndarray) -> None:
    """uint8 [H, W, 3] RGB or [H, W] grey."""
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    if not cv2.imwrite(str(path), bgr):
        raise OSError(f"{path}: could not write the image")


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=1) + "\n")


def read_image(path: Path, channels: int, size: tuple[int, int]) -> np.ndarray:
    """A PNG as uint8 ``[H, W, 3]`` RGB (channels 3) or ``[H, W]`` (channels 1); size is (W, H)."""
    if not path.is_file():
        _fail(path, "missing file")
    data = np.fromfile(path, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        _fail(path, "cannot be decoded as an image (corrupted or not a PNG)")
    if image.dtype != np.uint8:
        _fail(path, f"must be 8-bit, got {image.dtype}")
    expected = (size[1], size[0]) if channels == 1 else (size[1], size[0], 3)
    if image.shape != expected:
        _fail(path, f"has shape {image.shape}, expected {expected}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if channels == 3 else image


def read_array(path: Path, shape: tuple, what: str) -> np.ndarray:
    """A float32 .npy of the given shape."""
    if not path.is_file():
        _fail(path, "missing file")
    try:
        a = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        _fail(path, f"cannot be read as a .npy array ({exc})")
    if a.dtype != np.float32:
        _fail(path, f"{what} must be float32, got {a.dtype}")
    if a.shape != tuple(shape):
        _fail(path, f"{what} has shape {a.shape}, expected {tuple(shape)}")
    return a


def _require(path: Path, meta: dict, key: str, kind, what: str):
    if key not in meta:
        _fail(path, f"missing key {key!r} ({what})")
    if not isinstance(meta[key], kind):
        _fail(path, f"key {key!r} must be {what}, got {type(meta[key]).__name__}")
    return meta[key]


def _matrix(path: Path, value, shape: tuple, what: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        _fail(path, f"{what} is not a numeric matrix")
    if m.shape != shape or not np.isfinite(m).all():
        _fail(path, f"{what} must be a finite {shape} matrix, got shape {m.shape}")
    return m


class _Frames(Sequence):
    """A sequence of :class:`Frame`: integer indices (negative from the end) or slices (a list)."""

    def _index(self, index: int) -> int:
        """``index`` as a position in ``[0, len)``, raising TypeError / IndexError naming it."""
        if not isinstance(index, (int, np.integer)):
            raise TypeError(f"index must be an integer, got {type(index).__name__}")
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} frames")
        return int(index) % len(self)

    def _frame(self, i: int) -> Frame:
        raise NotImplementedError

    def __getitem__(self, index) -> Frame:
        if isinstance(index, slice):
            return [self._frame(i) for i in range(*index.indices(len(self)))]
        return self._frame(self._index(index))


class TraverseDataset(_Frames):
    """One sequence folder (a traverse or a spirals scene) as a sequence of :class:`Frame` with
    ground-truth depth and labels; scene-level ground truth through :meth:`gt_points`, :meth:`gt_dem`
    and :meth:`prior_dem`. Opening checks meta.json, poses.json and that every frame file exists;
    each file's content is checked when it is read (:meth:`validate` reads them all)."""

    def __init__(self, root, check_files: bool = True):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: not a data set folder (missing directory; {MAKE_ONE})", self.root)
        meta_path = self.root / META_FILE
        if not meta_path.is_file():
            run = self.root / RUN_SETTINGS_FILE
            if run.is_file():  # a mapping run given for its data set
                _fail(meta_path, f"missing file: {self.root} is a mapping run, not a data set (its data set: "
                                 f"{read_json(run).get('dataset')})")
            _fail(meta_path, f"missing file: {self.root} holds no data set ({MAKE_ONE})")
        self.meta = meta = read_json(meta_path)
        if meta.get("format") != FORMAT:
            _fail(meta_path, f"format must be {FORMAT!r}, got {meta.get('format')!r}")
        if meta.get("version") != VERSION:
            _fail(meta_path, f"version {meta.get('version')!r} is not supported (expected {VERSION})")
        image = _require(meta_path, meta, "image", dict, "an object with width and height")
        self.width, self.height = int(image.get("width", 0)), int(image.get("height", 0))
        if self.width <= 0 or self.height <= 0:
            _fail(meta_path, f"image size must be positive, got {self.width}x{self.height}")
        K = _matrix(meta_path, _require(meta_path, meta, "K", list, "a 3x3 matrix"), (3, 3), "K")
        self.K = torch.tensor(K, dtype=torch.float32)
        self.frame_folders = self._read_frame_folders(meta_path, meta)
        self.baseline = None
        if "right" in self.frame_folders:
            self.baseline = float(_require(meta_path, meta, "baseline", (int, float), "a number (m)"))
        n = _require(meta_path, meta, "num_frames", int, "an integer")
        if list(_require(meta_path, meta, "class_names", list, "a list")) != list(CLASS_NAMES):
            _fail(meta_path, f"class_names must be {list(CLASS_NAMES)}, got {meta['class_names']}")
        self.kind = str(meta.get("kind", "traverse"))
        self._read_poses(n)
        if check_files:
            for i in range(n):
                for folder in self.frame_folders:
                    path = self.root / frame_file(folder, i)
                    if not path.is_file():
                        _fail(path, "missing file")

    @staticmethod
    def _read_frame_folders(meta_path: Path, meta: dict) -> tuple:
        folders = meta.get(FRAME_FOLDERS_KEY, list(FRAME_FOLDERS))
        if not isinstance(folders, list) or "left" not in folders or not set(folders) <= set(FRAME_FOLDERS):
            _fail(meta_path, f"{FRAME_FOLDERS_KEY!r} must list 'left' and any of {list(FRAME_FOLDERS)[1:]}, "
                             f"got {folders!r}")
        return tuple(f for f in FRAME_FOLDERS if f in folders)

    def has(self, folder: str) -> bool:
        """Whether the data set holds the frame folder ``folder`` (right, depth, labels; left always)."""
        return folder in self.frame_folders

    def _path(self, folder: str, index: int) -> Path:
        """The file of frame ``index`` in ``folder``; DatasetError naming meta.json when the folder is absent."""
        if not self.has(folder):
            _fail(self.root / META_FILE, f"this data set has no {folder!r} frames "
                                         f"({FRAME_FOLDERS_KEY}: {', '.join(self.frame_folders)})")
        return self.root / frame_file(folder, self._index(index))

    def _read_poses(self, n: int) -> None:
        path = self.root / POSES_FILE
        frames = _require(path, read_json(path), "frames", list, "a list of frames")
        if len(frames) != n:
            _fail(path, f"has {len(frames)} frames, meta.json says {n}")
        c2w, stamps = [], []
        for i, f in enumerate(frames):
            if not isinstance(f, dict) or f.get("index") != i:
                _fail(path, f"frame {i}: must be an object with index {i}")
            T = torch.tensor(_matrix(path, f.get("c2w"), (4, 4), f"frame {i}: c2w"), dtype=torch.float64)
            try:
                check_rigid(T, f"frame {i}: c2w")
            except ValueError as exc:
                _fail(path, str(exc))
            c2w.append(T)
            stamps.append(float(f.get("timestamp", 0.0)))
        if not np.all(np.isfinite(stamps)) or np.any(np.diff(stamps) < 0):
            _fail(path, "timestamps must be finite and non-decreasing")
        self.c2w = torch.stack(c2w).to(torch.float32) if c2w else torch.zeros(0, 4, 4)  # [N, 4, 4]
        self.timestamps = torch.tensor(stamps, dtype=torch.float64)  # [N]

    def __len__(self) -> int:
        return int(self.c2w.shape[0])

    def rgb(self, index: int, side: str = "left") -> torch.Tensor:
        """Left or right image.  # [H, W, 3] uint8"""
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        path = self._path(side, index)
        return torch.from_numpy(read_image(path, 3, (self.width, self.height)))

    def depth(self, index: int) -> torch.Tensor:
        """Ground-truth z-depth of the left camera (inf: sky).  # [H, W] float32"""
        path = self._path("depth", index)
        d = read_array(path, (self.height, self.width), "depth")
        if np.isnan(d).any() or (d < 0).any():
            _fail(path, "depth must be >= 0 (inf for sky), found NaN or negative values")
        return torch.from_numpy(d)

    def labels(self, index: int) -> torch.Tensor:
        """Ground-truth class ids of the left camera.  # [H, W] uint8"""
        path = self._path("labels", index)
        lab = read_image(path, 1, (self.width, self.height))
        if lab.size and lab.max() >= NUM_CLASSES:
            _fail(path, f"labels must be class ids < {NUM_CLASSES}, found {int(lab.max())}")
        return torch.from_numpy(lab)

    def _frame(self, i: int) -> Frame:
        right = self.rgb(i, "right") if self.has("right") else None
        depth = self.depth(i) if self.has("depth") else None
        labels = self.labels(i) if self.has("labels") else None
        return Frame(index=i, rgb=self.rgb(i), c2w=self.c2w[i].clone(), K=self.K.clone(),
                     timestamp=float(self.timestamps[i]), right=right, baseline=self.baseline,
                     depth=depth, labels=labels).validate()

    def validate(self) -> "TraverseDataset":
        """Read every file of the folder (frames and scene ground truth), raising on the first bad one."""
        for i in range(len(self)):
            self[i]
        if self.has_ground_truth:
            self.gt_points()
            self.gt_dem()
            self.prior_dem()
        return self

    @property
    def has_ground_truth(self) -> bool:
        return "gt_points" in self.meta

    def _gt_entry(self, key: str) -> dict:
        if key not in self.meta:
            raise DatasetError(f"{self.root / META_FILE}: this {self.kind} data set has no {key!r} ground truth")
        entry = self.meta[key]
        if not isinstance(entry, dict) or "file" not in entry:
            _fail(self.root / META_FILE, f"{key!r} must be an object naming its file")
        return entry

    def gt_points(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Surface samples the cameras saw within the mapping range, and their classes.  # [P, 3] f32, [P] u8"""
        path = self.root / self._gt_entry("gt_points")["file"]
        if not path.is_file():
            _fail(path, "missing file")
        try:
            cols = read_ply(path)
        except (ValueError, OSError) as exc:
            _fail(path, f"cannot be read as PLY ({exc})")
        for name, dtype in (("x", np.float32), ("y", np.float32), ("z", np.float32), ("label", np.uint8)):
            if name not in cols or cols[name].dtype != dtype:
                _fail(path, f"needs a {np.dtype(dtype).name} column {name!r}, has {sorted(cols)}")
        xyz = np.stack([cols["x"], cols["y"], cols["z"]], -1)
        if not np.isfinite(xyz).all():
            _fail(path, "points must be finite")
        if cols["label"].size and cols["label"].max() >= NUM_CLASSES:
            _fail(path, f"labels must be class ids < {NUM_CLASSES}")
        return torch.from_numpy(xyz), torch.from_numpy(cols["label"].copy())

    def gt_point_columns(self) -> dict:
        """The ground-truth samples as memory-mapped columns ``x, y, z`` (float32) and ``label`` (uint8),
        read from disk as used (a long traverse's samples need not fit in memory).  # {name: [P]}"""
        path = self.root / self._gt_entry("gt_points")["file"]
        if not path.is_file():
            _fail(path, "missing file")
        try:
            cols = read_ply(path, mmap=True)
        except (ValueError, OSError) as exc:
            _fail(path, f"cannot be read as PLY ({exc})")
        for name, dtype in (("x", np.float32), ("y", np.float32), ("z", np.float32), ("label", np.uint8)):
            if name not in cols or cols[name].dtype != dtype:
                _fail(path, f"needs a {np.dtype(dtype).name} column {name!r}, has {sorted(cols)}")
        return cols

    def _dem(self, key: str) -> Dem:
        entry = self._gt_entry(key)
        meta_path = self.root / META_FILE
        try:
            shape = tuple(int(v) for v in entry["shape"])
            x0, y0, spacing = float(entry["x0"]), float(entry["y0"]), float(entry["spacing"])
        except (KeyError, TypeError, ValueError):
            _fail(meta_path, f"{key!r} needs shape, x0, y0 and spacing")
        if len(shape) != 2:
            _fail(meta_path, f"{key!r} needs a 2-D shape, got {list(shape)}")
        heights = read_array(self.root / entry["file"], shape, key)
        try:
            return Dem(torch.from_numpy(heights), x0, y0, spacing)
        except ValueError as exc:  # fewer than 2x2 nodes, non-finite origin, spacing not positive
            _fail(meta_path, f"{key!r}: {exc}")

    def gt_dem(self) -> Dem:
        """Ground-truth elevation of the natural surface (terrain and rocks) over the traversed area."""
        return self._dem("gt_dem")

    def prior_dem(self) -> Dem:
        """Coarse noisy elevation model, as an orbiter would provide."""
        return self._dem("prior_dem")


class SpiralsDataset(_Frames):
    """One split (train / val / test) of a spirals data set: the frames of all its scenes in turn."""

    def __init__(self, root, split: str, check_files: bool = True):
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        self.root = Path(root)
        meta_path = self.root / META_FILE
        self.meta = read_json(meta_path)
        if self.meta.get("format") != SPIRALS_FORMAT:
            _fail(meta_path, f"format must be {SPIRALS_FORMAT!r}, got {self.meta.get('format')!r}")
        splits = _require(meta_path, self.meta, "splits", dict, "an object of split -> scene folders")
        scenes = splits.get(split)
        if not isinstance(scenes, list):
            _fail(meta_path, f"splits[{split!r}] must be a list of scene folders")
        self.sequences = [TraverseDataset(self.root / s, check_files) for s in scenes]
        self._starts = np.cumsum([0] + [len(s) for s in self.sequences])

    def __len__(self) -> int:
        return int(self._starts[-1])

    def locate(self, index: int) -> tuple[int, int]:
        """(scene, frame) of a flat frame index."""
        index = self._index(index)
        scene = int(np.searchsorted(self._starts, index, side="right") - 1)
        return scene, index - int(self._starts[scene])

    def _frame(self, i: int) -> Frame:
        scene, j = self.locate(i)
        return self.sequences[scene][j]
