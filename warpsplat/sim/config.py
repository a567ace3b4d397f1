"""Configuration of the synthetic lunar world: plain dataclasses, validated on construction.

Lengths are metres, angles degrees. World frame: x east, y north, z up. ``SimConfig`` gathers
everything a traverse needs; ``SpiralsConfig`` everything the spirals data set needs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..constants import MAPPING_MAX_DEPTH


def _require(cfg, condition: bool, name: str, what: str) -> None:
    if not condition:
        raise ValueError(f"{type(cfg).__name__}.{name} {what}, got {getattr(cfg, name)!r}")


def _positive(cfg, *names: str) -> None:
    for name in names:
        _require(cfg, getattr(cfg, name) > 0, name, "must be > 0")


def _non_negative(cfg, *names: str) -> None:
    for name in names:
        _require(cfg, getattr(cfg, name) >= 0, name, "must be >= 0")


def _interval(cfg, name: str, low: float = float("-inf"), high: float = float("inf")) -> None:
    lo, hi = getattr(cfg, name)
    _require(cfg, low <= lo <= hi <= high, name, f"must be an interval (lo <= hi) within [{low}, {high}]")


@dataclass
class TerrainConfig:
    """Elevation model: fractal noise plus craters, meshed as tiles whose resolution falls with the
    distance from the cameras' path (level k has vertex spacing ``lod_spacings[k]`` out to
    ``lod_radii[k]`` metres from the path; tiles beyond the last radius use the coarsest spacing)."""

    noise_amplitude: float = 0.35  # m, amplitude of the longest noise octave
    noise_wavelength: float = 24.0  # m, longest octave
    noise_min_wavelength: float = 0.04  # m, shortest octave
    roughness: float = 0.9  # Hurst exponent: octave amplitude ~ wavelength ** roughness
    crater_density: float = 0.079  # N(>1 m) per m^2; N(>D) = density * D^-2 (Trask's equilibrium, 10^-1.1)
    crater_min_diameter: float = 0.25  # m
    crater_max_diameter: float = 16.0  # m
    crater_depth_ratio: float = 0.2  # depth / diameter of a fresh simple crater (rim crest to floor)
    crater_rim_ratio: float = 0.04  # rim height / diameter of a fresh crater
    crater_min_freshness: float = 0.2  # depth and rim scale by f = lo + (1 - lo) U^2, U ~ U(0, 1) (degradation)
    crater_resolve: float = 8.0  # a crater is made only where the mesh spacing is <= diameter / this
    crater_path_max_diameter: float = 2.0  # m; larger craters keep their rims clear of the path
    tile_size: float = 5.12  # m; a multiple of every LOD spacing
    lod_spacings: tuple = (0.02, 0.08, 0.32, 1.28)  # m, vertex spacing per level, fine to coarse
    lod_radii: tuple = (6.0, 16.0, 40.0)  # m from the path where each level ends (one fewer than spacings)
    margin: float = 60.0  # m the world extends beyond the path's and objects' bounding box
    albedo: tuple = (0.13, 0.12, 0.11)  # regolith normal albedo (RGB)
    albedo_variation: float = 0.25  # relative amplitude of the large-scale albedo noise
    speckle: float = 0.08  # relative per-triangle albedo jitter on the two finest levels (texture)

    def __post_init__(self):
        _positive(self, "noise_wavelength", "noise_min_wavelength", "crater_min_diameter", "crater_max_diameter",
                  "crater_depth_ratio", "crater_resolve", "tile_size")
        _non_negative(self, "noise_amplitude", "roughness", "crater_density", "crater_rim_ratio", "margin",
                      "crater_path_max_diameter",
                      "albedo_variation", "speckle")
        _require(self, self.noise_min_wavelength <= self.noise_wavelength, "noise_min_wavelength",
                 "must be <= noise_wavelength")
        _require(self, self.crater_min_diameter <= self.crater_max_diameter, "crater_min_diameter",
                 "must be <= crater_max_diameter")
        _require(self, 0 < self.crater_min_freshness <= 1, "crater_min_freshness", "must lie in (0, 1]")
        self.lod_spacings = tuple(float(s) for s in self.lod_spacings)
        self.lod_radii = tuple(float(r) for r in self.lod_radii)
        self.albedo = tuple(float(a) for a in self.albedo)
        _require(self, len(self.lod_spacings) >= 1 and all(s > 0 for s in self.lod_spacings), "lod_spacings",
                 "must be a non-empty tuple of positive spacings")
        _require(self, list(self.lod_spacings) == sorted(self.lod_spacings), "lod_spacings", "must increase")
        _require(self, len(self.lod_radii) == len(self.lod_spacings) - 1, "lod_radii",
                 "must have one entry fewer than lod_spacings")
        _require(self, list(self.lod_radii) == sorted(self.lod_radii) and all(r > 0 for r in self.lod_radii),
                 "lod_radii", "must be positive and increasing")
        for s in self.lod_spacings:
            n = self.tile_size / s
            _require(self, abs(n - round(n)) < 1e-6 and round(n) >= 1, "lod_spacings",
                     f"must divide tile_size={self.tile_size} (spacing {s})")
        counts = [round(self.tile_size / s) for s in self.lod_spacings]
        _require(self, all(a % b == 0 for a, b in zip(counts, counts[1:])), "lod_spacings",
                 "must each be an integer multiple of the previous one")
        _require(self, len(self.albedo) == 3 and all(0 <= a <= 1 for a in self.albedo), "albedo",
                 "must be three values in [0, 1]")


@dataclass
class RockConfig:
    """Rocks after Golombek & Rapp (1997): cumulative fractional area covered by rocks of diameter
    >= D is F(D) = k exp(-q D), q = 1.79 + 0.152 / k; irregular half-buried meshes."""

    k: float = 0.05  # total fractional area covered by rocks
    min_diameter: float = 0.04  # m
    max_diameter: float = 2.5  # m
    resolve: float = 2.0  # a rock is made only where the mesh spacing is <= diameter / this
    path_clearance: float = 1.2  # m; no rock larger than path_max_diameter this close to a camera position
    path_max_diameter: float = 0.15  # m; rocks up to this size may lie on the path (the rover straddles them)
    brightness: tuple = (1.0, 1.7)  # rock albedo = regolith albedo * U(lo, hi)
    burial: tuple = (0.2, 0.5)  # fraction of the rock's height below the ground, U(lo, hi)

    def __post_init__(self):
        _positive(self, "k", "min_diameter", "max_diameter", "resolve")
        _non_negative(self, "path_clearance", "path_max_diameter")
        _require(self, self.k < 1, "k", "must be < 1 (a fraction of the area)")
        _require(self, self.min_diameter <= self.max_diameter, "min_diameter", "must be <= max_diameter")
        _interval(self, "brightness", 0.0)
        _interval(self, "burial", 0.0, 0.95)

    @property
    def q(self) -> float:
        """Golombek's decay constant q = 1.79 + 0.152 / k (per metre)."""
        return 1.79 + 0.152 / self.k


@dataclass
class ObjectsConfig:
    """Which man-made objects stand in the world. The rover and the astronaut stand near the lander,
    at (towards the path's start, to the left seen from there) offsets in metres from its centre."""

    lander: bool = True
    rover: bool = True
    astronaut: bool = True
    rover_offset: tuple = (3.0, -2.5)
    astronaut_offset: tuple = (2.5, 1.5)
    clearance: float = 1.5  # m; objects closer than this to a camera position are refused

    def __post_init__(self):
        _non_negative(self, "clearance")
        for name in ("rover_offset", "astronaut_offset"):
            _require(self, len(getattr(self, name)) == 2, name, "must be two numbers (along, left)")


@dataclass
class WorldConfig:
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    rocks: RockConfig = field(default_factory=RockConfig)
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)


@dataclass
class CameraConfig:
    """The rover's stereo rig: the left camera sits baseline/2 left of the mast, the right one
    baseline/2 right, both with the same orientation (rectified)."""

    width: int = 1024
    height: int = 768
    hfov_deg: float = 70.0
    baseline: float = 0.3  # m
    mast_height: float = 1.5  # m above the ground, along the rover's up axis
    pitch_deg: float = 15.0  # downward tilt of the optical axis
    max_pan_deg: float = 30.0  # the mast turns towards the lander by at most this
    pan_range: tuple = (15.0, 25.0)  # m; full pan closer than lo to the lander, none beyond hi

    def __post_init__(self):
        _positive(self, "width", "height", "baseline", "mast_height")
        _require(self, 0 < self.hfov_deg < 170, "hfov_deg", "must lie in (0, 170)")
        _require(self, -89 < self.pitch_deg < 89, "pitch_deg", "must lie in (-89, 89)")
        _require(self, 0 <= self.max_pan_deg <= 180, "max_pan_deg", "must lie in [0, 180]")
        _interval(self, "pan_range", 0.0)
        self.width, self.height = int(self.width), int(self.height)


@dataclass
class RenderConfig:
    """Lighting, reflectance and camera effects. The sun's azimuth is measured from north towards east."""

    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 10.0  # low sun: long hard shadows
    sun_intensity: float = 1.0
    ambient: float = 0.02  # fill light (multiple scattering, earthshine), times albedo
    rover_light: float = 0.0  # lamp at each camera: adds albedo * rover_light * cos / r^2 (r in m)
    supersampling: int = 1  # s x s stratified rays per pixel for the colour (depth and labels: centre ray)
    exposure: float = 4.0  # linear radiance -> sensor value in [0, 1]
    gamma: float = 2.2
    read_noise: float = 0.004  # std of the additive sensor noise (in [0, 1] units, before gamma)
    shot_noise: float = 0.01  # signal-dependent noise: std = sqrt(read^2 + shot^2 * value)
    vignetting: float = 0.3  # 0: none, 1: full cos^4 falloff
    max_distance: float = 1.0e4  # m, ray length

    def __post_init__(self):
        _positive(self, "supersampling", "exposure", "gamma", "max_distance")
        _non_negative(self, "sun_intensity", "ambient", "rover_light", "read_noise", "shot_noise")
        _require(self, -90 <= self.sun_elevation_deg <= 90, "sun_elevation_deg", "must lie in [-90, 90]")
        _require(self, 0 <= self.vignetting <= 1, "vignetting", "must lie in [0, 1]")
        self.supersampling = int(self.supersampling)


@dataclass
class TraverseConfig:
    """A drive past and around the lander: a straight approach, an arc of ``orbit_radius`` around the
    lander's centre, then a straight departure, with the curvature smoothed over
    ``curvature_smoothing`` metres; cut at ``length``."""

    length: float = 120.0  # m
    speed: float = 0.5  # m/s
    frame_rate: float = 1.0  # Hz (1 as the paper maps; 10 also works)
    approach: float = 45.0  # m of straight drive before the arc
    orbit_radius: float = 10.0  # m, distance of the lander's centre from the arc
    orbit_angle_deg: float = 180.0  # turn of the arc (to the left)
    curvature_smoothing: float = 2.0  # m, std of the Gaussian that smooths the curvature profile
    wheelbase: float = 1.2  # m, for the rover's pitch on the terrain
    track: float = 1.0  # m, for its roll

    def __post_init__(self):
        _positive(self, "length", "speed", "frame_rate", "orbit_radius", "wheelbase", "track")
        _non_negative(self, "approach", "orbit_angle_deg", "curvature_smoothing")

    @property
    def num_frames(self) -> int:
        return int(self.length / (self.speed / self.frame_rate) + 1e-9) + 1


@dataclass
class GroundTruthConfig:
    """Scene-level ground truth of a traverse."""

    point_spacing: float = 0.01  # m, grid of the surface samples
    max_depth: float = MAPPING_MAX_DEPTH  # m, surface seen within this z-depth counts
    dem_spacing: float = 0.05  # m, ground-truth elevation model
    prior_spacing: float = 2.0  # m, the orbiter-like prior
    prior_noise: float = 0.1  # m, std of the prior's per-cell noise
    chunk_points: int = 4_000_000  # candidate surface samples tested per kernel launch

    def __post_init__(self):
        _positive(self, "point_spacing", "max_depth", "dem_spacing", "prior_spacing", "chunk_points")
        _non_negative(self, "prior_noise")


@dataclass
class SimConfig:
    """Everything a traverse data set needs."""

    world: WorldConfig = field(default_factory=WorldConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    traverse: TraverseConfig = field(default_factory=TraverseConfig)
    ground_truth: GroundTruthConfig = field(default_factory=GroundTruthConfig)
    # 0: the whole traverse; n > 0: its first n frames only, in the whole traverse's world, meshed in
    # full detail only where those cameras see (a slice of a long traverse; see build_traverse)
    slice_frames: int = 0
    name: str = "custom"

    def __post_init__(self):
        _non_negative(self, "slice_frames")
        _require(self, self.slice_frames <= self.traverse.num_frames, "slice_frames",
                 f"must be <= the traverse's {self.traverse.num_frames} frames")
        self.slice_frames = int(self.slice_frames)


@dataclass
class SpiralsConfig:
    """Camera paths spiralling in around one target object per scene (rover, lander or astronaut in
    turn; the other two stand nearby), each scene with its own sun and lights."""

    world: WorldConfig = field(default_factory=WorldConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    scenes: tuple = (12, 3, 3)  # scenes in train, val, test
    frames_per_scene: int = 24
    radius: tuple = (12.0, 3.5)  # m, start and end distance from the target
    other_distance: tuple = (4.0, 16.0)  # m from the target where the two other objects may stand
    camera_height: tuple = (0.6, 3.0)  # m above the ground, range the height oscillates in
    turns: float = 1.25  # revolutions around the target
    sun_elevation: tuple = (5.0, 40.0)  # degrees, U(lo, hi) per scene
    light_probability: float = 0.3  # chance that a scene's rover lights are on
    light_power: float = 1.5  # rover_light of a lit scene
    name: str = "custom"

    def __post_init__(self):
        _positive(self, "frames_per_scene", "turns")
        _require(self, len(self.scenes) == 3 and all(int(n) >= 0 for n in self.scenes) and sum(self.scenes) > 0,
                 "scenes", "must be three non-negative counts (train, val, test), not all zero")
        self.scenes = tuple(int(n) for n in self.scenes)
        _require(self, min(self.radius) > 0 and len(self.radius) == 2, "radius", "must be two positive distances")
        _require(self, len(self.other_distance) == 2, "other_distance", "must be two distances (lo, hi)")
        self.other_distance = tuple(float(v) for v in self.other_distance)
        _interval(self, "other_distance", 0.5)
        _interval(self, "camera_height", 0.05)
        _interval(self, "sun_elevation", 0.0, 90.0)
        _require(self, 0 <= self.light_probability <= 1, "light_probability", "must lie in [0, 1]")
        _non_negative(self, "light_power")


def to_dict(cfg) -> dict:
    """A JSON-ready dict of a config (for ``meta.json``)."""
    return dataclasses.asdict(cfg)
