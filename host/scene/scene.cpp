// Scene files (JSON). Every key, its type, range and default; README.md ("Scene files") copies this.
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
//   "step"                  sampling distance along rays in units of the smallest voxel spacing,
//                           [0.001, 100]; default 0.5.
//   "early_termination"     stop a ray once its opacity reaches this, (0, 1] (1 = never stop early);
//                           default 0.99.
//   "shading"               true | false, or {"enabled": bool default true, "ambient": [0, 10] default 0.2,
//                           "diffuse": [0, 10] default 0.7, "specular": [0, 10] default 0.3,
//                           "shininess": [0, 10000] default 32} (Phong, gradient as normal).
//   "lights"                [{"direction": [3] non-zero, normalised on load, the direction the light
//                           travels, default [0, 0, -1]; "color": [3] each in [0, 1], default [1, 1, 1];
//                           "intensity": [0, 1000], default 1}, ...]. Absent or empty: one headlight
//                           along the view direction.
//   "illumination"          "local" (the default) | "global" (deep shadow map from the first light, see
//                           host/illumination/illumination.h; nothing of it is built or allocated for "local").
//   "method"                global illumination: "packages" (default; a package per scan-line fragment) |
//                           "sweep" (one launch per scan-line advance, the baseline); ignored for "local".
//   "pixels_per_package"    packages method: pixels a package advances before it re-emits, integer in
//                           [1, 16384]; default 8.
//   "scattering"            global illumination: share of the shadow map's colour that reaches a
//                           sample as coloured light, [0, 1]; default 0 (pure shadowing).
//   "merge_fragments"       global illumination: adjacent scan-line fragments sharing one package and
//                           shadow array, 1 | 2 | 4; default 1.
//   "shadow_resolution"     global illumination: stored shadow bins per ray sample, 1 | 0.5 | 0.25 |
//                           0.125; default 1.
//   "packages"              work package shape: "tiles" (default) | "rays".
//   "tile_size"             tile edge in pixels, integer in [1, 32]; default 8.
//   "mesh"                  instead of "volume": a tetrahedral mesh rendered by PBVR (host/pbvr/pbvr.h). One of:
//                             "path/to/mesh.vtu"   a .vtu or legacy .vtk unstructured grid, active point scalars
//                             {"file": "path", "scalar": "name"}   "scalar" (optional) picks the point array
//                             {"procedural": "box" | "graded", "cells": n, "volume_ratio": r}
//                                 n^3 cubes on [-1, 1]^3, 6 tetrahedra each, n an integer in [1, 128], default
//                                 16; "graded" grows the spacing geometrically from (-1, -1, -1) so the largest
//                                 cell is r times the smallest, r in [1, 1e9], default 1000 (graded only). The
//                                 scalar is 1 - |p - (-1, -1, -1)| / (2 sqrt 3), in [0, 1].
//   "pbvr"                  mesh scenes only (an error with "volume"); the PbvrSettings:
//                             "p_max":           particles per repetition by volume, [0, 1e12], default 1e5
//                             "subpixel_level":  l, integer in [1, 16], default 4
//                             "repetitions":     R, integer in [1, 100000], default 1
//                             "generation":      "rejection" (default) | "transformed"
//                             "regrouping":      "off" | "chunks" (default) | "flat"
//                             "chunk_size":      K, integer in [1, 2^31 - 1], default 256
//                             "depth_weighting": bool, equation 4.15, default false
//                             "seed":            integer in [0, 2^53], default 1
//                             "density":         "budget" (default) | "calibrated" (p_max ignored)
//                             "classification":  "post" (default: interpolate the scalar, then classify) |
//                                                "pre" (classify the vertices, interpolate colour and opacity) |
//                                                "late" (classify each pixel's mean subpixel scalar)
//                           A mesh scene uses camera, image, background and transfer_function
//                           and ignores the ray-casting keys (step, shading, lights, illumination, ...).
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

#include "host/core/input_error.h"
#include "host/io/mesh_io.h"
#include "host/io/volume_io.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <sstream>

namespace tierflow {

namespace {

using nlohmann::json;

/// Every key a scene may hold, as dotted paths; "#" stands for an array index.
const std::set<std::string> &knownKeys() {
    static const std::set<std::string> keys = {
        "$comment",
        "volume", "volume.file", "volume.procedural", "volume.size", "volume.raw", "volume.raw.size",
        "volume.raw.type", "volume.raw.spacing", "volume.raw.origin", "volume.raw.endian", "volume.raw.header_bytes",
        "transfer_function", "opacity_unit_distance",
        "camera", "camera.eye", "camera.target", "camera.up", "camera.fov_y",
        "image", "image.width", "image.height",
        "background", "step", "early_termination",
        "shading", "shading.enabled", "shading.ambient", "shading.diffuse", "shading.specular", "shading.shininess",
        "lights", "lights.#", "lights.#.direction", "lights.#.color", "lights.#.intensity",
        "illumination", "packages", "tile_size", "method", "pixels_per_package", "scattering",
        "merge_fragments", "shadow_resolution",
        "mesh", "mesh.file", "mesh.scalar", "mesh.procedural", "mesh.cells", "mesh.volume_ratio",
        "pbvr", "pbvr.p_max", "pbvr.subpixel_level", "pbvr.repetitions", "pbvr.generation", "pbvr.regrouping",
        "pbvr.chunk_size", "pbvr.depth_weighting", "pbvr.seed", "pbvr.density", "pbvr.classification",
    };
    return keys;
}

bool isIndex(const std::string &segment) {
    return !segment.empty() && segment.size() <= 9 && std::all_of(segment.begin(), segment.end(), [](char c) {
        return c >= '0' && c <= '9';
    });
}

std::string formatNumber(double value) {
    std::ostringstream text;
    text << value;
    return text.str();
}

/// A JSON value for an error message: one line, and short, since a whole object could be pasted.
std::string describe(const json &value) {
    std::string text = value.dump();
    if (text.size() > 60)
        text = text.substr(0, 57) + "...";
    return text;
}

struct Interval {
    double lo;
    double hi;
    bool loOpen = false;
    bool hiOpen = false;

    bool contains(double value) const {
        return (loOpen ? value > lo : value >= lo) && (hiOpen ? value < hi : value <= hi);
    }
    std::string text() const {
        if (hi == std::numeric_limits<double>::infinity())
            return (loOpen ? "> " : ">= ") + formatNumber(lo);
        return std::string(loOpen ? "in (" : "in [") + formatNumber(lo) + ", " + formatNumber(hi) + (hiOpen ? ")" : "]");
    }
};

constexpr double infinity = std::numeric_limits<double>::infinity();

/// Typed, range-checked reads of one scene document; every error names the file and the dotted key.
class SceneReader {
  public:
    SceneReader(std::filesystem::path file, std::map<std::string, std::string> overriddenBy)
        : file_(std::move(file)), overriddenBy_(std::move(overriddenBy)) {}

    Scene read(const json &document) const {
        if (!document.is_object())
            fail("the scene must be a JSON object, got " + describe(document));
        checkKeys(document, "",
                  {"$comment", "volume", "transfer_function", "opacity_unit_distance", "camera", "image", "background",
                   "step", "early_termination", "shading", "lights", "illumination", "packages", "tile_size",
                   "method", "pixels_per_package", "scattering", "merge_fragments", "shadow_resolution", "mesh",
                   "pbvr"});

        Scene scene;
        scene.file = file_;
        const bool hasVolume = document.contains("volume");
        const bool hasMesh = document.contains("mesh");
        if (hasVolume == hasMesh)
            fail(std::string(hasVolume ? "both 'volume' and 'mesh' are given" : "missing required key 'volume'") +
                 "; a scene needs exactly one of 'volume' (ray casting) and 'mesh' (PBVR)" +
                 overrideNoteWithin(hasVolume && overrideWithin("mesh") ? "mesh" : "volume"));
        if (hasVolume)
            scene.volume = readVolumeSource(document["volume"]);
        else
            scene.mesh = readMeshSource(document["mesh"]);
        if (document.contains("pbvr")) {
            if (!hasMesh)
                fail("'pbvr' applies to scenes with a 'mesh' only" + overrideNote("pbvr"));
            readPbvr(document["pbvr"], scene.pbvr);
        }
        if (!document.contains("transfer_function"))
            fail("missing required key 'transfer_function'");
        scene.transferFunctionFile = readPath(document["transfer_function"], "transfer_function");
        if (document.contains("opacity_unit_distance"))
            scene.opacityUnitDistance =
                readNumber(document["opacity_unit_distance"], "opacity_unit_distance", {0.0, infinity, true});

        if (document.contains("camera"))
            scene.camera = readCamera(document["camera"]);
        if (document.contains("image")) {
            const json &image = document["image"];
            requireObject(image, "image");
            checkKeys(image, "image", {"width", "height"});
            if (image.contains("width"))
                scene.width = readInteger(image["width"], "image.width", 1, 16384);
            if (image.contains("height"))
                scene.height = readInteger(image["height"], "image.height", 1, 16384);
        }
        if (document.contains("background"))
            scene.background = readBackground(document["background"]);
        if (document.contains("step"))
            scene.stepVoxels = readNumber(document["step"], "step", {1e-3, 100.0});
        if (document.contains("early_termination"))
            scene.earlyTermination =
                readNumber(document["early_termination"], "early_termination", {0.0, 1.0, true, false});
        if (document.contains("shading"))
            scene.shading = readShading(document["shading"]);
        if (document.contains("lights"))
            scene.lights = readLights(document["lights"]);
        if (document.contains("illumination")) {
            const std::string illumination = readString(document["illumination"], "illumination");
            if (illumination != "local" && illumination != "global")
                fail("'illumination' must be \"local\" or \"global\", got " + describe(document["illumination"]) +
                     overrideNote("illumination"));
            scene.illumination = illumination;
        }
        if (document.contains("method")) {
            const std::string method = readString(document["method"], "method");
            if (method == "packages")
                scene.method = IlluminationMethod::Packages;
            else if (method == "sweep")
                scene.method = IlluminationMethod::Sweep;
            else
                fail("'method' must be \"packages\" or \"sweep\", got " + describe(document["method"]) +
                     overrideNote("method"));
        }
        if (document.contains("pixels_per_package"))
            scene.pixelsPerPackage = readInteger(document["pixels_per_package"], "pixels_per_package", 1, 16384);
        if (document.contains("scattering"))
            scene.scattering = readNumber(document["scattering"], "scattering", {0.0, 1.0});
        if (document.contains("merge_fragments")) {
            scene.mergeFragments = readInteger(document["merge_fragments"], "merge_fragments", 1, 4);
            if (scene.mergeFragments == 3)
                fail("'merge_fragments' must be 1, 2 or 4, got 3" + overrideNote("merge_fragments"));
        }
        if (document.contains("shadow_resolution")) {
            const double resolution = readNumber(document["shadow_resolution"], "shadow_resolution", {0.125, 1.0});
            if (resolution != 1.0 && resolution != 0.5 && resolution != 0.25 && resolution != 0.125)
                fail("'shadow_resolution' must be 1, 0.5, 0.25 or 0.125, got " + describe(document["shadow_resolution"]) +
                     overrideNote("shadow_resolution"));
            scene.shadowSamplesPerBin = int(1.0 / resolution);
        }
        if (document.contains("packages")) {
            const std::string packages = readString(document["packages"], "packages");
            if (packages == "tiles")
                scene.packages = PackageLayout::Tiles;
            else if (packages == "rays")
                scene.packages = PackageLayout::Rays;
            else
                fail("'packages' must be \"tiles\" or \"rays\", got " + describe(document["packages"]) +
                     overrideNote("packages"));
        }
        if (document.contains("tile_size"))
            scene.tileSize = readInteger(document["tile_size"], "tile_size", 1, 32);

        // The camera's consistency (eye != target, up not along the view) needs the image size too.
        try {
            (void)makeViewPlane(scene.camera, scene.width, scene.height);
        } catch (const InputError &error) {
            fail(error.what() + overrideNote("camera"));
        }
        scene.pbvr.camera = scene.camera;
        scene.pbvr.width = scene.width;
        scene.pbvr.height = scene.height;
        scene.pbvr.background = scene.background;
        return scene;
    }

  private:
    std::filesystem::path file_;
    std::map<std::string, std::string> overriddenBy_;  ///< dotted key -> the override that set it

    [[noreturn]] void fail(const std::string &what) const { throw InputError(file_.string() + ": " + what); }

    /// The override that set `key` or an object above it, for messages and for resolving paths.
    const std::string *overrideOf(const std::string &key) const {
        for (std::string prefix = key;;) {
            if (auto found = overriddenBy_.find(prefix); found != overriddenBy_.end())
                return &found->second;
            const size_t dot = prefix.rfind('.');
            if (dot == std::string::npos)
                return nullptr;
            prefix.resize(dot);
        }
    }
    std::string overrideNote(const std::string &key) const {
        const std::string *text = overrideOf(key);
        return text ? " (set by override '" + *text + "')" : std::string();
    }

    /// The override that set `key`, an object above it or a key inside it: the source of a conflict
    /// between whole objects, such as "mesh.procedural=box" on a volume scene.
    const std::string *overrideWithin(const std::string &key) const {
        if (const std::string *above = overrideOf(key))
            return above;
        const auto inside = overriddenBy_.lower_bound(key + ".");
        if (inside != overriddenBy_.end() && inside->first.starts_with(key + "."))
            return &inside->second;
        return nullptr;
    }
    std::string overrideNoteWithin(const std::string &key) const {
        const std::string *text = overrideWithin(key);
        return text ? " (set by override '" + *text + "')" : std::string();
    }

    [[noreturn]] void failValue(const std::string &key, const std::string &expected, const json &value) const {
        fail("'" + key + "' must be " + expected + ", got " + describe(value) + overrideNote(key));
    }

    void checkKeys(const json &object, const std::string &path, std::initializer_list<const char *> allowed) const {
        for (const auto &[key, value] : object.items()) {
            if (std::find(allowed.begin(), allowed.end(), key) != allowed.end())
                continue;
            std::string known;
            for (const char *name : allowed)
                if (std::string_view(name) != "$comment")
                    known += (known.empty() ? "" : ", ") + std::string(name);
            fail("unknown key '" + (path.empty() ? key : path + "." + key) + "'" + overrideNote(path) +
                 " (known: " + known + ")");
        }
    }

    void requireObject(const json &value, const std::string &key) const {
        if (!value.is_object())
            failValue(key, "an object", value);
    }

    double readNumber(const json &value, const std::string &key, Interval range) const {
        // JSON has no NaN, but an override like "step=1e999" parses to infinity.
        if (!value.is_number() || !std::isfinite(value.get<double>()) || !range.contains(value.get<double>()))
            failValue(key, "a number " + range.text(), value);
        return value.get<double>();
    }

    int readInteger(const json &value, const std::string &key, int lo, int hi) const {
        const std::string expected = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
        if (!value.is_number())
            failValue(key, expected, value);
        const double number = value.get<double>();
        if (!std::isfinite(number) || number != std::floor(number) || number < lo || number > hi)
            failValue(key, expected, value);
        return int(number);
    }

    bool readBool(const json &value, const std::string &key) const {
        if (!value.is_boolean())
            failValue(key, "true or false", value);
        return value.get<bool>();
    }

    std::string readString(const json &value, const std::string &key) const {
        if (!value.is_string())
            failValue(key, "a string", value);
        return value.get<std::string>();
    }

    glm::dvec3 readVector3(const json &value, const std::string &key, Interval range = {-infinity, infinity}) const {
        const std::string expected = range.lo == -infinity ? "an array of 3 finite numbers"
                                                           : "an array of 3 numbers " + range.text();
        if (!value.is_array() || value.size() != 3)
            failValue(key, expected, value);
        glm::dvec3 result;
        for (int i = 0; i < 3; ++i) {
            const json &component = value[size_t(i)];
            if (!component.is_number() || !std::isfinite(component.get<double>()) ||
                !range.contains(component.get<double>()))
                failValue(key, expected, value);
            result[i] = component.get<double>();
        }
        return result;
    }

    std::filesystem::path readPath(const json &value, const std::string &key) const {
        const std::string text = readString(value, key);
        if (text.empty())
            failValue(key, "a non-empty path", value);
        std::filesystem::path path(text);
        if (path.is_relative()) {
            // A path typed on the command line means what it means in the shell's directory.
            const std::filesystem::path base = overrideOf(key) ? std::filesystem::current_path()
                                                               : std::filesystem::absolute(file_).parent_path();
            path = base / path;
        }
        return path.lexically_normal();
    }

    VolumeSource readVolumeSource(const json &value) const {
        VolumeSource source;
        if (value.is_string()) {
            source.file = readPath(value, "volume");
            if (source.file.extension() == ".raw")
                fail("'volume' is a .raw file, which needs {\"file\": ..., \"raw\": {\"size\", \"type\", ...}}" +
                     overrideNote("volume"));
            return source;
        }
        if (!value.is_object())
            failValue("volume", "a path or an object", value);
        checkKeys(value, "volume", {"file", "raw", "procedural", "size"});
        const bool hasFile = value.contains("file");
        const bool hasProcedural = value.contains("procedural");
        if (hasFile == hasProcedural)
            fail("'volume' needs exactly one of 'volume.file' and 'volume.procedural'" + overrideNote("volume"));
        if (hasFile) {
            if (value.contains("size"))
                fail("'volume.size' applies to procedural volumes only; a raw file's size is 'volume.raw.size'" +
                     overrideNote("volume.size"));
            source.file = readPath(value["file"], "volume.file");
            if (value.contains("raw"))
                source.raw = readRawLayout(value["raw"]);
            else if (source.file.extension() == ".raw")
                fail("'volume.file' is a .raw file, which needs 'volume.raw' {\"size\", \"type\", ...}" +
                     overrideNote("volume.file"));
            return source;
        }
        if (value.contains("raw"))
            fail("'volume.raw' applies to 'volume.file' only" + overrideNote("volume.raw"));
        source.procedural = readString(value["procedural"], "volume.procedural");
        static const std::set<std::string> generators = {"marschner-lobb", "sphere", "box", "constant"};
        if (!generators.contains(source.procedural))
            failValue("volume.procedural", "\"marschner-lobb\", \"sphere\", \"box\" or \"constant\"",
                      value["procedural"]);
        if (value.contains("size"))
            source.proceduralSize = readInteger(value["size"], "volume.size", 2, 1024);
        return source;
    }

    MeshSource readMeshSource(const json &value) const {
        MeshSource source;
        if (value.is_string()) {
            source.file = readPath(value, "mesh");
            checkMeshExtension(source.file, "mesh");
            return source;
        }
        if (!value.is_object())
            failValue("mesh", "a path or an object", value);
        checkKeys(value, "mesh", {"file", "scalar", "procedural", "cells", "volume_ratio"});
        const bool hasFile = value.contains("file");
        const bool hasProcedural = value.contains("procedural");
        if (hasFile == hasProcedural)
            fail("'mesh' needs exactly one of 'mesh.file' and 'mesh.procedural'" + overrideNote("mesh"));
        if (hasFile) {
            for (const char *key : {"cells", "volume_ratio"})
                if (value.contains(key))
                    fail("'mesh." + std::string(key) + "' applies to procedural meshes only" +
                         overrideNote("mesh." + std::string(key)));
            source.file = readPath(value["file"], "mesh.file");
            checkMeshExtension(source.file, "mesh.file");
            if (value.contains("scalar")) {
                source.scalar = readString(value["scalar"], "mesh.scalar");
                if (source.scalar.empty())
                    failValue("mesh.scalar", "a non-empty array name", value["scalar"]);
            }
            return source;
        }
        if (value.contains("scalar"))
            fail("'mesh.scalar' applies to 'mesh.file' only" + overrideNote("mesh.scalar"));
        source.procedural = readString(value["procedural"], "mesh.procedural");
        if (source.procedural != "box" && source.procedural != "graded")
            failValue("mesh.procedural", "\"box\" or \"graded\"", value["procedural"]);
        // 128^3 cubes are 12.6 million tetrahedra, about 1 GB of mesh and device buffers.
        if (value.contains("cells"))
            source.proceduralCells = readInteger(value["cells"], "mesh.cells", 1, 128);
        if (value.contains("volume_ratio")) {
            if (source.procedural != "graded")
                fail("'mesh.volume_ratio' applies to \"graded\" meshes only" + overrideNote("mesh.volume_ratio"));
            source.volumeRatio = readNumber(value["volume_ratio"], "mesh.volume_ratio", {1.0, 1e9});
        }
        return source;
    }

    void checkMeshExtension(const std::filesystem::path &file, const std::string &key) const {
        const std::string extension = file.extension().string();
        if (extension != ".vtu" && extension != ".vtk")
            fail("'" + key + "' must be a .vtu or legacy .vtk unstructured grid, got \"" + file.filename().string() +
                 "\"" + overrideNote(key));
    }

    void readPbvr(const json &value, PbvrSettings &settings) const {
        requireObject(value, "pbvr");
        checkKeys(value, "pbvr", {"p_max", "subpixel_level", "repetitions", "generation", "regrouping", "chunk_size",
                                  "depth_weighting", "seed", "density", "classification"});
        // 1e12 particles per repetition: hours on a GPU, and still far from the 2^53 a double counts exactly.
        if (value.contains("p_max"))
            settings.particleBudget = readNumber(value["p_max"], "pbvr.p_max", {0.0, 1e12});
        // l = 16 is 256 subpixels of 8 bytes per pixel: 2 KiB, so 512 MiB at 512 x 512.
        if (value.contains("subpixel_level"))
            settings.subpixelLevel = readInteger(value["subpixel_level"], "pbvr.subpixel_level", 1, 16);
        if (value.contains("repetitions"))
            settings.repetitions = readInteger(value["repetitions"], "pbvr.repetitions", 1, 100000);
        if (value.contains("generation")) {
            const std::string generation = readString(value["generation"], "pbvr.generation");
            if (generation == "rejection")
                settings.generation = PbvrGeneration::Rejection;
            else if (generation == "transformed")
                settings.generation = PbvrGeneration::Transformed;
            else
                failValue("pbvr.generation", "\"rejection\" or \"transformed\"", value["generation"]);
        }
        if (value.contains("regrouping")) {
            const std::string regrouping = readString(value["regrouping"], "pbvr.regrouping");
            if (regrouping == "off")
                settings.regrouping = PbvrRegrouping::Off;
            else if (regrouping == "chunks")
                settings.regrouping = PbvrRegrouping::Chunks;
            else if (regrouping == "flat")
                settings.regrouping = PbvrRegrouping::Flat;
            else
                failValue("pbvr.regrouping", "\"off\", \"chunks\" or \"flat\"", value["regrouping"]);
        }
        if (value.contains("chunk_size"))
            settings.chunkParticles =
                uint32_t(readInteger(value["chunk_size"], "pbvr.chunk_size", 1, std::numeric_limits<int>::max()));
        if (value.contains("depth_weighting"))
            settings.depthWeighting = readBool(value["depth_weighting"], "pbvr.depth_weighting");
        if (value.contains("seed")) {
            const json &seed = value["seed"];
            // 2^53: the largest integer a JSON number (a double) holds exactly.
            if (!seed.is_number() || !std::isfinite(seed.get<double>()) || seed.get<double>() < 0.0 ||
                seed.get<double>() != std::floor(seed.get<double>()) || seed.get<double>() > 9007199254740992.0)
                failValue("pbvr.seed", "an integer in [0, 2^53]", seed);
            settings.seed = seed.is_number_unsigned() ? seed.get<uint64_t>() : uint64_t(seed.get<double>());
        }
        if (value.contains("density")) {
            const std::string density = readString(value["density"], "pbvr.density");
            if (density == "budget")
                settings.density = PbvrDensity::Budget;
            else if (density == "calibrated")
                settings.density = PbvrDensity::Calibrated;
            else
                failValue("pbvr.density", "\"budget\" or \"calibrated\"", value["density"]);
        }
        if (value.contains("classification")) {
            const std::string classification = readString(value["classification"], "pbvr.classification");
            if (classification == "post")
                settings.classification = PbvrClassification::Post;
            else if (classification == "pre")
                settings.classification = PbvrClassification::Pre;
            else if (classification == "late")
                settings.classification = PbvrClassification::Late;
            else
                failValue("pbvr.classification", "\"pre\", \"post\" or \"late\"", value["classification"]);
        }
    }

    RawLayout readRawLayout(const json &value) const {
        requireObject(value, "volume.raw");
        checkKeys(value, "volume.raw", {"size", "type", "spacing", "origin", "endian", "header_bytes"});
        RawLayout layout;
        if (!value.contains("size"))
            fail("missing required key 'volume.raw.size'" + overrideNote("volume.raw"));
        const json &size = value["size"];
        if (!size.is_array() || size.size() != 3)
            failValue("volume.raw.size", "an array of 3 integers >= 1", size);
        double voxels = 1.0;
        for (int i = 0; i < 3; ++i) {
            layout.dims[size_t(i)] = readInteger(size[size_t(i)], "volume.raw.size", 1, std::numeric_limits<int>::max());
            voxels *= layout.dims[size_t(i)];
        }
        // The same bound readVolume applies: beyond it the device buffers and size_t products overflow.
        if (voxels > 2147483648.0)
            failValue("volume.raw.size", "at most 2^31 voxels in all", size);

        if (!value.contains("type"))
            fail("missing required key 'volume.raw.type'" + overrideNote("volume.raw"));
        static const std::map<std::string, ScalarType> types = {
            {"uint8", ScalarType::UInt8},   {"int8", ScalarType::Int8},       {"uint16", ScalarType::UInt16},
            {"int16", ScalarType::Int16},   {"uint32", ScalarType::UInt32},   {"int32", ScalarType::Int32},
            {"float32", ScalarType::Float32}, {"float64", ScalarType::Float64},
        };
        const std::string typeName = readString(value["type"], "volume.raw.type");
        const auto type = types.find(typeName);
        if (type == types.end())
            failValue("volume.raw.type", "uint8, int8, uint16, int16, uint32, int32, float32 or float64",
                      value["type"]);
        layout.type = type->second;

        if (value.contains("spacing"))
            layout.spacing = readVector3(value["spacing"], "volume.raw.spacing", {0.0, infinity, true});
        if (value.contains("origin"))
            layout.origin = readVector3(value["origin"], "volume.raw.origin");
        if (value.contains("endian")) {
            const std::string endian = readString(value["endian"], "volume.raw.endian");
            if (endian != "little" && endian != "big")
                failValue("volume.raw.endian", "\"little\" or \"big\"", value["endian"]);
            layout.bigEndian = endian == "big";
        }
        if (value.contains("header_bytes")) {
            const json &header = value["header_bytes"];
            // 2^53: the largest count a JSON number (a double) holds exactly.
            if (!header.is_number() || !std::isfinite(header.get<double>()) || header.get<double>() < 0.0 ||
                header.get<double>() != std::floor(header.get<double>()) || header.get<double>() > 9007199254740992.0)
                failValue("volume.raw.header_bytes", "an integer >= 0", header);
            layout.headerBytes = size_t(header.get<double>());
        }
        return layout;
    }

    Camera readCamera(const json &value) const {
        requireObject(value, "camera");
        checkKeys(value, "camera", {"eye", "target", "up", "fov_y"});
        Camera camera;
        if (value.contains("eye"))
            camera.eye = readVector3(value["eye"], "camera.eye");
        if (value.contains("target"))
            camera.target = readVector3(value["target"], "camera.target");
        if (value.contains("up"))
            camera.up = readVector3(value["up"], "camera.up");
        if (value.contains("fov_y"))
            camera.fovYDegrees = readNumber(value["fov_y"], "camera.fov_y", {0.0, 180.0, true, true});
        return camera;
    }

    glm::dvec4 readBackground(const json &value) const {
        const std::string expected = "an array of 4 numbers [r, g, b, a] in [0, 1]";
        if (!value.is_array() || value.size() != 4)
            failValue("background", expected, value);
        glm::dvec4 background;
        for (int i = 0; i < 4; ++i) {
            const json &component = value[size_t(i)];
            if (!component.is_number() || !(component.get<double>() >= 0.0 && component.get<double>() <= 1.0))
                failValue("background", expected, value);
            background[i] = component.get<double>();
        }
        return background;
    }

    Shading readShading(const json &value) const {
        Shading shading;
        if (value.is_boolean()) {
            shading.enabled = value.get<bool>();
            return shading;
        }
        if (!value.is_object())
            failValue("shading", "true, false or an object", value);
        checkKeys(value, "shading", {"enabled", "ambient", "diffuse", "specular", "shininess"});
        if (value.contains("enabled"))
            shading.enabled = readBool(value["enabled"], "shading.enabled");
        if (value.contains("ambient"))
            shading.ambient = readNumber(value["ambient"], "shading.ambient", {0.0, 10.0});
        if (value.contains("diffuse"))
            shading.diffuse = readNumber(value["diffuse"], "shading.diffuse", {0.0, 10.0});
        if (value.contains("specular"))
            shading.specular = readNumber(value["specular"], "shading.specular", {0.0, 10.0});
        if (value.contains("shininess"))
            shading.shininess = readNumber(value["shininess"], "shading.shininess", {0.0, 10000.0});
        return shading;
    }

    std::vector<DirectionalLight> readLights(const json &value) const {
        if (!value.is_array())
            failValue("lights", "an array of light objects", value);
        std::vector<DirectionalLight> lights;
        for (size_t i = 0; i < value.size(); ++i) {
            const std::string key = "lights." + std::to_string(i);
            const json &entry = value[i];
            requireObject(entry, key);
            checkKeys(entry, key, {"direction", "color", "intensity"});
            DirectionalLight light;
            if (entry.contains("direction")) {
                const glm::dvec3 direction = readVector3(entry["direction"], key + ".direction");
                const double length = glm::length(direction);
                if (!(length > 0.0) || !std::isfinite(length))
                    failValue(key + ".direction", "a non-zero direction", entry["direction"]);
                light.direction = direction / length;
            }
            if (entry.contains("color"))
                light.color = readVector3(entry["color"], key + ".color", {0.0, 1.0});
            if (entry.contains("intensity"))
                light.intensity = readNumber(entry["intensity"], key + ".intensity", {0.0, 1000.0});
            lights.push_back(light);
        }
        return lights;
    }
};

/// Applies one "key=value" override to the document, recording which key it set.
void applyOverride(json &document, const std::string &text, const std::string &origin,
                   std::map<std::string, std::string> &overriddenBy) {
    struct OverrideFailure {
        const std::string &origin;
        const std::string &text;
        [[noreturn]] void operator()(const std::string &what) const {
            throw InputError(origin + ": override '" + text + "': " + what);
        }
    };
    const OverrideFailure failOverride{origin, text};
    const size_t equals = text.find('=');
    if (equals == std::string::npos)
        failOverride("expected key=value");
    const std::string key = text.substr(0, equals);
    const std::string valueText = text.substr(equals + 1);

    std::vector<std::string> segments;
    for (size_t start = 0;;) {
        const size_t dot = key.find('.', start);
        segments.push_back(key.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
        if (dot == std::string::npos)
            break;
        start = dot + 1;
    }
    std::string pattern;
    for (const std::string &segment : segments) {
        if (segment.empty() || segment == "#")
            failOverride("malformed key '" + key + "'");
        pattern += (pattern.empty() ? "" : ".") + (isIndex(segment) ? std::string("#") : segment);
    }
    if (!knownKeys().contains(pattern))
        failOverride("unknown key '" + key + "'");

    json value;
    try {
        value = json::parse(valueText);
    } catch (const json::exception &) {
        value = valueText;  // packages=rays: a bare word is meant as a string
    }

    if (!document.is_object())
        failOverride("the scene is not a JSON object");
    json *node = &document;
    std::string path;
    for (size_t i = 0; i < segments.size(); ++i) {
        const std::string &segment = segments[i];
        const bool last = i + 1 == segments.size();
        json *child = nullptr;
        if (node->is_array()) {
            const size_t index = std::stoul(segment);
            if (index > node->size())
                failOverride("'" + path + "' has " + std::to_string(node->size()) + " entries, so index " + segment +
                             " is out of range");
            if (index == node->size())
                node->push_back(json::object());
            child = &(*node)[index];
        } else if (node->is_object()) {
            child = &(*node)[segment];
        } else {
            failOverride("'" + path + "' is not an object in the scene");
        }
        path += (path.empty() ? "" : ".") + segment;
        if (last) {
            *child = value;
            break;
        }
        // Shorthand forms become their object form so that a key inside them can be set.
        if (path == "shading" && child->is_boolean())
            *child = json{{"enabled", child->get<bool>()}};
        if ((path == "volume" || path == "mesh") && child->is_string())
            *child = json{{"file", child->get<std::string>()}};
        if (child->is_null())
            *child = isIndex(segments[i + 1]) ? json::array() : json::object();
        node = child;
    }

    // A new source replaces the old one rather than conflicting with it.
    if (key == "volume.procedural" && document["volume"].is_object()) {
        document["volume"].erase("file");
        document["volume"].erase("raw");
    } else if (key == "volume.file" && document["volume"].is_object()) {
        document["volume"].erase("procedural");
        document["volume"].erase("size");
    } else if (key == "mesh.procedural" && document["mesh"].is_object()) {
        document["mesh"].erase("file");
        document["mesh"].erase("scalar");
    } else if (key == "mesh.file" && document["mesh"].is_object()) {
        document["mesh"].erase("procedural");
        document["mesh"].erase("cells");
        document["mesh"].erase("volume_ratio");
    }
    overriddenBy[key] = text;
}

}  // namespace

Scene parseScene(const std::string &text, const std::filesystem::path &origin,
                 const std::vector<std::string> &overrides) {
    json document;
    try {
        document = json::parse(text);
    } catch (const json::exception &error) {
        throw InputError(origin.string() + ": invalid JSON: " + error.what());
    }
    std::map<std::string, std::string> overriddenBy;
    for (const std::string &override : overrides)
        applyOverride(document, override, origin.string(), overriddenBy);
    Scene scene = SceneReader(origin, std::move(overriddenBy)).read(document);
    // Which keys the user gave: tuned per-device values fill in only the others.
    std::function<void(const json &, const std::string &)> collect = [&](const json &value, const std::string &path) {
        if (!value.is_object()) return;
        for (const auto &[key, child] : value.items()) {
            const std::string dotted = path.empty() ? key : path + "." + key;
            scene.givenKeys.insert(dotted);
            collect(child, dotted);
        }
    };
    collect(document, "");
    return scene;
}

Scene loadScene(const std::filesystem::path &file, const std::vector<std::string> &overrides) {
    std::ifstream stream(file, std::ios::binary);
    if (!stream)
        throw InputError(file.string() + ": cannot open scene file");
    std::ostringstream text;
    text << stream.rdbuf();
    if (stream.bad())
        throw InputError(file.string() + ": cannot read scene file");
    return parseScene(text.str(), file, overrides);
}

RaycastSettings raycastSettingsFromScene(const Scene &scene) {
    RaycastSettings settings;
    settings.camera = scene.camera;
    settings.width = scene.width;
    settings.height = scene.height;
    settings.background = scene.background;
    settings.stepVoxels = scene.stepVoxels;
    settings.earlyTermination = scene.earlyTermination;
    settings.shading = scene.shading;
    settings.lights = scene.lights;
    settings.layout = scene.packages;
    settings.tileSize = scene.tileSize;
    return settings;
}

GlobalIlluminationSettings globalIlluminationSettingsFromScene(const Scene &scene) {
    GlobalIlluminationSettings global;
    global.method = scene.method;
    global.pixelsPerPackage = scene.pixelsPerPackage;
    global.scattering = scene.scattering;
    global.fragmentsPerArray = scene.mergeFragments;
    global.samplesPerBin = scene.shadowSamplesPerBin;
    return global;
}

Volume loadSceneVolume(const Scene &scene) {
    const VolumeSource &source = scene.volume;
    if (source.procedural.empty())
        return source.raw ? readRawVolume(source.file, *source.raw) : readVolume(source.file);

    // Procedural volumes share Marschner-Lobb's frame, n^3 samples on [-1, 1]^3, so one camera
    // and one [0, 1] transfer function fit them all.
    const int n = source.proceduralSize;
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
