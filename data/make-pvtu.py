#!/usr/bin/python3
"""Writes a tetrahedral (or hexahedral) grid as a partitioned VTK .pvtu of N pieces, for PBVR
under MPI (README "Running under MPI"): piece p holds the contiguous run of cells
[n*p/N, n*(p+1)/N) of the input, with the points those cells use, so the pieces in order are the
input's cells in order (tierflow reads a .pvtu's pieces in order, whether one process reads them
all or each MPI rank its own).

    data/make-pvtu.py INPUT.vtu|INPUT.vtk PIECES OUTPUT.pvtu

Needs VTK's Python module (Debian: python3-vtk9, for Debian's /usr/bin/python3). Pieces are written beside OUTPUT as
OUTPUT-stem_<p>.vtu; every file goes to a temporary name first and is renamed, so an interrupted
run leaves no partial piece.
"""
import os
import sys

try:
    import vtk
except ImportError:
    sys.exit("make-pvtu.py: VTK's Python module is missing (Debian: apt-get install python3-vtk9)")


def read_grid(path):
    if path.lower().endswith(".vtu"):
        reader = vtk.vtkXMLUnstructuredGridReader()
    elif path.lower().endswith(".vtk"):
        reader = vtk.vtkUnstructuredGridReader()
        reader.ReadAllScalarsOn()
    else:
        sys.exit(f"make-pvtu.py: {path}: expected a .vtu or legacy .vtk unstructured grid")
    if not os.path.isfile(path):
        sys.exit(f"make-pvtu.py: {path}: no such file")
    reader.SetFileName(path)
    reader.Update()
    grid = reader.GetOutput()
    if grid is None or grid.GetNumberOfCells() == 0:
        sys.exit(f"make-pvtu.py: {path}: no cells read")
    return grid


def piece_of(grid, first, end):
    """Cells [first, end) of `grid` in order, with only the points they use (vtkExtractCells
    keeps the cells' order for a sorted id list)."""
    ids = vtk.vtkIdList()
    for cell in range(first, end):
        ids.InsertNextId(cell)
    extract = vtk.vtkExtractCells()
    extract.SetInputData(grid)
    extract.SetCellList(ids)
    extract.Update()
    return extract.GetOutput()


def write_atomically(path, write):
    temporary = f"{path}.tmp-{os.getpid()}"
    write(temporary)
    os.replace(temporary, path)


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__.strip().split("\n\n")[1].strip())
    source, count_text, output = sys.argv[1:]
    if not count_text.isdigit() or int(count_text) < 1:
        sys.exit(f"make-pvtu.py: PIECES must be a positive integer, got '{count_text}'")
    if not output.endswith(".pvtu"):
        sys.exit(f"make-pvtu.py: {output}: the output must end in .pvtu")
    grid = read_grid(source)
    cells = grid.GetNumberOfCells()
    count = min(int(count_text), cells)
    folder = os.path.dirname(os.path.abspath(output))
    stem = os.path.basename(output)[: -len(".pvtu")]
    os.makedirs(folder, exist_ok=True)

    point_data = grid.GetPointData()
    arrays = []
    for i in range(point_data.GetNumberOfArrays()):
        array = point_data.GetArray(i)
        if array is not None:
            arrays.append((array.GetName(), array.GetDataTypeAsString(), array.GetNumberOfComponents()))
    active = point_data.GetScalars().GetName() if point_data.GetScalars() else None

    sources = []
    for p in range(count):
        piece = piece_of(grid, cells * p // count, cells * (p + 1) // count)
        name = f"{stem}_{p}.vtu"

        def write_piece(path, piece=piece):
            writer = vtk.vtkXMLUnstructuredGridWriter()
            writer.SetFileName(path)
            writer.SetInputData(piece)
            writer.SetDataModeToBinary()
            if not writer.Write():
                sys.exit(f"make-pvtu.py: {path}: could not be written")

        write_atomically(os.path.join(folder, name), write_piece)
        sources.append(name)

    # The .pvtu itself is a short XML index of the pieces and their arrays.
    vtk_type = {"float": "Float32", "double": "Float64", "int": "Int32", "unsigned_char": "UInt8",
                "char": "Int8", "short": "Int16", "long": "Int64", "unsigned_int": "UInt32", "idtype": "Int64"}
    scalars = f' Scalars="{active}"' if active else ""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="PUnstructuredGrid" version="0.1" byte_order="LittleEndian">',
             '  <PUnstructuredGrid GhostLevel="0">',
             f"    <PPointData{scalars}>"]
    for name, kind, components in arrays:
        lines.append(f'      <PDataArray type="{vtk_type.get(kind, "Float32")}" Name="{name}" '
                     f'NumberOfComponents="{components}"/>')
    points_type = "Float64" if grid.GetPoints().GetDataType() == vtk.VTK_DOUBLE else "Float32"
    lines += ["    </PPointData>",
              f'    <PPoints><PDataArray type="{points_type}" NumberOfComponents="3"/></PPoints>']
    lines += [f'    <Piece Source="{name}"/>' for name in sources]
    lines += ["  </PUnstructuredGrid>", "</VTKFile>", ""]

    def write_index(path):
        with open(path, "w") as out:
            out.write("\n".join(lines))

    write_atomically(output, write_index)
    print(f"wrote {output}: {count} pieces of {cells} cells")


if __name__ == "__main__":
    main()
