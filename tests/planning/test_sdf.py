"""The temporary ``stages.planning.sdf`` re-export hands out the very objects of
:mod:`stages.geometry` (the geometry tests are in ``tests/geometry/test_sdf.py``); this file goes
with the re-export."""

from __future__ import annotations

import stages.geometry.rigid as rigid
import stages.geometry.sdf as geometry_sdf
import stages.planning.sdf as planning_sdf


def test_the_re_export_is_the_geometry_module():
    assert len(planning_sdf.__all__) == 8
    for name in planning_sdf.__all__:
        home = rigid if name == "as_rigid_transform" else geometry_sdf
        assert getattr(planning_sdf, name) is getattr(home, name), name
