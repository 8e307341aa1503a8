// Scene files (JSON): the keys of the scene as a whole; README.md ("Scene files") documents every
// key for users. Each wing documents and reads its own keys beside its reader, through the typed
// Parameters reader (host/core/parameters.h), which also finds the keys nobody read:
//   ray casting          host/raycast/raycast_parameters.cpp   step, early_termination, shading, lights,
//                                                              packages, tile_size
//   global illumination  host/illumination/illumination_parameters.cpp   method, pixels_per_package,
//                                                              scattering, merge_fragments, shadow_resolution
//   PBVR                 host/pbvr/pbvr_parameters.cpp         the "pbvr" object
// The keys read here:
//
//   "$comment"              any value, top level only; ignored.
//   "volume"                the volume to ray-cast; exactly one of "volume" and "mesh" is required. One of:
//                             "path/to/volume.vti"   a file read by extension (.vti .vtk .nhdr .nrrd .mhd .mha
//                                                    .nii .nii.gz .den); a .raw file needs the object form
//                             {"file": "path", "raw": {...}}   "raw" (optional) describes a headerless file:
//                                 "size":         [x, y, z] integers >= 1, required (at most 2^31 voxels)
//                                 "type":         "uint8" | "int8" | "uint16" | "int16" | "uint32" | "int32" |
//                                                 "float32" | "float64", required
//                                 "spacing":      [x, y, z] numbers > 0, default [1, 1, 1]
//                                 "origin":       [x, y, z] numbers, default [0, 0, 0]
//                                 "endian":       "little" | "big", default "little"
//                                 "header_bytes": integer >= 0, bytes skipped before the samples, default 0
//                             {"procedural": "marschner-lobb" | "sphere" | "box" | "constant", "size": n}
//                                 n^3 samples on [-1, 1]^3, n an integer in [2, 1024], default 64. Values in
//                                 [0, 1]: sphere of radius 0.8 (1 inside, 0 outside), box [-0.5, 0.5]^3 (1
//                                 inside), constant 0.5, Marschner-Lobb with fM = 6, alpha = 0.25.
//   "transfer_function"     required. Path to a ParaView colormap preset (.json).
//   "opacity_unit_distance" number > 0 (world units); replaces the preset's "OpacityUnitDistance"
//                           (default 1): opacities apply per this length of ray.
//   "camera"                {"eye": [3] default [0, 0, 3], "target": [3] default [0, 0, 0],
//                            "up": [3] default [0, 1, 0], "fov_y": vertical field of view in degrees, (0, 180),
//                            default 30}. eye != target; up not parallel to target - eye.
//   "image"                 {"width": integer in [1, 16384] default 512, "height": the same, default 512}
//   "background"            [r, g, b, a], straight alpha, each in [0, 1]; default [0, 0, 0, 0].
//   "illumination"          "local" (the default) | "global" (deep shadow map from the first light, see
//                           host/illumination/illumination.h; nothing of it is built or allocated for "local").
//   "mesh"                  instead of "volume": a tetrahedral mesh rendered by PBVR (host/pbvr/pbvr.h). One of:
//                             "path/to/mesh.vtu"   a .vtu, .pvtu (pieces) or legacy .vtk unstructured grid, active point scalars
//                             {"file": "path", "scalar": "name"}   "scalar" (optional) picks the point array
//                             {"pieces": ["a.vtu", "b.vtu", ...], "scalar": "name"}   one mesh in pieces, in
//                                 order (.vtu or legacy .vtk), as a .pvtu names them; under MPI each rank
//                                 reads only its own
//                             {"procedural": "box" | "graded", "cells": n, "volume_ratio": r}
//                                 n^3 cubes on [-1, 1]^3, 6 tetrahedra each, n an integer in [1, 128], default
//                                 16; "graded" grows the spacing geometrically from (-1, -1, -1) so the largest
//                                 cell is r times the smallest, r in [1, 1e9], default 1000 (graded only). The
//                                 scalar is 1 - |p - (-1, -1, -1)| / (2 sqrt 3), in [0, 1].
//   "pbvr"                  mesh scenes only (an error with "volume"). A mesh scene uses camera, image,
//                           background and transfer_function and ignores the ray-casting keys (step,
//                           shading, lights, illumination, ...), which are still checked.
//
// Any other key, at any level, is an error naming its dotted path ("camera.eyes"); so are wrong
// types and out-of-range numbers. Relative paths resolve against the scene file's folder.
//
// Overrides ("--set key=value") use the same dotted paths, with array indices for lights
// ("camera.eye=[0,0,4]", "step=0.25", "packages=rays", "shading.specular=0", "lights.0.intensity=2").
// The value is parsed as JSON and, failing that, taken as a string. Overrides edit the JSON before
// validation, so they are checked like the file. Conveniences: a key inside "shading" turns
// `true`/`false` into {"enabled": ...}; a key inside "volume" or "mesh" turns a path string into
// {"file": ...}; "volume.procedural" drops "file" and "raw", "volume.file" drops "procedural" and
// "size", "mesh.procedural" drops "file" and "scalar", "mesh.file" drops "procedural", "cells" and
// "volume_ratio";
// "lights.N" with N equal to the number of lights appends one. Relative paths given by an
// override resolve against the current directory, where the command was typed.

#include "host/scene/scene.h"
#include "host/scene/scene_cost.h"

#include "host/core/host_memory.h"
#include "host/core/input_error.h"
#include "host/core/parameters.h"
#include "host/io/mesh_io.h"
#include "host/io/volume_io.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <utility>

namespace tierflow {

namespace {

RawLayout readRawLayout(const Parameters &raw) {
    RawLayout layout;
    if (!raw.has("size")) raw.failAfterUnknownKeys("missing required key 'volume.raw.size'" + raw.overrideNote(""));
    const std::vector<int> size =
        raw.has("size") ? raw.integers("size", 3, 1, std::numeric_limits<int>::max(), "an array of 3 integers >= 1")
                        : std::vector<int>{1, 1, 1};
    double voxels = 1.0;
    for (int i = 0; i < 3; ++i) {
        layout.dims[size_t(i)] = size[size_t(i)];
        voxels *= size[size_t(i)];
    }
    // The same bound readVolume applies: beyond it the device buffers and size_t products overflow.
    if (voxels > 2147483648.0) raw.failValue("size", "at most 2^31 voxels in all");

    if (!raw.has("type")) {
        raw.failAfterUnknownKeys("missing required key 'volume.raw.type'" + raw.overrideNote(""));
        return layout;
    }
    static const std::map<std::string, ScalarType> types = {
        {"uint8", ScalarType::UInt8},   {"int8", ScalarType::Int8},       {"uint16", ScalarType::UInt16},
        {"int16", ScalarType::Int16},   {"uint32", ScalarType::UInt32},   {"int32", ScalarType::Int32},
        {"float32", ScalarType::Float32}, {"float64", ScalarType::Float64},
    };
    const auto type = types.find(raw.string("type", ""));
    if (type == types.end())
        raw.failValue("type", "uint8, int8, uint16, int16, uint32, int32, float32 or float64");
    layout.type = type->second;
    layout.spacing = raw.vector3("spacing", layout.spacing, Range::above(0.0));
    layout.origin = raw.vector3("origin", layout.origin);
    layout.bigEndian = raw.choice("endian", layout.bigEndian, {{"little", false}, {"big", true}});
    layout.headerBytes = size_t(raw.count("header_bytes", layout.headerBytes, "an integer >= 0"));
    return layout;
}

/// The object form of "volume" or "mesh", which needs exactly one of "file" and "procedural";
/// the bool is true for "file".
std::pair<Parameters, bool> readSourceObject(const Parameters &scene, const std::string &name) {
    if (!scene.isObject(name)) scene.failValue(name, "a path or an object");
    Parameters object = scene.object(name);
    const bool hasFile = object.has("file");
    if (hasFile == object.has("procedural"))
        scene.fail("'" + name + "' needs exactly one of '" + name + ".file' and '" + name + ".procedural'" +
                   (name == "mesh" ? std::string(" (or 'mesh.pieces')") : std::string()) + scene.overrideNote(name));
    return {object, hasFile};
}

VolumeSource readVolumeSource(const Parameters &scene) {
    VolumeSource source;
    if (scene.isString("volume")) {
        source.file = scene.path("volume");
        if (source.file.extension() == ".raw")
            scene.fail("'volume' is a .raw file, which needs {\"file\": ..., \"raw\": {\"size\", \"type\", ...}}" +
                       scene.overrideNote("volume"));
        return source;
    }
    const auto [volume, hasFile] = readSourceObject(scene, "volume");
    const bool hasSize = volume.has("size");
    const bool hasRaw = volume.has("raw");
    if (hasFile) {
        if (hasSize)
            volume.fail("'volume.size' applies to procedural volumes only; a raw file's size is 'volume.raw.size'" +
                        volume.overrideNote("size"));
        source.file = volume.path("file");
        if (hasRaw)
            source.raw = readRawLayout(volume.object("raw"));
        else if (source.file.extension() == ".raw")
            volume.fail("'volume.file' is a .raw file, which needs 'volume.raw' {\"size\", \"type\", ...}" +
                        volume.overrideNote("file"));
        return source;
    }
    if (hasRaw) volume.fail("'volume.raw' applies to 'volume.file' only" + volume.overrideNote("raw"));
    source.procedural = volume.string("procedural", "");
    static const std::set<std::string> generators = {"marschner-lobb", "sphere", "box", "constant"};
    if (!generators.contains(source.procedural))
        volume.failValue("procedural", "\"marschner-lobb\", \"sphere\", \"box\" or \"constant\"");
    source.proceduralSize = volume.integer("size", source.proceduralSize, 2, 1024);
    return source;
}

void checkMeshExtension(const Parameters &object, const std::filesystem::path &file, const std::string &key) {
    const std::string extension = file.extension().string();
    if (extension != ".vtu" && extension != ".vtk" && extension != ".pvtu")
        object.fail("'" + object.dotted(key) + "' must be a .vtu, .pvtu or legacy .vtk unstructured grid, got \"" +
                    file.filename().string() + "\"" + object.overrideNote(key));
}

MeshSource readMeshSource(const Parameters &scene) {
    MeshSource source;
    if (scene.isString("mesh")) {
        source.file = scene.path("mesh");
        checkMeshExtension(scene, source.file, "mesh");
        return source;
    }
    if (scene.isObject("mesh") && scene.object("mesh").has("pieces")) {
        const Parameters mesh = scene.object("mesh");
        for (const char *key : {"file", "procedural", "cells", "volume_ratio"})
            if (mesh.has(key))
                mesh.fail("'mesh." + std::string(key) + "' does not go with 'mesh.pieces'" + mesh.overrideNote(key));
        source.pieces = mesh.paths("pieces", "a non-empty array of .vtu or .vtk paths");
        for (size_t i = 0; i < source.pieces.size(); ++i) {
            const std::string extension = source.pieces[i].extension().string();
            if (extension != ".vtu" && extension != ".vtk")
                mesh.fail("'mesh.pieces." + std::to_string(i) + "' must be a .vtu or legacy .vtk unstructured grid, got \"" +
                          source.pieces[i].filename().string() + "\"" + mesh.overrideNote("pieces." + std::to_string(i)));
        }
        if (mesh.has("scalar")) {
            source.scalar = mesh.string("scalar", "");
            if (source.scalar.empty()) mesh.failValue("scalar", "a non-empty array name");
        }
        return source;
    }
    const auto [mesh, hasFile] = readSourceObject(scene, "mesh");
    const bool hasScalar = mesh.has("scalar");
    if (hasFile) {
        for (const char *key : {"cells", "volume_ratio"})
            if (mesh.has(key))
                mesh.fail("'mesh." + std::string(key) + "' applies to procedural meshes only" + mesh.overrideNote(key));
        source.file = mesh.path("file");
        checkMeshExtension(mesh, source.file, "file");
        if (hasScalar) {
            source.scalar = mesh.string("scalar", "");
            if (source.scalar.empty()) mesh.failValue("scalar", "a non-empty array name");
        }
        return source;
    }
    if (hasScalar) mesh.fail("'mesh.scalar' applies to 'mesh.file' only" + mesh.overrideNote("scalar"));
    source.procedural = mesh.string("procedural", "");
    if (source.procedural != "box" && source.procedural != "graded")
        mesh.failValue("procedural", "\"box\" or \"graded\"");
    // 128^3 cubes are 12.6 million tetrahedra, about 1 GB of mesh and device buffers.
    source.proceduralCells = mesh.integer("cells", source.proceduralCells, 1, 128);
    if (mesh.has("volume_ratio") && source.procedural != "graded")
        mesh.fail("'mesh.volume_ratio' applies to \"graded\" meshes only" + mesh.overrideNote("volume_ratio"));
    source.volumeRatio = mesh.number("volume_ratio", source.volumeRatio, {1.0, 1e9});
    return source;
}

Camera readCamera(const Parameters &camera, Camera defaults) {
    defaults.eye = camera.vector3("eye", defaults.eye);
    defaults.target = camera.vector3("target", defaults.target);
    defaults.up = camera.vector3("up", defaults.up);
    defaults.fovYDegrees = camera.number("fov_y", defaults.fovYDegrees, {0.0, 180.0, true, true});
    return defaults;
}

/// The keys of the scene as a whole; the wings read theirs.
Scene readScene(const Parameters &document, CostLimits limits) {
    Scene scene;
    scene.file = document.file();
    (void)document.has("$comment");
    const bool hasVolume = document.has("volume");
    const bool hasMesh = document.has("mesh");
    if (hasVolume == hasMesh)
        document.failAfterUnknownKeys(std::string(hasVolume ? "both 'volume' and 'mesh' are given" : "missing required key 'volume'") +
                      "; a scene needs exactly one of 'volume' (ray casting) and 'mesh' (PBVR)" +
                      document.overrideNoteWithin(hasVolume && document.overriddenWithin("mesh") ? "mesh" : "volume"));
    if (hasVolume && !hasMesh)
        scene.volume = readVolumeSource(document);
    else if (hasMesh && !hasVolume)
        scene.mesh = readMeshSource(document);
    if (document.has("pbvr")) {
        if (!hasMesh)
            document.failAfterUnknownKeys("'pbvr' applies to scenes with a 'mesh' only" + document.overrideNote("pbvr"));
        else
            readPbvrParameters(document.object("pbvr"), scene.pbvr);
    }
    scene.transferFunctionFile = document.path("transfer_function");
    if (document.has("opacity_unit_distance"))
        scene.opacityUnitDistance = document.number("opacity_unit_distance", 1.0, Range::above(0.0));

    RaycastSettings &view = scene.raycast;
    view.camera = readCamera(document.object("camera"), view.camera);
    const Parameters image = document.object("image");
    view.width = image.integer("width", view.width, 1, 16384);
    view.height = image.integer("height", view.height, 1, 16384);
    if (document.has("background")) {
        const std::vector<double> background =
            document.numbers("background", 4, {0.0, 1.0}, "an array of 4 numbers [r, g, b, a] in [0, 1]");
        view.background = glm::dvec4(background[0], background[1], background[2], background[3]);
    }
    readRaycastParameters(document, scene.raycast);
    scene.globalIllumination = document.choice("illumination", false, {{"local", false}, {"global", true}});
    readGlobalIlluminationParameters(document, scene.global);
    document.reportUnused();

    // The camera's consistency (eye != target, up not along the view) needs the image size too.
    try {
        (void)makeViewPlane(view.camera, view.width, view.height);
    } catch (const InputError &error) {
        document.fail(error.what() + document.overrideNote("camera"));
    }
    scene.pbvr.camera = view.camera;
    scene.pbvr.width = view.width;
    scene.pbvr.height = view.height;
    scene.pbvr.background = view.background;
    if (limits == CostLimits::Enforced) checkSceneCost(scene, document);
    return scene;
}

}  // namespace

Scene parseScene(const std::string &text, const std::filesystem::path &origin,
                 const std::vector<std::string> &overrides, CostLimits limits) {
    const Parameters document = Parameters::parse(text, origin, overrides);
    Scene scene = readScene(document, limits);
    scene.givenKeys = document.givenKeys();
    std::error_code error;
    const std::filesystem::path folder = std::filesystem::absolute(origin, error).parent_path();
    scene.contentKey = folder.lexically_normal().string() + "\n" +
                       document.canonicalText({"camera", "lights", "image", "background", "transfer_function",
                                               "opacity_unit_distance", "illumination"});
    return scene;
}

Scene loadScene(const std::filesystem::path &file, const std::vector<std::string> &overrides, CostLimits limits) {
    std::ifstream stream(file, std::ios::binary);
    if (!stream)
        throw InputError(file.string() + ": cannot open scene file");
    std::ostringstream text;
    text << stream.rdbuf();
    if (stream.bad())
        throw InputError(file.string() + ": cannot read scene file");
    return parseScene(text.str(), file, overrides, limits);
}

Volume loadSceneVolume(const Scene &scene) {
    const VolumeSource &source = scene.volume;
    if (source.procedural.empty())
        return source.raw ? readRawVolume(source.file, *source.raw) : readVolume(source.file);

    // Procedural volumes share Marschner-Lobb's frame, n^3 samples on [-1, 1]^3, so one camera
    // and one [0, 1] transfer function fit them all.
    const int n = source.proceduralSize;
    requireHostBytes(double(n) * double(n) * double(n) * sizeof(float),
                     scene.file.string() + ": 'volume.size' " + std::to_string(n) + " (" + std::to_string(n) + "^3 samples)");
    const std::array<int, 3> dims{n, n, n};
    const glm::dvec3 spacing(2.0 / double(n - 1));
    const glm::dvec3 origin(-1.0);
    if (source.procedural == "marschner-lobb")
        return marschnerLobb(n);
    if (source.procedural == "sphere")
        return sphereVolume(dims, spacing, origin, glm::dvec3(0.0), 0.8, 1.0f, 0.0f);
    if (source.procedural == "box")
        return boxVolume(dims, spacing, origin, glm::dvec3(-0.5), glm::dvec3(0.5), 1.0f, 0.0f);
    if (source.procedural == "constant")
        return constantVolume(dims, spacing, origin, 0.5f);
    throw InputError(scene.file.string() + ": 'volume.procedural' \"" + source.procedural + "\" is unknown");
}

TetraMesh loadSceneMesh(const Scene &scene) {
    if (!scene.mesh)
        throw InputError(scene.file.string() + ": the scene has no 'mesh'");
    const MeshSource &source = *scene.mesh;
    if (!source.pieces.empty()) {
        // In order, as a .pvtu's pieces: a cell's index is the same whether one process or ranks read them.
        std::vector<TetraMesh> pieces;
        for (const std::filesystem::path &piece : source.pieces) pieces.push_back(readTetraMesh(piece, source.scalar));
        return concatenateMeshes(pieces, source.pieces.front().string() + " and " +
                                             std::to_string(source.pieces.size() - 1) + " more pieces");
    }
    if (source.procedural.empty())
        return readTetraMesh(source.file, source.scalar);

    // The procedural volumes' frame, [-1, 1]^3, so their cameras fit. The scalar, in [0, 1], falls
    // linearly with the distance from the corner (-1, -1, -1), where the graded mesh has its
    // finest cells: a heat source there, like the needle tip of an ablation grid.
    const glm::ivec3 cells(source.proceduralCells);
    const glm::dvec3 lo(-1.0), hi(1.0);
    const double diagonal = glm::length(hi - lo);
    const auto heat = [lo, diagonal](glm::dvec3 p) { return std::max(0.0, 1.0 - glm::length(p - lo) / diagonal); };
    if (source.procedural == "box")
        return makeBoxMesh(cells, lo, hi, heat);
    if (source.procedural == "graded")
        return makeGradedMesh(cells, lo, hi, source.volumeRatio, heat);
    throw InputError(scene.file.string() + ": 'mesh.procedural' \"" + source.procedural + "\" is unknown");
}

TransferFunction loadSceneTransferFunction(const Scene &scene) {
    TransferFunction function = readTransferFunction(scene.transferFunctionFile);
    if (scene.opacityUnitDistance)
        function.unitDistance = *scene.opacityUnitDistance;
    return function;
}

}  // namespace tierflow
