"""Object sets from folders of real meshes (scans), read in place, never copied.

Two layouts are recognised, one object per subfolder (or the folder itself is one object):

- PyBullet ``model.urdf`` folders (e.g. ``shared/ycb``, from eleramp/pybullet-object-models):
  ``<name>/model.urdf`` naming a visual mesh (``textured_simple_reoriented.obj``) and a collision
  mesh (``collision_vhacd.obj``, a V-HACD convex decomposition);
- the YCB ``google_16k`` layout: ``<name>/google_16k/textured.obj`` or ``nontextured.ply``.

For each object: the surface (for perception and SDFs) is the visual scan, which may be open;
collision is the V-HACD file when the URDF names one (PyBullet makes one hull per OBJ object),
else the convex hull of the scan; the inertia is that of the collision hulls at uniform density.
Mass: the URDF's ``<mass>`` when given, else the YCB list mass when the folder is a known YCB
object (by id or alias in ``data/objects/ycb_like.yaml``), else ``DEFAULT_DENSITY`` x hull volume.
The URDF's ``<contact>`` friction and ``<inertia>`` are ignored: friction comes from the physics
config (``SimConfig.object_contact``) like every other object, and those inertias are not
physical.

URDF mesh scales: YCB scans are metric, and the eleramp pack shrinks 002_master_chef_can by 0.7
(reference ``biotac_ycb_contact_facts.md`` §2, "Scaled meshes"), so by default a scale is applied
only when it converts units (the unscaled mesh is over ``UNIT_SCALE_EXTENT`` across); a resize is
ignored with a warning. ``apply_urdf_scale=True`` / ``False`` forces either way.

Every file is checked as it is read (``stages.objects.checks``), each failure one
:class:`InputError` naming the file: vertices finite as stored, a scan that spans a volume, URDF
scales, origins, masses and inertias finite (scales and masses positive; a ``<mass>`` of 0,
PyBullet's static body, counts as none given), collision hulls with volume, and a size that fits
the table and camera (``checks.fit_limits``; a too-large mesh that fits at 1/1000 is said to look
like millimetres).
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.geometry.rigid import to_matrix
from stages.objects import checks
from stages.objects.cache import write_cached
from stages.objects.model import ObjectModel, RigidObject
from stages.objects.parts import Part
from stages.objects.ycb_like import normalise_name, ycb_like_specs

log = logging.getLogger(__name__)

DEFAULT_DENSITY = 500.0
"""kg/m³ for a scan with no mass anywhere: about the median YCB envelope density (reference §2,
83-930 kg/m³). An ESTIMATE."""
UNIT_SCALE_EXTENT = 1.0
"""m; an unscaled mesh larger than this is taken to be in other units, so its URDF scale applies."""
_WARNED: set[Path] = set()  # mesh files whose ignored scale was already reported
GOOGLE_16K = ("google_16k/textured.obj", "google_16k/nontextured.ply", "google_16k/nontextured.obj")


@dataclass(frozen=True)
class _MeshRef:
    """A mesh named in a URDF: file, per-axis scale, pose in the link frame."""

    file: Path
    scale: tuple[float, float, float]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


@dataclass(frozen=True)
class _Entry:
    """One object found in the folder."""

    name: str
    layout: str  # "urdf" | "google_16k"
    path: Path  # model.urdf, or the google_16k mesh


class MeshFolderSet:
    """The objects of one folder of real meshes (see the module docstring)."""

    def __init__(self, root: str | Path, apply_urdf_scale: bool | None = None) -> None:
        self.root = Path(root).expanduser().resolve()
        if not self.root.is_dir():
            raise InputError(f"object folder not found: {self.root}")
        self.apply_urdf_scale = apply_urdf_scale
        self.set_name = str(self.root)
        self._entries = {entry.name: entry for entry in self._scan()}
        if not self._entries:
            raise InputError(
                f"no usable meshes in {self.root}: expected subfolders holding model.urdf or "
                "google_16k/textured.obj (or nontextured.ply)"
            )

    def _scan(self) -> list[_Entry]:
        folders = [self.root] + sorted(d for d in self.root.iterdir() if d.is_dir())
        entries = []
        for folder in folders:
            entry = _entry_of(folder)
            if entry is not None:
                entries.append(entry)
                if folder == self.root:
                    return entries  # the folder is itself one object
        return entries

    def names(self) -> list[str]:
        """Object names (subfolder names), sorted."""
        return sorted(self._entries)

    def get(self, name: str) -> ObjectModel:
        """The object ``name`` (a subfolder name, case-insensitive)."""
        entry = self._entries.get(name)
        if entry is None:
            matches = [n for n in self._entries if n.lower() == name.lower()]
            if not matches:
                raise InputError(
                    f"unknown object {name!r} in {self.root}; expected one of: "
                    + ", ".join(self.names())
                )
            entry = self._entries[matches[0]]
        if entry.layout == "urdf":
            return self._from_urdf(entry)
        return self._from_scan(entry, visual=None, collision=None, urdf_mass=None)

    # -------------------------------------------------------------------------- URDF layout

    def _from_urdf(self, entry: _Entry) -> ObjectModel:
        visual, collision, mass = _parse_urdf(entry.path)
        if visual is None and not collision:
            raise InputError(f"{entry.path}: the URDF names no mesh")
        return self._from_scan(entry, visual, collision, mass)

    def _scale(self, ref: _MeshRef, mesh_extent: float) -> tuple[float, float, float]:
        """The scale to use for ``ref`` (see the module docstring)."""
        if np.allclose(ref.scale, 1.0):
            return ref.scale
        if self.apply_urdf_scale is True:
            return ref.scale
        if self.apply_urdf_scale is None and mesh_extent > UNIT_SCALE_EXTENT:
            return ref.scale
        if self.apply_urdf_scale is None and ref.file not in _WARNED:
            _WARNED.add(ref.file)
            log.warning(
                "%s: ignoring URDF mesh scale %s (the mesh is %.3f m across unscaled, i.e. "
                "already metric); pass apply_urdf_scale=True to keep it",
                ref.file,
                ref.scale,
                mesh_extent,
            )
        return (1.0, 1.0, 1.0)

    # -------------------------------------------------------------------------- both layouts

    def _from_scan(
        self,
        entry: _Entry,
        visual: _MeshRef | None,
        collision: list[_MeshRef] | None,
        urdf_mass: float | None,
    ) -> ObjectModel:
        if visual is None:  # google_16k layout, or a URDF with collision only
            source = entry.path if entry.layout == "google_16k" else collision[0].file
            visual = _MeshRef(source, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        checks.check_mesh_vertices(visual.file)  # as stored: trimesh drops a NaN vertex
        raw = _load_mesh(visual.file)
        scale = self._scale(visual, float(max(raw.extents)))
        scan = raw.copy()
        scan.apply_scale(scale)
        scan.apply_transform(to_matrix(visual.position, visual.orientation))
        _check_size(entry, visual, scan)

        if collision:
            parts = []
            for ref in collision:
                checks.check_mesh_vertices(ref.file)
                ref_raw = _load_mesh(ref.file, process=False)
                parts.append(
                    Part(
                        "mesh",
                        file=ref.file,
                        scale=self._scale(ref, float(max(ref_raw.extents))),
                        position=ref.position,
                        orientation=ref.orientation,
                    )
                )
        else:
            hull = scan.convex_hull
            obj = write_cached(trimesh.exchange.obj.export_obj(hull), f"hull-{entry.name}", ".obj")
            parts = [Part("mesh", file=obj)]

        hulls = _collision_hulls(parts)
        checks.check_hull_volume(hulls, str(entry.path))
        info = _ycb_info(entry.name)
        if urdf_mass is not None:
            mass, mass_source = urdf_mass, "URDF <mass>"
        elif info is not None:
            mass, mass_source = info.mass, f"YCB list ({info.ycb_id})"
        else:
            mass = DEFAULT_DENSITY * float(hulls.volume)
            mass_source = f"default density {DEFAULT_DENSITY:g} kg/m^3 x hull volume"

        visual_parts = [_visual_part(visual, scale, entry.name)]
        return RigidObject(
            entry.name,
            self.set_name,
            mass=mass,
            collision=parts,
            visual=visual_parts,
            surface=lambda: scan,
            mass_mesh=lambda: hulls,
            display_name=entry.name,  # the user's name (the matched YCB entry is in meta)
            category=info.category if info else None,
            rgba=(0.85, 0.85, 0.85, 1.0),
            meta={
                "source": str(entry.path),
                "layout": entry.layout,
                "mass_source": mass_source,
                "ycb_id": info.ycb_id if info else "",
                "ycb_like_name": info.name if info else "",
                "watertight": bool(scan.is_watertight),
            },
        )


def provenance(model) -> str | None:
    """One line saying where a mesh-folder object's mass and category came from, and how to
    set them (None for an object of a built-in set, whose values are listed). ``model``: an
    :class:`~stages.objects.model.ObjectModel`."""
    source = getattr(model, "meta", {}).get("mass_source")
    if source is None:
        return None
    mass = f"mass {model.mass:.3f} kg from {source}"
    if source.startswith("default density"):
        mass += " (set <mass> in the folder's model.urdf to give the true one)"
    if model.category is not None:
        category = f"category {model.category} from the YCB list"
    else:
        from stages.evaluation.experiments import LOW_PROFILE_HEIGHT

        kind = "low_profile" if float(model.height) < LOW_PROFILE_HEIGHT else "tall"
        category = (
            f"category {kind} from its height {model.height * 100:.1f} cm (not a YCB object: "
            f"under {LOW_PROFILE_HEIGHT * 100:g} cm is low profile)"
        )
    return f"{model.name}: {mass}; {category}"


# ------------------------------------------------------------------------------ helpers


def _entry_of(folder: Path) -> _Entry | None:
    urdf = folder / "model.urdf"
    if urdf.is_file():
        return _Entry(folder.name, "urdf", urdf)
    for rel in GOOGLE_16K:
        mesh = folder / rel
        if mesh.is_file():
            return _Entry(folder.name, "google_16k", mesh)
    return None


def _load_mesh(path: Path, process: bool = True) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=process)
    except Exception as err:  # trimesh raises many types for unreadable files
        raise InputError(f"cannot read mesh {path}: {err}") from err
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"mesh {path} holds no triangles")
    return mesh


def _check_size(entry: _Entry, visual: _MeshRef, scan: trimesh.Trimesh) -> None:
    """The scan (object frame, scaled) spans a volume and fits the table and camera
    (``stages.objects.checks``); InputError naming the file otherwise."""
    if entry.layout == "urdf":
        source = f"{entry.path} (mesh {visual.file.name})"
        unit_fix = 'give the mesh scale="{scale} {scale} {scale}" in the URDF'
    else:
        source, unit_fix = str(entry.path), "convert the file to metres"
    hull = checks.check_solid(np.asarray(scan.vertices), f"mesh {visual.file}")
    checks.check_fits(hull, source, unit_fix=unit_fix)


def _collision_hulls(parts: list[Part]) -> trimesh.Trimesh:
    """Closed convex hulls of every collision piece (one per OBJ object, i.e. per V-HACD hull,
    as PyBullet builds them), concatenated, object frame: the volume used for mass."""
    from scipy.spatial import QhullError

    hulls = []
    for part in parts:
        try:
            with np.errstate(divide="ignore", invalid="ignore"):  # a flat piece: no volume
                hulls += part.hulls()
        except QhullError:
            raise InputError(
                f"collision mesh {part.file}: a piece has no volume (collinear or coplanar "
                "vertices)"
            ) from None
    if not hulls:
        raise InputError(f"collision mesh {parts[0].file} holds no 3-D hull")
    return trimesh.util.concatenate(hulls)


def _visual_part(ref: _MeshRef, scale: tuple[float, float, float], name: str) -> Part:
    """Visual piece for the URDF; PyBullet cannot read PLY, so a PLY scan is converted to a
    cached OBJ first."""
    file = ref.file
    if file.suffix.lower() != ".obj":
        mesh = _load_mesh(file)
        file = write_cached(trimesh.exchange.obj.export_obj(mesh), f"scan-{name}", ".obj")
    return Part("mesh", file=file, scale=scale, position=ref.position, orientation=ref.orientation)


def _ycb_info(folder_name: str):
    """The ycb-like spec whose YCB id or alias matches the folder name, if any."""
    key = normalise_name(folder_name)
    for spec in ycb_like_specs():
        if key in {normalise_name(k) for k in (spec.ycb_id, *spec.aliases) if k}:
            return spec
    return None


def _floats(text: str | None, count: int, default: float) -> tuple[float, ...]:
    if text is None:
        return (default,) * count
    values = [float(v) for v in text.split()]
    if len(values) == 1 and count > 1:
        values = values * count
    if len(values) != count:
        raise ValueError(f"expected {count} numbers, got {text!r}")
    return tuple(values)


def _mesh_ref(element: ET.Element, urdf: Path) -> _MeshRef | None:
    mesh = element.find("geometry/mesh")
    if mesh is None:
        return None
    filename = mesh.get("filename", "")
    for prefix in ("package://", "file://"):
        if filename.startswith(prefix):
            filename = filename[len(prefix) :]
    path = Path(filename)
    if not path.is_absolute():
        path = urdf.parent / path
    if not path.is_file():
        raise InputError(f"{urdf}: mesh file {path} not found")
    origin = element.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, 3, 0.0)
    rpy = _floats(origin.get("rpy") if origin is not None else None, 3, 0.0)
    checks.check_origin(xyz, rpy, urdf)
    scale = _floats(mesh.get("scale"), 3, 1.0)
    checks.check_scale(scale, urdf, path)
    quat = tuple(float(v) for v in Rotation.from_euler("xyz", rpy).as_quat())
    return _MeshRef(path, scale, xyz, quat)


def _mass_and_inertia(link: ET.Element, urdf: Path) -> float | None:
    """The link's ``<mass>`` (kg; None when absent), both it and ``<inertia>`` checked
    (``stages.objects.checks``). ValueError on a malformed number."""
    mass_el = link.find("inertial/mass")
    mass = None
    if mass_el is not None:
        value = mass_el.get("value")
        if value is None:
            raise InputError(f"{urdf}: <mass> has no value")
        mass = float(value)
        checks.check_mass(mass, urdf)
    inertia_el = link.find("inertial/inertia")
    if inertia_el is not None:
        given = {k: inertia_el.get(k) for k in checks.INERTIA_KEYS}
        checks.check_inertia({k: float(v) for k, v in given.items() if v}, mass, urdf)
    return mass


def _parse_urdf(urdf: Path) -> tuple[_MeshRef | None, list[_MeshRef], float | None]:
    """(visual mesh, collision meshes, mass) of a one-link URDF."""
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as err:
        raise InputError(f"cannot parse {urdf}: {err}") from err
    links = [
        link
        for link in root.iter("link")
        if link.find("visual") is not None or link.find("collision") is not None
    ]
    if len(links) != 1:
        raise InputError(f"{urdf}: expected one link with geometry, found {len(links)}")
    link = links[0]
    try:
        visuals = [r for r in (_mesh_ref(v, urdf) for v in link.findall("visual")) if r]
        collisions = [r for r in (_mesh_ref(c, urdf) for c in link.findall("collision")) if r]
        mass = _mass_and_inertia(link, urdf)
    except InputError:
        raise  # (an InputError is a ValueError: it names its own cause)
    except ValueError as err:
        raise InputError(f"{urdf}: malformed number ({err})") from err
    if mass is not None and mass <= 0.0:
        mass = None
    return (visuals[0] if visuals else None), collisions, mass
