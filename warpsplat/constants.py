"""Every constant of warpsplat, in one place.

Rasterization constants live in :mod:`warpsplat.kernels.constants` (the kernels need them without
importing the library) and are re-exported here.
"""

from warpsplat.kernels.constants import (  # noqa: F401  (re-exported)
    ALPHA_MAX,
    ALPHA_MIN,
    BLUR_2D,
    CPU_TILE_SIZE,
    FAR_PLANE,
    FOV_CLAMP,
    NEAR_PLANE,
    PLANE_DEPTH_EPS,
    PLANE_DEPTH_RATIO,
    TILE_SIZE,
    TRANSMITTANCE_MIN,
)

# Semantic classes of the lunar scenes, in this order (K = 6).
CLASS_NAMES = ("regolith", "rock", "sky", "rover", "human", "lander")
NUM_CLASSES = len(CLASS_NAMES)
REGOLITH, ROCK, SKY, ROVER, HUMAN, LANDER = range(NUM_CLASSES)
# One display colour per class (RGB uint8), for label images and plots.
CLASS_COLORS = (
    (150, 150, 150),  # regolith
    (200, 90, 40),  # rock
    (0, 0, 0),  # sky
    (40, 120, 220),  # rover
    (240, 220, 30),  # human
    (60, 200, 90),  # lander
)

# The rasterizer path a device takes unless told otherwise (warpsplat.ops.rasterize; WARPSPLAT_RASTERIZER
# overrides it). CUDA takes "warp" (a warp per 8x4 part of a tile): its CUDA test files pass on an H100
# (2026-12-22, every CUDA case of the rasterizer, render and mapper tests under WARPSPLAT_RASTERIZER=warp)
# and it is the fastest path there (forward+backward at 1e6 Gaussians 11.7 ms against 16.1 per-pixel and
# 19.7 "tile", benchmarks/RESULTS.md). The CPU keeps the per-pixel kernels, the reference.
DEFAULT_RASTERIZER_PATHS = {"cpu": "pixel", "cuda": "warp"}

# torch's intra-op threads on the CPU device (warpsplat._warp.limit_cpu_threads): Warp's CPU backend runs
# each kernel on one thread, and more torch threads spin against it instead of helping.
CPU_TORCH_THREADS = 1

# Display colour (RGB uint8) of pixels where a rendered map shows nothing ("no map here"): unlike
# every class colour, the depth colour map and black (sky in the ground truth).
NO_MAP_COLOR = (230, 0, 230)

# Tolerance of the rigid-transform check on poses (orthonormality and det = +1).
RIGID_TOLERANCE = 1.0e-4

# --- Evaluation (warpsplat.eval) -----------------------------------------------------------------
DEPTH_EVAL_MAX_RANGE = 20.0  # m; depth metrics score ground truth up to this range (the seed paper's)
DEPTH_DELTA_THRESHOLD = 1.25  # "delta < 1.25" accuracy: max(pred / gt, gt / pred) below this
SURFACE_DISTANCE_THRESHOLD = 0.05  # m; precision / recall / F-score threshold on NN distances
# The surface metrics read the ground truth in chunks of this many consecutive samples (48 MB of
# float32 x, y, z on disk, 96 MB as float64): a 120 m traverse's tens of millions never all in memory.
GT_CHUNK_POINTS = 4_000_000
# A reconstructed point is matched against a chunk when it lies within this margin of the chunk's box;
# the few whose nearest sample is farther are searched again over every chunk (exact either way).
GT_CHUNK_MARGIN = 0.5  # m
# warpsplat.eval.breakdown: the surface error binned by the range of a point's nearest view (m; the
# last bin runs to the mapping depth), by how many mapped views saw it, and by class. A view sees a
# point not behind its ground-truth surface by more than this fraction of the depth (a pixel of the
# 1024x768 paper camera spans ~1.6 % of the depth along the ray on ground 20 m away, 1.5 m below it).
BREAKDOWN_RANGE_EDGES = (0.0, 5.0, 10.0, 15.0)
BREAKDOWN_VIEW_EDGES = (1, 2, 4, 8)
VISIBILITY_TOLERANCE = 0.03
LAC_CELL_SIZE = 0.15  # m; side of a Lunar Autonomy Challenge map cell
LAC_HEIGHT_TOLERANCE = 0.05  # m; a LAC cell counts as correct when its height error is under this
DENSITY_SURFACE_STRIDE = 2  # px; the density surface back-projects every n-th rendered pixel in x and y
DENSITY_SURFACE_MIN_ALPHA = 0.5  # the density surface keeps rendered pixels more opaque than this

# --- Stereo depth (warpsplat.perception.depth) ---------------------------------------------------
SGBM_MIN_DEPTH = 0.5  # m; nearest depth the SGBM disparity search covers (sets numDisparities)
SGBM_BLOCK_SIZE = 5  # px; matching block side (odd)
SGBM_UNIQUENESS_RATIO = 10  # %; best cost must beat the second best by this margin
SGBM_SPECKLE_WINDOW = 100  # px; disparity blobs smaller than this are removed as speckles
SGBM_SPECKLE_RANGE = 2  # px; disparity variation allowed within one speckle blob
SGBM_LR_MAX_DIFF = 1.0  # px; left-right check: left and right disparities may differ by this
SGBM_MIN_TEXTURE = 2.0  # grey levels (0-255); std of the left block below this -> no value
RAFT_LR_MAX_DIFF = 1.0  # px; RAFT-Stereo left-right check: left and right disparities may differ by this
RAFT_MODEL = "raft-stereo"  # folder of the shipped RAFT-Stereo model (warpsplat/perception/models/)
SEG_MODEL = "manet"  # folder of the shipped segmentation model (the "manet" semantic source)
SEG_WEIGHTS_FILE = "model.safetensors"  # a segmentation model folder's weights, beside its card.json
SEG_ARCHITECTURES = {  # the segmentation zoo's architectures: name -> smp class name
    "unet": "Unet",
    "unetplusplus": "UnetPlusPlus",
    "manet": "MAnet",
    "linknet": "Linknet",
    "fpn": "FPN",
    "pspnet": "PSPNet",
    "pan": "PAN",
    "deeplabv3": "DeepLabV3",
    "deeplabv3plus": "DeepLabV3Plus",
    "upernet": "UPerNet",
    "segformer": "Segformer",
    "dpt": "DPT",
}
MONO_MODEL = "mono-small"  # folder of the shipped small monocular model ("mono:small")
MONO_SHIPPED = {"small": MONO_MODEL}  # "mono:<short name>" of the shipped monocular models -> folder
MONO_ORB_FEATURES = 2000  # ORB keypoints per frame for the monocular scale fit
MONO_MAX_REPROJECTION = 2.0  # px; a triangulated keypoint must reproject this close in both frames
MONO_RANSAC_ITERATIONS = 300  # two-point samples of the scale / offset RANSAC
MONO_RANSAC_THRESHOLD = 0.05  # inlier when |theta D + gamma - D_s| <= this * |D_s|
MONO_MIN_INLIERS = 12  # fewer inliers: the fit fails (NaN depth and a warning)
MONO_MIN_INLIER_FRACTION = 0.2  # ... or fewer than this fraction of the samples (random data reaches ~0.1)
MONO_MIN_DEPTH = 0.3  # m; triangulated keypoints nearer than this are left out of the fit
STEREO_LOSS_GAMMA = 0.9  # RAFT-Stereo sequence loss: iteration i of N weighs gamma^(N - 1 - i)
STEREO_MAX_DISPARITY = 512.0  # px; ground truth beyond this is left out of the stereo loss
DEPTH_DATA_BASELINE_RANGE = (0.15, 0.5)  # m; make-depth-data draws each set's stereo baseline from U(lo, hi)
DEPTH_DATA_SUN_ELEVATION = (5.0, 40.0)  # degrees; ... and its sun elevation (the spirals scenes' range)
STEREO_AUGMENTATIONS = ("camera", "photometric", "none")  # train-stereo --augment choices
# train-stereo's camera augmentations (warpsplat.perception.stereo_augment), drawn apart for left and right
STEREO_AUG_COLOUR = 0.2  # ColorJiggle brightness / contrast / saturation strength
STEREO_AUG_HUE = 0.05  # ColorJiggle hue shift, fraction of the colour wheel
STEREO_AUG_GAMMA = (0.8, 1.25)  # gamma U(lo, hi)
STEREO_AUG_EXPOSURE = (0.6, 1.6)  # exposure gain U(lo, hi) (log-uniform)
STEREO_AUG_VIGNETTE = 0.4  # brightness lost at the image corners: U(0, this)
STEREO_AUG_BLUR_SIGMA = (0.1, 1.5)  # px; Gaussian defocus blur sigma U(lo, hi) ...
STEREO_AUG_BLUR_PROB = 0.3  # ... applied with this probability
STEREO_AUG_NOISE = 0.02  # read-noise std U(0, this) and shot-noise scale U(0, this), in [0, 1] units
STEREO_AUG_SCALE = (1.0, 1.3)  # zoom of the whole pair U(lo, hi) (then cropped back): disparities scale alike
STEREO_AUG_RECTIFY_SHIFT = 1.0  # px; vertical offset of the right image U(-a, a) (rectification error)
STEREO_AUG_RECTIFY_ROTATION = 0.2  # degrees; in-plane rotation of the right image U(-a, a)
BM_BLOCK_SIZE = 9  # px; StereoBM block side (odd, >= 5): no smoothness term, so larger than SGBM's

# --- Mapping: Gaussian map, point-cloud baseline, losses, keyframes (warpsplat.mapping) ----------
SH_C0 = 0.28209479177387814  # degree-0 real SH basis; 3DGS PLYs store colour as f_dc = (rgb - 0.5) / SH_C0
MAP_MIN_CAPACITY = 1024  # rows a map or point cloud allocates before its first growth
MAP_GROWTH_FACTOR = 2.0  # capacity multiplies by this when full: appends cost amortised O(1) per row
INITIAL_OPACITY = 0.1  # opacity of a new Gaussian unless the caller gives one (3DGS's initial value)
MAPPING_MAX_DEPTH = 20.0  # m; mapping range: farther depths are "empty space" for the losses (= the eval range)
# px; the disparity noise of a stereo depth source's noise model (seed fusion), SGBM's on the demo
# traverse (median 0.17-0.37 px, 68th percentile 0.25-0.71 px); RAFT-Stereo and mono are not measured yet
STEREO_DISPARITY_SIGMA = 0.5
# m^2; the depth variance of a Gaussian nobody measured (added without a seed variance, or resumed from
# a checkpoint saved before seed fusion): the first measurement takes over and the optimiser moves it freely
UNKNOWN_DEPTH_VARIANCE = 1.0e4
SSIM_WINDOW = 11  # px, side of the Gaussian window of the D-SSIM term
SSIM_SIGMA = 1.5  # px, standard deviation of that window
SSIM_C1, SSIM_C2 = 0.01**2, 0.03**2  # SSIM's stabilising constants for data range 1 (Wang et al. 2004)
DSSIM_LAMBDA = 0.2  # reconstruction = (1 - lambda) L1 + lambda (1 - SSIM) / 2
SEMANTIC_PROB_EPS = 1.0e-6  # rendered class probabilities are clamped to [eps, 1] before the log
# bytes of prepared keyframes (targets, masks, camera) the mapper keeps on its device; the ones past it
# are prepared again (uploaded) whenever drawn. 1024x768 with 6-class probabilities: ~33 MB a keyframe
KEYFRAME_DEVICE_BYTES = 2 * 2**30

# The active region (issue 31, warpsplat.mapping.active_region): an optimiser iteration renders and steps
# only the Gaussians whose ground cell's box lies within ACTIVE_RANGE_FACTOR * max_depth of a drawn
# keyframe's camera (x, y). Cells are ACTIVE_CELL_SIZE m squares; a cell's box is refreshed at each prune,
# and widened by ACTIVE_BOX_PAD m for the means' drift in between (Adam moves a mean ~lr.means a step)
ACTIVE_CELL_SIZE = 4.0  # m
ACTIVE_RANGE_FACTOR = 2.0  # of max_depth: the losses see surfaces to max_depth, renders draw beyond it
ACTIVE_BOX_PAD = 0.5  # m
# a query tests the boxes of blocks of this many consecutive chunks (a few frames' cells) first, then the
# chunks of the blocks it meets: its cost grows with the chunks near the views, not with the map
ACTIVE_QUERY_BLOCK = 64
# a pose whose camera lies farther than this from the world origin on any axis is refused (frame named):
# inside the voxel hash's coordinate range (2^20 voxels = 52 km at 5 cm), beyond any traverse
WORLD_MAX_EXTENT = 20_000.0  # m

LONG_TRAVERSE_LENGTH = 1200.0  # m; the 'long' preset: ten times the paper's traverse (TraverseConfig.length)

# --- Mapping front-end: voxel hash set and neighbour scales (warpsplat.mapping) ---------------------
VOXEL_HASH_INITIAL_CAPACITY = 1 << 16  # slots a new VoxelHashSet starts with (a power of two)
VOXEL_HASH_MAX_LOAD_FACTOR = 0.5  # occupied fraction of the slots beyond which the table doubles
KNN_NEIGHBOURS = 3  # neighbours whose mean distance sizes a new Gaussian (the 3DGS convention)

# --- Synthetic lunar world (warpsplat.sim) -------------------------------------------------------
# McEwen's (1996) lunar limb-darkening polynomial of the Lunar-Lambert function:
# L(a) = 1 + c0 a + c1 a^2 + c2 a^3, a = phase angle in degrees, as (c0, c1, c2).
LUNAR_LAMBERT_LIMB = (-0.019, 2.42e-4, -1.46e-6)

# --- Experiments: run scoring, ablations, report and demo (warpsplat.eval, warpsplat.demo) -------
# The ground-truth DEM describes the natural surface only: height errors and the LAC score leave out
# the DEM nodes within DEM_MASK_RADIUS (x, y) of a ground-truth sample of another class (object
# footprints), and the LAC score also those farther than it from every sample (unseen ground).
NATURAL_CLASSES = (REGOLITH, ROCK)
DEM_MASK_RADIUS = 0.15  # m (one LAC cell)
FIGURE_TOP_DOWN_PIXELS = 700  # longest side (cells) of the top-down point-cloud pictures
FIGURE_DEPTH_ERROR_MAX = 1.0  # m; colour-scale top of the per-pixel depth-error maps
FIGURE_ERROR_FRAMES = 3  # frames shown in the depth-error figure
FIGURE_TOP_DOWN_MIN_POINT_PX = 3  # a map element is drawn at least this many cells wide from above
# The top-down figure reads the ground truth a chunk at a time (GT_CHUNK_POINTS); its height shading
# spans the 2nd..98th percentile of the samples' heights, found from a histogram of this many bins.
FIGURE_HEIGHT_BINS = 4096
# The novel views of a run (warpsplat.mapping.outputs.novel_cameras), around a camera pose on the path:
NOVEL_CHASE_BACK, NOVEL_CHASE_UP = 3.0, 2.0  # m; "chase": behind the camera and above it
NOVEL_SIDE_OFFSET = 1.5  # m; "side": to the camera's left
NOVEL_LOOK_AHEAD, NOVEL_LOOK_DOWN = 6.0, 1.5  # m; both look at this point ahead of and below the camera
# Settings of 'warpsplat demo' (a few minutes on a 2-core CPU for the demo preset: coarse voxels and
# every 2nd pixel keep the map near 30 k Gaussians; one optimiser step per frame refines it).
DEMO_VOXEL_SIZE = 0.1  # m
DEMO_PIXEL_STRIDE = 2  # back-project every 2nd pixel in x and y
DEMO_ITERATIONS_PER_FRAME = 1
DEMO_FINAL_ITERATIONS = 10
DEMO_HOLDOUT_EVERY = 5  # every 5th frame is held out (not mapped) and scored as a novel view
DEMO_DEPTH_SOURCES = ("gt", "sgbm")  # the demo's depth cells unless --depth names others (bm, raft, ...)
DEMO_SCORE_MAPPED_EVERY = 2  # the mapped frames' views are scored on every 2nd of them (held-out: all)
# worker processes of `demo` on the CPU: one per core, at most this many and as many as the free memory
# holds at DEMO_WORKER_GIB each (a demo cell's worker peaks at about 2.1 GiB)
DEMO_MAX_WORKERS = 4
DEMO_WORKER_GIB = 2.5
# 'warpsplat demo --preset paper' (the 120 m traverse on one GPU, in under 10 minutes): the mapper's own
# defaults (MapperConfig()), the learned stereo beside ground-truth depth, fewer mapped views scored.
PAPER_DEPTH_SOURCES = ("gt", "raft")
PAPER_SCORE_MAPPED_EVERY = 4
# The 'paper-slice' and 'tiny-slice' presets: the first frames of the paper (tiny) traverse, in its world
# cropped to what they see. 21 frames at 0.5 m a frame: the first 10 m of the paper's 120 m.
PAPER_SLICE_FRAMES = 21
TINY_SLICE_FRAMES = 3
# 'warpsplat demo --preset paper-slice': the mapper's own defaults (MapperConfig(): 5 cm voxels, every
# pixel) but the optimiser iterations a 2-core CPU affords in a 30-minute job at 1024x768 (measured:
# docs/paper_slice.md), ground truth and SGBM depth (what runs on a CPU), two cells at a time.
PAPER_SLICE_ITERATIONS_PER_FRAME = 1
PAPER_SLICE_FINAL_ITERATIONS = 10
PAPER_SLICE_DEPTH_SOURCES = ("gt", "sgbm")
PAPER_SLICE_SCORE_MAPPED_EVERY = 2
PAPER_SLICE_WORKERS = 2  # at most, one per core and PAPER_SLICE_WORKER_GIB of free memory each
PAPER_SLICE_WORKER_GIB = 4.5  # a slice cell's worker peaks at about 4.25 GiB

# --- Semantic segmentation: model zoo, training recipe, benchmark (warpsplat.perception.segmentation) ---
SEG_MEAN = (0.485, 0.456, 0.406)  # ImageNet RGB mean / std: every model normalises its [0, 1] input with them
SEG_STD = (0.229, 0.224, 0.225)
SEG_PAD_MULTIPLE = 32  # px; images are padded (reflect) to a multiple of this (the encoders' output stride)
# The seed paper's recipe: AdamW, batch 8 x 4 accumulation, 5 linear warm-up epochs then cosine to 1e-7,
# 0.2 cross-entropy + 0.4 Dice + 0.4 focal (gamma 3, alpha 0.25), 40 epochs.
SEG_LR = 3.0e-4
SEG_WEIGHT_DECAY = 5.0e-4
SEG_BATCH_SIZE = 8
SEG_ACCUMULATION = 4
SEG_EPOCHS = 40
SEG_WARMUP_EPOCHS = 5
SEG_MIN_LR = 1.0e-7
SEG_CE_WEIGHT = 0.2
SEG_DICE_WEIGHT = 0.4
SEG_FOCAL_WEIGHT = 0.4
SEG_FOCAL_GAMMA = 3.0
SEG_FOCAL_ALPHA = 0.25
SEG_DICE_EPS = 1.0e-7  # Dice denominators are clamped to at least this
# Augmentations that fit a rover camera (applied with these probabilities / ranges).
SEG_AUG_BRIGHTNESS = 0.25  # brightness shift U(-b, b) of [0, 1] images
SEG_AUG_GAMMA = (0.7, 1.5)  # exposure: gamma U(lo, hi)
SEG_AUG_CROP_SCALE = (0.5, 1.0)  # random resized crop: area fraction kept
SEG_AUG_FLIP_PROB = 0.5  # horizontal flip (no vertical flip: the sky stays up)
SEG_BENCH_SIZE = (1024, 768)  # (W, H) px; the seed paper's image size, where bench-seg times inference
SEG_CHECKPOINT_MINUTES = 2.0  # train-seg writes its state at least this often (a kill loses less)
# the training loop reads its step losses back from the device every this many steps (and at each epoch end
# and save): one host sync for them all, not one a step
LOSS_READ_STEPS = 20
SEG_FPS_WARMUP_RUNS = 5  # bench-seg: untimed runs before the timed ones
SEG_PROB_LEVELS = 255  # keyframes keep class probabilities quantised to uint8 q = round(p * 255)
# bench-seg's rock recall by size and range: a rock is an 8-connected component of a test frame's
# ground-truth rock mask (neighbours whose z-depths differ by more than SEG_ROCK_DEPTH_JUMP of the
# nearer one are not connected: one rock occluding another), its diameter that of the circle of its
# visible metric area, its range its median z-depth
SEG_ROCK_SIZE_EDGES = (0.10, 0.20)  # m; diameter bins < 10, 10-20, >= 20 cm
SEG_ROCK_RANGE_EDGES = (5.0, 10.0)  # m; range bins < 5, 5-10, >= 10 m
SEG_ROCK_DEPTH_JUMP = 0.15  # relative z-depth step that separates two touching rocks
SEG_HAZARD_ROCK_SIZE = 0.20  # m; issue 28's target: rock recall >= 95 % for rocks of this diameter or more
SEG_HAZARD_ROCK_RANGE = 10.0  # m; ... within this range

# --- Map products: elevation model, slope, roughness, hazards (warpsplat.products) ----------------
DEM_CELL_SIZE = 0.05  # m; default cell side of the exported elevation model
DEM_BLUR = 0.3  # cells^2 added to each Gaussian's footprint variance (3DGS's 0.3 px^2 anti-alias blur)
DEM_MIN_COVERAGE = 0.5  # a cell is known where the top-down composited opacity reaches this
# the surfaces a Gaussian map's elevation model can be read from (products.surface.rasterize_map):
# "means": the mean height of the Gaussians' means in each cell (the point cloud's DEM code, like with
# like; each mean weighted by its depth variance, DEM_VARIANCE_FLOOR); "density": the density seen from above (every Gaussian's footprint, floaters included);
# "means+density": the means where a cell holds one, the density elsewhere. Demo traverse, exact depth,
# 2.5 cm cells: LAC 48.0 / 63.4 / 65.5 %, height MAE 0.18 / 0.64 / 0.59 cm (the means are accurate but
# cover 7 % of the cells, the density 39 %); SGBM 29.2 / 23.2 / 38.1 %; paper slice, SGBM: 89.8 / 42.0 /
# 91.9 % (point cloud 88.1); whole paper traverse, exact depth: means 91.9, density 77.0 %
DEM_SURFACES = ("means+density", "means", "density")
DEM_SURFACE = "means+density"  # what an export and the evaluation read, unless told otherwise
# m^2; the means surface weighs each Gaussian's height by 1 / (its depth variance + this): fused, nearby
# seeds count more than far single-view ones, exact seeds alike (the optimiser's anchor, 1 cm squared).
# Paper slice, SGBM, after the unseen prune: LAC 92.4 -> 92.8 % (point cloud 88.1); demo 37.7 -> 38.2 %
DEM_VARIANCE_FLOOR = 1.0e-4
DEM_CHUNK_PAIRS = 4_000_000  # Gaussian-cell pairs per pass of the DEM rasteriser (bounds its memory)
DEM_PAD = 0.25  # m; the default DEM extent is the means' xy box grown by this
ROUGHNESS_WINDOW = 0.25  # m; side of the window of the local plane fit whose RMS residual is roughness
GROUND_WINDOW = 1.0  # m; diameter of the disk whose morphological opening is the local ground
ROCK_HAZARD_HEIGHT = 0.15  # m; a cell this far above the local ground is an obstacle (rover clearance)
SLOPE_HAZARD_DEG = 20.0  # degrees; steeper cells are hazards
KEEP_OUT_RADIUS = 1.0  # m; around cells of the lander, a rover or an astronaut
# an object (a connected patch of lander / rover / astronaut cells) makes a keep-out zone only with this
# much support: Gaussians of its classes centred in it, and area (a few stray labelled Gaussians make none)
KEEP_OUT_MIN_GAUSSIANS = 20
KEEP_OUT_MIN_AREA = 0.05  # m^2 (20 cells of 5 cm; an astronaut seen from above covers about 0.15)

# --- Importing recordings (warpsplat.importers, 'warpsplat import') -------------------------------
IMPORT_MAX_POSE_GAP = 0.2  # s; a pose is interpolated between samples at most this far apart (--max-pose-gap)
IMPORT_MAX_STEREO_GAP = 0.005  # s; left and right images whose stamps differ by more are not a pair
IMPORT_QUATERNION_TOLERANCE = 1.0e-2  # |norm - 1| a recorded quaternion may have before it is refused
TUM_MAX_TIME_DIFF = 0.02  # s; TUM associate.py's default: rgb, depth and ground truth matched within this
TUM_DEPTH_SCALE = 5000.0  # TUM depth PNGs: uint16 value / 5000 = metres (0: no value)
KITTI_FRAME_RATE = 10.0  # Hz; timestamps of a KITTI folder without times.txt
# The TUM RGB-D cameras (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats): fx, fy, cx, cy
# (pixel centres at integers, as TUM gives them) and OpenCV distortion k1, k2, p1, p2, k3.
TUM_CAMERAS = {
    "fr1": ((517.3, 516.5, 318.6, 255.3), (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    "fr2": ((520.9, 521.0, 325.1, 249.7), (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "fr3": ((535.4, 539.2, 320.1, 247.6), (0.0, 0.0, 0.0, 0.0, 0.0)),
    "ros-default": ((525.0, 525.0, 319.5, 239.5), (0.0, 0.0, 0.0, 0.0, 0.0)),
}

# --- Browser viewer (warpsplat.viewer) -------------------------------------------------------------
VIEWER_GT_POINTS = 2_000_000  # ground-truth samples sent to the browser at most (every k-th of the cloud)
VIEWER_POLL_SECONDS = 1.0  # s between checks of a live run's snapshot
# a job's worker processes (warpsplat.workers): how often each looks whether the job is still there, and how
# long a stopped one may take to keep what it was writing (stage times, checkpoints) before it is ended
WORKER_PARENT_POLL_SECONDS = 1.0
WORKER_STOP_GRACE_SECONDS = 30.0
# a mapping run's front-end (warpsplat.mapping.prefetch): frames read and perceived (depth, semantics) by a
# background thread ahead of the one being mapped (0: each when its turn comes), and how often that thread,
# waiting for room in its queue, looks whether the run has stopped. The default is on where a GPU maps
# (perception on the host overlaps the device's work); on the CPU both compete for the same cores (tiny
# traverse, SGBM, 2 loaded cores: prefetch 0.90x the sequential speed), so there it is off
PREFETCH_FRAMES = 1
# the evaluation's perception scores: the first frames perceived one at a time (their FPS is the source's),
# the rest side by side on at most this many threads (warpsplat.eval.evaluate.score_perception)
PERCEPTION_TIMED_FRAMES = 5
PERCEPTION_EVAL_THREADS = 4
PREFETCH_POLL_SECONDS = 0.1

# --- Several processes (warpsplat.distributed, torchrun) ---------------------------------------------
# How long a process waits in a collective (a barrier, the training loop's per-step stop decision) for
# the others: rank 0 alone scores the validation split at each epoch end, and a process done with its
# demo cells waits for the others' (paper cells take many minutes each). A process that fails ends the
# launch at once (torchrun stops the others); this bounds only a process that hangs.
DIST_TIMEOUT_MINUTES = 240

# the loss plot (RUN/losses.png): its log axis starts at half this percentile of the logged values
LOSS_AXIS_TAIL_PERCENT = 1.0
