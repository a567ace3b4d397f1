"""The map's geometry (issue 10): mapping the simulated ``tiny`` traverse with ground-truth depth and
labels and the mapper's defaults (those of ``warpsplat map``), the Gaussian means stay on the surface.

Before plane depth, flat seeding and the smaller means step, 53-57% of the means lay within 5 cm of
the ground-truth surface (the centre-depth renderer draws ground seen at a grazing angle too near, and
the depth loss pulled the means under the ground to compensate); the point cloud of the same frames
scores 99%.
"""

import pytest

from warpsplat.dataset import TraverseDataset
from warpsplat.eval.surface_metrics import surface_scores
from warpsplat.mapping.config import MapperConfig, for_depth_source
from warpsplat.mapping.mapper import Mapper


@pytest.fixture(scope="module")
def tiny(tiny_traverse):
    return TraverseDataset(tiny_traverse)


def test_gaussian_means_lie_on_the_surface(tiny):
    # what 'warpsplat map --depth gt' runs: ground-truth depth is fused as exact (issue 18)
    mapper = Mapper(for_depth_source(MapperConfig(), "gt"), prior_height=tiny.prior_dem().sample)
    for frame in tiny:
        mapper.add_frame(frame)
    mapper.finish()
    gt_xyz, gt_labels = tiny.gt_points()
    report = surface_scores(mapper.map.means.detach(), gt_xyz, gt_labels, tiny.gt_dem())
    assert len(mapper.map) > 1000
    assert report.overall.precision >= 0.95, report.overall
    assert report.overall.accuracy < 0.03, report.overall
