// A tumour-ablation-like grid (thesis section 6.3.3, table 6.5): a 10 cm cube of tissue with a
// needle entering from the top (+z) whose tip sits at the origin. The cell size is a size field:
// 0.04 cm within 0.15 cm of the tip, growing linearly to 1 cm 4 cm away, so cell volumes span
// far more than 1000:1 (the sizes alone give 15600:1).
// data/make-pbvr-meshes.sh meshes it (gmsh -3) and adds the heat scalar; about 1.2M tetrahedra.
// `gmsh -setnumber scale S ablation.geo -3` multiplies every size by S (before the file name, or
// it comes too late); the script uses S = 0.235 for about 1.2M tetrahedra, larger S is coarser.
DefineConstant[ scale = 1.0 ];
SetFactory("Built-in");
L = 5.0;
Point(1) = {-L, -L, -L}; Point(2) = {L, -L, -L}; Point(3) = {L, L, -L}; Point(4) = {-L, L, -L};
Point(5) = {-L, -L, L};  Point(6) = {L, -L, L};  Point(7) = {L, L, L};  Point(8) = {-L, L, L};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 1};
Line(5) = {5, 6}; Line(6) = {6, 7}; Line(7) = {7, 8}; Line(8) = {8, 5};
Line(9) = {1, 5}; Line(10) = {2, 6}; Line(11) = {3, 7}; Line(12) = {4, 8};
Curve Loop(1) = {1, 2, 3, 4};    Plane Surface(1) = {1};
Curve Loop(2) = {5, 6, 7, 8};    Plane Surface(2) = {2};
Curve Loop(3) = {1, 10, -5, -9}; Plane Surface(3) = {3};
Curve Loop(4) = {2, 11, -6, -10}; Plane Surface(4) = {4};
Curve Loop(5) = {3, 12, -7, -11}; Plane Surface(5) = {5};
Curve Loop(6) = {4, 9, -8, -12}; Plane Surface(6) = {6};
Surface Loop(1) = {1, 2, 3, 4, 5, 6};
Volume(1) = {1};
// The needle's tip is at the origin (the needle itself, along +z, only shapes the heat scalar
// that data/pbvr_mesh_convert.py adds). The size field is a Threshold over the distance to the
// tip, written as a MathEval: gmsh 4.8's Distance field ignores points embedded in a volume.
Field[1] = MathEval;
Field[1].F = "Sqrt(x*x + y*y + z*z)";
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].LcMin = 0.04 * scale;
Field[2].LcMax = 1.0 * scale;
Field[2].DistMin = 0.15;
Field[2].DistMax = 4.0;
Background Field = 2;
Mesh.CharacteristicLengthExtendFromBoundary = 0;
Mesh.CharacteristicLengthFromPoints = 0;
Mesh.CharacteristicLengthFromCurvature = 0;
Mesh.Algorithm3D = 1;  // Delaunay
Mesh.Optimize = 0;     // speed; quality is not what PBVR needs
