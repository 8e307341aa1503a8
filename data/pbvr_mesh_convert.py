#!/usr/bin/env python3
"""Converts meshes for tierflow's PBVR into binary legacy VTK unstructured grids of tetrahedra
with one point scalar (what host/core/tetra_mesh.cpp reads). Python's standard library only.

  pbvr_mesh_convert.py gmsh-ablation IN.vtk OUT.vtk
      IN: gmsh's legacy ASCII VTK of data/meshes/ablation.geo. Keeps the tetrahedra (gmsh also
      writes its line, triangle and vertex elements) and adds the point scalar "heat": a
      normalised temperature rise around a radio-frequency ablation needle whose tip is at the
      origin and whose shaft runs along +z, an ellipsoidal lesion just behind the tip (radii
      0.9 cm across, 1.3 cm along the needle, centred 0.3 cm up the shaft) plus conduction along
      the shaft: heat = max(exp(-(r^2 / 0.81 + (z - 0.3)^2 / 1.69)), 0.5 exp(-r^2 / 0.04) [z > 0]),
      r the distance to the needle axis. Synthetic: it shapes the data like an ablation
      simulation, it is not one.
  pbvr_mesh_convert.py dolfin IN.xml[.gz] OUT.vtk
      IN: a DOLFIN XML tetrahedral mesh (dolfin-doc's aneurysm.xml.gz has no data). Adds the
      point scalar "radius": the distance to the centroid of the points over its maximum, in
      [0, 1], so a transfer function can show shells of the geometry.

Writes OUT beside itself under a temporary name and renames it, so a failure leaves nothing.
Exit status 1 with one line "pbvr_mesh_convert.py: error: ..." naming the file on bad input.
"""

import array
import gzip
import math
import os
import sys
import xml.etree.ElementTree as ElementTree

VTK_TETRA = 10


class ConvertError(Exception):
    pass


def write_legacy_vtk(path, points, cells, scalar_name, scalars, title):
    """points: flat list x, y, z, ...; cells: flat list of 4 indices per tetrahedron."""
    point_count = len(points) // 3
    cell_count = len(cells) // 4
    coordinates = array.array("d", points)
    connectivity = array.array("i")
    for c in range(cell_count):
        connectivity.extend((4, cells[4 * c], cells[4 * c + 1], cells[4 * c + 2], cells[4 * c + 3]))
    types = array.array("i", [VTK_TETRA]) * cell_count
    values = array.array("f", scalars)
    if sys.byteorder == "little":  # legacy VTK binary is big-endian
        for block in (coordinates, connectivity, types, values):
            block.byteswap()
    temporary = path + ".partial"
    try:
        with open(temporary, "wb") as out:
            out.write(b"# vtk DataFile Version 3.0\n" + title.encode()[:250] + b"\nBINARY\nDATASET UNSTRUCTURED_GRID\n")
            out.write(b"POINTS %d double\n" % point_count)
            coordinates.tofile(out)
            out.write(b"\nCELLS %d %d\n" % (cell_count, 5 * cell_count))
            connectivity.tofile(out)
            out.write(b"\nCELL_TYPES %d\n" % cell_count)
            types.tofile(out)
            out.write(b"\nPOINT_DATA %d\nSCALARS %s float 1\nLOOKUP_TABLE default\n" % (point_count, scalar_name.encode()))
            values.tofile(out)
            out.write(b"\n")
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def read_gmsh_ascii_vtk(path):
    with open(path, "r") as source:
        tokens = source.read().split()
    try:
        at = tokens.index("POINTS")
        point_count = int(tokens[at + 1])
        points = [float(t) for t in tokens[at + 3:at + 3 + 3 * point_count]]
        at = tokens.index("CELLS", at)
        cell_count, size = int(tokens[at + 1]), int(tokens[at + 2])
        raw = [int(t) for t in tokens[at + 3:at + 3 + size]]
        at = tokens.index("CELL_TYPES", at)
        cell_types = [int(t) for t in tokens[at + 2:at + 2 + cell_count]]
    except (ValueError, IndexError) as error:
        raise ConvertError(f"{path}: not a complete legacy ASCII VTK unstructured grid ({error})")
    if len(points) != 3 * point_count or len(cell_types) != cell_count:
        raise ConvertError(f"{path}: truncated")
    cells = []
    offset = 0
    for cell_type in cell_types:
        n = raw[offset]
        if cell_type == VTK_TETRA:
            if n != 4:
                raise ConvertError(f"{path}: a tetrahedron with {n} points")
            cells.extend(raw[offset + 1:offset + 5])
        offset += n + 1
    if not cells:
        raise ConvertError(f"{path}: no tetrahedra (did gmsh mesh the volume?)")
    return points, cells


def ablation_heat(x, y, z):
    r2 = x * x + y * y
    lesion = math.exp(-(r2 / 0.81 + (z - 0.3) ** 2 / 1.69))
    shaft = 0.5 * math.exp(-r2 / 0.04) if z > 0.0 else 0.0
    return max(lesion, shaft)


def convert_gmsh_ablation(source, target):
    points, cells = read_gmsh_ascii_vtk(source)
    heat = [ablation_heat(points[3 * i], points[3 * i + 1], points[3 * i + 2]) for i in range(len(points) // 3)]
    write_legacy_vtk(target, points, cells, "heat", heat, "tierflow ablation grid (data/meshes/ablation.geo)")
    return len(cells) // 4


def convert_dolfin(source, target):
    opener = gzip.open if source.endswith(".gz") else open
    points, cells = [], []
    try:
        with opener(source, "rb") as stream:
            for _, element in ElementTree.iterparse(stream):
                tag = element.tag.rsplit("}", 1)[-1]
                if tag == "vertex":
                    index = int(element.get("index"))
                    if index != len(points) // 3:
                        raise ConvertError(f"{source}: vertices out of order at {index}")
                    points.extend((float(element.get("x")), float(element.get("y")), float(element.get("z", "0"))))
                    element.clear()
                elif tag == "tetrahedron":
                    cells.extend(int(element.get(k)) for k in ("v0", "v1", "v2", "v3"))
                    element.clear()
    except (ElementTree.ParseError, OSError, EOFError, TypeError, ValueError) as error:
        raise ConvertError(f"{source}: not a readable DOLFIN XML mesh ({error})")
    point_count = len(points) // 3
    if not cells or point_count == 0:
        raise ConvertError(f"{source}: no tetrahedra")
    if max(cells) >= point_count or min(cells) < 0:
        raise ConvertError(f"{source}: a cell refers to a missing vertex")
    centre = [sum(points[axis::3]) / point_count for axis in range(3)]
    radius = [math.dist(points[3 * i:3 * i + 3], centre) for i in range(point_count)]
    largest = max(radius) or 1.0
    write_legacy_vtk(target, points, cells, "radius", [r / largest for r in radius],
                     "DOLFIN mesh " + os.path.basename(source))
    return len(cells) // 4


def main(argv):
    if len(argv) != 4 or argv[1] not in ("gmsh-ablation", "dolfin"):
        print(__doc__.strip().split("\n\n")[1], file=sys.stderr)
        return 2
    try:
        convert = convert_gmsh_ablation if argv[1] == "gmsh-ablation" else convert_dolfin
        if not os.path.isfile(argv[2]):
            raise ConvertError(f"{argv[2]}: no such file")
        cells = convert(argv[2], argv[3])
        print(f"pbvr_mesh_convert.py: wrote {argv[3]} ({cells} tetrahedra)", file=sys.stderr)
        return 0
    except (ConvertError, OSError) as error:
        print(f"pbvr_mesh_convert.py: error: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
