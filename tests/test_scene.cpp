// Scene files: every key, the errors for unknown keys, bad types and ranges, "--set" overrides,
// and relative paths.

#include "host/core/input_error.h"
#include "host/scene/scene.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

using namespace tierflow;
namespace fs = std::filesystem;

namespace {

fs::path dataDir() {
    if (const char *fromEnvironment = std::getenv("TIERFLOW_DATA"))
        return fromEnvironment;
    return fs::path(__FILE__).parent_path().parent_path() / "data";
}

// Scenes parsed from text pretend to live here, so relative paths have a known base.
const fs::path sceneFile = "/scenes/demo/test-scene.json";

const char *minimalScene = R"({"volume": "head.vti", "transfer_function": "head-tf.json"})";

/// Expects the scene (with overrides) to fail with a one-line InputError naming the scene file
/// and containing every fragment.
void requireRejected(const std::string &json, std::initializer_list<std::string> fragments,
                     const std::vector<std::string> &overrides = {}) {
    try {
        parseScene(json, sceneFile, overrides);
        FAIL("accepted a bad scene: " << json);
    } catch (const InputError &error) {
        const std::string message = error.what();
        CAPTURE(message);
        CHECK(message.find(sceneFile.string()) != std::string::npos);
        CHECK(message.find('\n') == std::string::npos);
        for (const std::string &fragment : fragments) {
            CAPTURE(fragment);
            CHECK(message.find(fragment) != std::string::npos);
        }
    }
}

/// A scene with one key replaced: `{"volume": ..., "transfer_function": ..., key: value}`.
std::string withKey(const std::string &key, const std::string &value) {
    return R"({"volume": "head.vti", "transfer_function": "head-tf.json", ")" + key + "\": " + value + "}";
}

/// A fresh folder per test case, removed afterwards.
struct ScratchFolder {
    fs::path path;
    explicit ScratchFolder(const std::string &name)
        : path(fs::temp_directory_path() / ("tierflow-test-scene-" + name + "-" + std::to_string(::getpid()))) {
        fs::remove_all(path);
        fs::create_directories(path);
    }
    ~ScratchFolder() {
        std::error_code ignored;
        fs::remove_all(path, ignored);
    }
};

}  // namespace

TEST_CASE("every key is parsed" * doctest::timeout(30)) {
    const Scene scene = parseScene(R"({
        "$comment": "all keys",
        "volume": {"file": "volumes/ct.raw",
                   "raw": {"size": [30, 20, 10], "type": "int16", "spacing": [0.5, 0.5, 2],
                           "origin": [-1, 2, 3.5], "endian": "big", "header_bytes": 128}},
        "transfer_function": "../tf/ct.json",
        "opacity_unit_distance": 2.5,
        "camera": {"eye": [1, 2, 3], "target": [4, 5, 7], "up": [0, 0, 1], "fov_y": 42},
        "image": {"width": 320, "height": 200},
        "background": [0.1, 0.2, 0.3, 0.4],
        "step": 0.25,
        "early_termination": 0.95,
        "shading": {"enabled": false, "ambient": 0.1, "diffuse": 0.6, "specular": 0.5, "shininess": 8},
        "lights": [{"direction": [0, 0, -2], "color": [1, 0.5, 0.25], "intensity": 2},
                   {"direction": [3, 4, 0]}],
        "illumination": "local",
        "packages": "rays",
        "tile_size": 16
    })",
                                   sceneFile);
    CHECK(scene.file == sceneFile);
    CHECK(scene.volume.file == fs::path("/scenes/demo/volumes/ct.raw"));
    REQUIRE(scene.volume.raw.has_value());
    const RawLayout &raw = *scene.volume.raw;
    CHECK(raw.dims == std::array<int, 3>{30, 20, 10});
    CHECK(raw.type == ScalarType::Int16);
    CHECK(raw.spacing == glm::dvec3(0.5, 0.5, 2.0));
    CHECK(raw.origin == glm::dvec3(-1.0, 2.0, 3.5));
    CHECK(raw.bigEndian);
    CHECK(raw.headerBytes == 128);
    CHECK(scene.volume.procedural.empty());
    CHECK(scene.transferFunctionFile == fs::path("/scenes/tf/ct.json"));
    REQUIRE(scene.opacityUnitDistance.has_value());
    CHECK(*scene.opacityUnitDistance == 2.5);
    CHECK(scene.raycast.camera.eye == glm::dvec3(1, 2, 3));
    CHECK(scene.raycast.camera.target == glm::dvec3(4, 5, 7));
    CHECK(scene.raycast.camera.up == glm::dvec3(0, 0, 1));
    CHECK(scene.raycast.camera.fovYDegrees == 42.0);
    CHECK(scene.raycast.width == 320);
    CHECK(scene.raycast.height == 200);
    CHECK(scene.raycast.background == glm::dvec4(0.1, 0.2, 0.3, 0.4));
    CHECK(scene.raycast.stepVoxels == 0.25);
    CHECK(scene.raycast.earlyTermination == 0.95);
    CHECK_FALSE(scene.raycast.shading.enabled);
    CHECK(scene.raycast.shading.ambient == 0.1);
    CHECK(scene.raycast.shading.diffuse == 0.6);
    CHECK(scene.raycast.shading.specular == 0.5);
    CHECK(scene.raycast.shading.shininess == 8.0);
    REQUIRE(scene.raycast.lights.size() == 2);
    CHECK(scene.raycast.lights[0].direction == glm::dvec3(0, 0, -1));  // normalised
    CHECK(scene.raycast.lights[0].color == glm::dvec3(1, 0.5, 0.25));
    CHECK(scene.raycast.lights[0].intensity == 2.0);
    CHECK(scene.raycast.lights[1].direction.x == doctest::Approx(0.6));
    CHECK(scene.raycast.lights[1].direction.y == doctest::Approx(0.8));
    CHECK(scene.raycast.lights[1].color == glm::dvec3(1.0));  // default
    CHECK(scene.raycast.lights[1].intensity == 1.0);
    CHECK(!scene.globalIllumination);
    CHECK(scene.raycast.layout == PackageLayout::Rays);
    CHECK(scene.raycast.tileSize == 16);
}

TEST_CASE("absent keys take the documented defaults" * doctest::timeout(30)) {
    const Scene scene = parseScene(minimalScene, sceneFile);
    const Scene defaults;
    const Camera defaultCamera;
    CHECK(scene.volume.file == fs::path("/scenes/demo/head.vti"));
    CHECK_FALSE(scene.volume.raw.has_value());
    CHECK_FALSE(scene.opacityUnitDistance.has_value());
    CHECK(scene.raycast.camera.eye == defaultCamera.eye);
    CHECK(scene.raycast.camera.fovYDegrees == defaultCamera.fovYDegrees);
    CHECK(scene.raycast.width == defaults.raycast.width);
    CHECK(scene.raycast.height == defaults.raycast.height);
    CHECK(scene.raycast.background == defaults.raycast.background);
    CHECK(scene.raycast.stepVoxels == defaults.raycast.stepVoxels);
    CHECK(scene.raycast.earlyTermination == defaults.raycast.earlyTermination);
    CHECK(scene.raycast.shading.enabled == defaults.raycast.shading.enabled);
    CHECK(scene.raycast.shading.specular == defaults.raycast.shading.specular);
    CHECK(scene.raycast.lights.empty());
    CHECK(!scene.globalIllumination);
    CHECK(scene.raycast.layout == PackageLayout::Tiles);
    CHECK(scene.raycast.tileSize == defaults.raycast.tileSize);
    CHECK(to_string(PackageLayout::Tiles) == "tiles");
    CHECK(to_string(PackageLayout::Rays) == "rays");
}

TEST_CASE("volume sources: a path, a raw file, a generator" * doctest::timeout(30)) {
    SUBCASE("procedural, with and without a size") {
        Scene scene = parseScene(withKey("volume", R"({"procedural": "sphere", "size": 17})"), sceneFile);
        CHECK(scene.volume.procedural == "sphere");
        CHECK(scene.volume.proceduralSize == 17);
        CHECK(scene.volume.file.empty());
        scene = parseScene(withKey("volume", R"({"procedural": "marschner-lobb"})"), sceneFile);
        CHECK(scene.volume.proceduralSize == 64);
    }
    SUBCASE("a raw layout's optional keys default") {
        const Scene scene =
            parseScene(withKey("volume", R"({"file": "a.raw", "raw": {"size": [4, 5, 6], "type": "float32"}})"),
                       sceneFile);
        REQUIRE(scene.volume.raw.has_value());
        CHECK(scene.volume.raw->spacing == glm::dvec3(1.0));
        CHECK(scene.volume.raw->origin == glm::dvec3(0.0));
        CHECK_FALSE(scene.volume.raw->bigEndian);
        CHECK(scene.volume.raw->headerBytes == 0);
        CHECK(scene.volume.raw->type == ScalarType::Float32);
    }
    SUBCASE("every raw type name") {
        const std::pair<const char *, ScalarType> types[] = {
            {"uint8", ScalarType::UInt8},   {"int8", ScalarType::Int8},       {"uint16", ScalarType::UInt16},
            {"int16", ScalarType::Int16},   {"uint32", ScalarType::UInt32},   {"int32", ScalarType::Int32},
            {"float32", ScalarType::Float32}, {"float64", ScalarType::Float64}};
        for (const auto &[name, type] : types) {
            CAPTURE(name);
            const Scene scene = parseScene(
                withKey("volume", std::string(R"({"file": "a.raw", "raw": {"size": [1, 1, 1], "type": ")") + name +
                                      "\"}}"),
                sceneFile);
            CHECK(scene.volume.raw->type == type);
        }
    }
    SUBCASE("bad sources") {
        requireRejected(withKey("volume", R"({"file": "a.vti", "procedural": "sphere"})"), {"exactly one"});
        requireRejected(withKey("volume", R"({})"), {"exactly one"});
        requireRejected(withKey("volume", R"({"procedural": "torus"})"), {"'volume.procedural'", "torus"});
        requireRejected(withKey("volume", R"({"procedural": "sphere", "size": 1})"), {"'volume.size'"});
        requireRejected(withKey("volume", R"({"procedural": "sphere", "size": 8.5})"), {"'volume.size'"});
        requireRejected(withKey("volume", R"({"file": "a.vti", "size": 8})"), {"'volume.size'"});
        requireRejected(withKey("volume", R"("head.raw")"), {"'volume'", ".raw"});
        requireRejected(withKey("volume", R"({"file": "head.raw"})"), {"'volume.raw'"});
        requireRejected(withKey("volume", R"({"file": ""})"), {"'volume.file'"});
        requireRejected(withKey("volume", "17"), {"'volume'"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"type": "uint8"}})"), {"'volume.raw.size'"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 1, 1]}})"),
                        {"'volume.raw.type'"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 0, 1], "type": "uint8"}})"),
                        {"'volume.raw.size'"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 1], "type": "uint8"}})"),
                        {"'volume.raw.size'"});
        requireRejected(
            withKey("volume", R"({"file": "a.raw", "raw": {"size": [65536, 65536, 2], "type": "uint8"}})"),
            {"'volume.raw.size'", "2^31"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 1, 1], "type": "half"}})"),
                        {"'volume.raw.type'", "half"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 1, 1], "type": "uint8",
                                                                   "spacing": [1, 0, 1]}})"),
                        {"'volume.raw.spacing'"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 1, 1], "type": "uint8",
                                                                   "endian": "middle"}})"),
                        {"'volume.raw.endian'"});
        requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 1, 1], "type": "uint8",
                                                                   "header_bytes": -4}})"),
                        {"'volume.raw.header_bytes'"});
        requireRejected(withKey("volume", R"({"procedural": "sphere", "raw": {"size": [1, 1, 1], "type": "uint8"}})"),
                        {"'volume.raw'"});
    }
}

TEST_CASE("unknown keys are errors naming the dotted key and the file" * doctest::timeout(30)) {
    requireRejected(withKey("colour", "[1, 0, 0]"), {"unknown key 'colour'"});
    requireRejected(withKey("camera", R"({"eyes": [0, 0, 4]})"), {"unknown key 'camera.eyes'"});
    requireRejected(withKey("image", R"({"width": 8, "depth": 8})"), {"unknown key 'image.depth'"});
    requireRejected(withKey("shading", R"({"specularity": 1})"), {"unknown key 'shading.specularity'"});
    requireRejected(withKey("lights", R"([{"direction": [0, 0, 1]}, {"dir": [0, 0, 1]}])"),
                    {"unknown key 'lights.1.dir'"});
    requireRejected(withKey("volume", R"({"file": "a.raw", "raw": {"size": [1, 1, 1], "type": "uint8", "sizes": 1}})"),
                    {"unknown key 'volume.raw.sizes'"});
    // "$comment" is for the top level only.
    requireRejected(withKey("camera", R"({"$comment": "why"})"), {"unknown key 'camera.$comment'"});
    // The exact text promised to users.
    CHECK_THROWS_WITH_AS(parseScene(withKey("camera", R"({"eyes": [0, 0, 4]})"), sceneFile),
                         doctest::Contains((sceneFile.string() + ": unknown key 'camera.eyes'").c_str()), InputError);
}

TEST_CASE("wrong types and out-of-range values name the key and the file" * doctest::timeout(30)) {
    requireRejected(withKey("step", R"("fast")"), {"'step'", "\"fast\""});
    requireRejected(withKey("step", "0"), {"'step'"});
    requireRejected(withKey("step", "0.0009"), {"'step'"});
    requireRejected(withKey("step", "101"), {"'step'"});
    requireRejected(withKey("step", "1e999"), {"invalid JSON", "1e999"});  // nlohmann refuses overflow
    requireRejected(minimalScene, {"'step'", "\"1e999\""}, {"step=1e999"});  // so the override is a string
    requireRejected(withKey("step", "true"), {"'step'"});
    requireRejected(withKey("early_termination", "0"), {"'early_termination'"});
    requireRejected(withKey("early_termination", "1.01"), {"'early_termination'"});
    requireRejected(withKey("opacity_unit_distance", "0"), {"'opacity_unit_distance'"});
    requireRejected(withKey("opacity_unit_distance", "-2"), {"'opacity_unit_distance'"});
    requireRejected(withKey("camera", R"({"eye": [0, 0]})"), {"'camera.eye'"});
    requireRejected(withKey("camera", R"({"eye": [0, 0, "4"]})"), {"'camera.eye'"});
    requireRejected(withKey("camera", R"({"target": "origin"})"), {"'camera.target'"});
    requireRejected(withKey("camera", R"({"fov_y": 180})"), {"'camera.fov_y'"});
    requireRejected(withKey("camera", R"({"fov_y": 0})"), {"'camera.fov_y'"});
    requireRejected(withKey("camera", "[0, 0, 4]"), {"'camera'"});
    requireRejected(withKey("image", R"({"width": 0})"), {"'image.width'"});
    requireRejected(withKey("image", R"({"width": 16385})"), {"'image.width'"});
    requireRejected(withKey("image", R"({"height": 12.5})"), {"'image.height'"});
    requireRejected(withKey("image", R"({"height": "tall"})"), {"'image.height'"});
    requireRejected(withKey("background", "[0, 0, 0]"), {"'background'"});
    requireRejected(withKey("background", "[0, 0, 1.5, 1]"), {"'background'"});
    requireRejected(withKey("background", "[0, 0, -0.1, 1]"), {"'background'"});
    requireRejected(withKey("shading", R"("yes")"), {"'shading'"});
    requireRejected(withKey("shading", R"({"enabled": 1})"), {"'shading.enabled'"});
    requireRejected(withKey("shading", R"({"specular": -1})"), {"'shading.specular'"});
    requireRejected(withKey("shading", R"({"shininess": 1e6})"), {"'shading.shininess'"});
    requireRejected(withKey("lights", R"({"direction": [0, 0, 1]})"), {"'lights'"});
    requireRejected(withKey("lights", R"([{"direction": [0, 0, 0]}])"), {"'lights.0.direction'", "non-zero"});
    requireRejected(withKey("lights", R"([{}, {"color": [1, 2, 1]}])"), {"'lights.1.color'"});
    requireRejected(withKey("lights", R"([{"intensity": -1}])"), {"'lights.0.intensity'"});
    requireRejected(withKey("lights", R"([3])"), {"'lights.0'"});
    requireRejected(withKey("illumination", R"("radiosity")"), {"'illumination'"});
    requireRejected(withKey("packages", R"("pixels")"), {"'packages'", "pixels"});
    requireRejected(withKey("method", R"("photon")"), {"'method'", "photon"});
    requireRejected(withKey("method", "1"), {"'method'"});
    requireRejected(withKey("pixels_per_package", "0"), {"'pixels_per_package'"});
    requireRejected(withKey("pixels_per_package", "2.5"), {"'pixels_per_package'"});
    requireRejected(withKey("scattering", "1.5"), {"'scattering'"});
    requireRejected(withKey("scattering", "-0.1"), {"'scattering'"});
    requireRejected(withKey("tile_size", "0"), {"'tile_size'"});
    requireRejected(withKey("tile_size", "33"), {"'tile_size'"});
    requireRejected(withKey("transfer_function", "42"), {"'transfer_function'"});
}

TEST_CASE("global illumination keys" * doctest::timeout(30)) {
    Scene scene = parseScene(withKey("illumination", R"("global")"), sceneFile);
    CHECK(scene.globalIllumination);
    CHECK(scene.global.method == IlluminationMethod::Packages);
    CHECK(scene.global.pixelsPerPackage == 8);
    CHECK(scene.global.scattering == 0.0);
    scene = parseScene(withKey("illumination", R"("global")"), sceneFile,
                       {"method=sweep", "pixels_per_package=32", "scattering=0.25"});
    CHECK(scene.global.method == IlluminationMethod::Sweep);
    CHECK(scene.global.pixelsPerPackage == 32);
    CHECK(scene.global.scattering == 0.25);
    CHECK(to_string(IlluminationMethod::Sweep) == "sweep");
    CHECK(to_string(IlluminationMethod::Packages) == "packages");
}

TEST_CASE("structural errors name the file" * doctest::timeout(30)) {
    requireRejected(R"({"transfer_function": "tf.json"})", {"'volume'"});
    requireRejected(R"({"volume": "v.vti"})", {"'transfer_function'"});
    requireRejected(R"({"volume": "v.vti", "transfer_function": "tf.json",})", {"invalid JSON"});
    requireRejected(R"([1, 2])", {"JSON object"});
    requireRejected("", {"invalid JSON"});
    // A camera that cannot form a view plane.
    requireRejected(withKey("camera", R"({"eye": [1, 1, 1], "target": [1, 1, 1]})"), {"camera.eye"});
    requireRejected(withKey("camera", R"({"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 0, 1]})"),
                    {"camera.up"});
}

TEST_CASE("overrides edit the scene before validation" * doctest::timeout(30)) {
    const std::string scene = withKey("shading", "true");
    SUBCASE("values are JSON, or strings when they are not") {
        const Scene result =
            parseScene(scene, sceneFile,
                       {"camera.eye=[0,0,4]", "step=0.25", "packages=rays", "image.width=64", "camera.fov_y=60",
                        "background=[1,1,1,1]", "opacity_unit_distance=0.5", "illumination=local", "tile_size=4"});
        CHECK(result.raycast.camera.eye == glm::dvec3(0, 0, 4));
        CHECK(result.raycast.stepVoxels == 0.25);
        CHECK(result.raycast.layout == PackageLayout::Rays);
        CHECK(result.raycast.width == 64);
        CHECK(result.raycast.height == 512);
        CHECK(result.raycast.camera.fovYDegrees == 60.0);
        CHECK(result.raycast.background == glm::dvec4(1.0));
        CHECK(*result.opacityUnitDistance == 0.5);
        CHECK(result.raycast.tileSize == 4);
    }
    SUBCASE("a key inside a shorthand turns it into its object form") {
        const Scene result = parseScene(scene, sceneFile, {"shading.specular=0"});
        CHECK(result.raycast.shading.enabled);
        CHECK(result.raycast.shading.specular == 0.0);
        CHECK(result.raycast.shading.diffuse == Shading{}.diffuse);
        CHECK_FALSE(parseScene(scene, sceneFile, {"shading=false"}).raycast.shading.enabled);
    }
    SUBCASE("later overrides win") {
        CHECK(parseScene(scene, sceneFile, {"step=2", "step=3"}).raycast.stepVoxels == 3.0);
    }
    SUBCASE("lights by index, appending at the end") {
        const Scene result =
            parseScene(scene, sceneFile, {"lights.0.intensity=2", "lights.1.direction=[1,0,0]", "lights.0.color=[0,1,0]"});
        REQUIRE(result.raycast.lights.size() == 2);
        CHECK(result.raycast.lights[0].intensity == 2.0);
        CHECK(result.raycast.lights[0].color == glm::dvec3(0, 1, 0));
        CHECK(result.raycast.lights[1].direction == glm::dvec3(1, 0, 0));
        requireRejected(scene, {"override 'lights.3.intensity=1'", "out of range"}, {"lights.3.intensity=1"});
    }
    SUBCASE("a new volume source replaces the old one") {
        Scene result = parseScene(scene, sceneFile, {"volume.procedural=box", "volume.size=12"});
        CHECK(result.volume.procedural == "box");
        CHECK(result.volume.proceduralSize == 12);
        CHECK(result.volume.file.empty());
        result = parseScene(withKey("volume", R"({"procedural": "sphere"})"), sceneFile, {"volume.file=/data/a.vti"});
        CHECK(result.volume.procedural.empty());
        CHECK(result.volume.file == fs::path("/data/a.vti"));
        result = parseScene(scene, sceneFile, {"volume.raw.size=[2,3,4]", "volume.raw.type=uint16", "volume.file=/d/x.raw"});
        REQUIRE(result.volume.raw.has_value());
        CHECK(result.volume.raw->dims == std::array<int, 3>{2, 3, 4});
    }
    SUBCASE("bad overrides name the override") {
        requireRejected(scene, {"override 'step'", "key=value"}, {"step"});
        requireRejected(scene, {"override 'camera.eyes=[0,0,4]'", "unknown key 'camera.eyes'"}, {"camera.eyes=[0,0,4]"});
        requireRejected(scene, {"override 'colour=red'", "unknown key 'colour'"}, {"colour=red"});
        requireRejected(scene, {"override '=3'"}, {"=3"});
        requireRejected(scene, {"override 'camera..eye=1'"}, {"camera..eye=1"});
        requireRejected(scene, {"override 'camera.eye.x=1'", "unknown key"}, {"camera.eye.x=1"});
        requireRejected(scene, {"override 'lights.#.intensity=1'"}, {"lights.#.intensity=1"});
        requireRejected(withKey("camera", "5"), {"override 'camera.fov_y=10'", "'camera'"}, {"camera.fov_y=10"});
    }
    SUBCASE("an override's bad value is reported like the file's, with the override") {
        requireRejected(scene, {"'step'", "override 'step=-1'"}, {"step=-1"});
        requireRejected(scene, {"'packages'", "override 'packages=pixels'"}, {"packages=pixels"});
        requireRejected(scene, {"'shading.specular'", "override 'shading.specular=shiny'"},
                        {"shading.specular=shiny"});
        requireRejected(scene, {"'step'"}, {"step=NaN"});
        requireRejected(scene, {"unknown key 'camera.eyes'", "override 'camera={\"eyes\":1}'"}, {"camera={\"eyes\":1}"});
        requireRejected(scene, {"camera.eye"}, {"camera.eye=[0,0,0]"});
    }
}

TEST_CASE("relative paths resolve against the scene file's folder" * doctest::timeout(30)) {
    SUBCASE("parsed from text") {
        const Scene scene = parseScene(
            R"({"volume": {"file": "./sub/../volumes/v.vti"}, "transfer_function": "/abs/tf.json"})", sceneFile);
        CHECK(scene.volume.file == fs::path("/scenes/demo/volumes/v.vti"));
        CHECK(scene.transferFunctionFile == fs::path("/abs/tf.json"));
    }
    SUBCASE("loaded from a file, wherever the current directory is") {
        ScratchFolder folder("relative");
        fs::create_directories(folder.path / "scenes");
        const fs::path file = folder.path / "scenes" / "scene.json";
        std::ofstream(file) << R"({"volume": "../volumes/v.den", "transfer_function": "tf/t.json"})";
        const Scene scene = loadScene(file);
        CHECK(scene.volume.file == (folder.path / "volumes" / "v.den").lexically_normal());
        CHECK(scene.transferFunctionFile == (folder.path / "scenes" / "tf" / "t.json").lexically_normal());
        CHECK(scene.volume.file.is_absolute());
    }
    SUBCASE("paths given by an override are relative to the current directory") {
        const Scene scene = parseScene(minimalScene, sceneFile, {"transfer_function=tfs/mine.json", "volume=v.vti"});
        CHECK(scene.transferFunctionFile == (fs::current_path() / "tfs" / "mine.json").lexically_normal());
        CHECK(scene.volume.file == (fs::current_path() / "v.vti").lexically_normal());
    }
    SUBCASE("a missing scene file is named") {
        const fs::path missing = "/nonexistent/scene.json";
        CHECK_THROWS_WITH_AS(loadScene(missing), doctest::Contains(missing.string().c_str()), InputError);
    }
}

TEST_CASE("the shipped scenes load, with their transfer functions" * doctest::timeout(30)) {
    const Scene head = loadScene(dataDir() / "scenes" / "default.json");
    CHECK(head.volume.file.filename() == "brainsmall.den");
    CHECK(head.raycast.width == 512);
    CHECK(head.raycast.height == 512);
    CHECK(head.raycast.stepVoxels == 0.5);
    CHECK(head.raycast.shading.enabled);
    CHECK(head.raycast.lights.size() == 1);
    const TransferFunction headFunction = loadSceneTransferFunction(head);
    CHECK(headFunction.range()[1] == 255.0);

    const Scene lobb = loadScene(dataDir() / "scenes" / "marschner-lobb.json");
    CHECK(lobb.volume.procedural == "marschner-lobb");
    const TransferFunction lobbFunction = loadSceneTransferFunction(lobb);
    CHECK(lobbFunction.range()[1] == 1.0);
    // opacity_unit_distance replaces the preset's own.
    const Scene overridden =
        loadScene(dataDir() / "scenes" / "marschner-lobb.json", {"opacity_unit_distance=0.125"});
    CHECK(loadSceneTransferFunction(overridden).unitDistance == 0.125);
    CHECK(lobbFunction.unitDistance != 0.125);
}

TEST_CASE("loadSceneVolume builds procedural volumes and names missing files" * doctest::timeout(60)) {
    for (const char *generator : {"marschner-lobb", "sphere", "box", "constant"}) {
        CAPTURE(generator);
        const Scene scene = parseScene(minimalScene, sceneFile,
                                       {std::string("volume.procedural=") + generator, "volume.size=9"});
        const Volume volume = loadSceneVolume(scene);
        CHECK(volume.dims == std::array<int, 3>{9, 9, 9});
        CHECK(volume.values.size() == 729);
        // All share Marschner-Lobb's frame, [-1, 1]^3.
        CHECK(volume.worldMin().x == doctest::Approx(-1.0));
        CHECK(volume.worldMax().z == doctest::Approx(1.0));
    }
    const Scene missing = parseScene(withKey("volume", R"("/nonexistent/none.vti")"), sceneFile);
    CHECK_THROWS_WITH_AS(loadSceneVolume(missing), doctest::Contains("none.vti"), InputError);
}

// A mesh scene: `{"mesh": ..., "transfer_function": ..., key: value}`.
static std::string meshSceneWith(const std::string &key, const std::string &value) {
    return R"({"mesh": {"procedural": "box"}, "transfer_function": "tf.json", ")" + key + "\": " + value + "}";
}

TEST_CASE("mesh scenes: sources, the pbvr keys and their defaults" * doctest::timeout(30)) {
    const PbvrSettings defaults;
    const Scene plain = parseScene(R"({"mesh": "grid.vtu", "transfer_function": "tf.json",
                                       "image": {"width": 40, "height": 30}, "background": [0, 0, 0, 1]})",
                                   sceneFile);
    REQUIRE(plain.mesh.has_value());
    CHECK(plain.mesh->file == fs::path("/scenes/demo/grid.vtu"));
    CHECK(plain.mesh->procedural.empty());
    CHECK(plain.pbvr.particleBudget == defaults.particleBudget);
    CHECK(plain.pbvr.subpixelLevel == defaults.subpixelLevel);
    CHECK(plain.pbvr.regrouping == defaults.regrouping);
    CHECK(plain.pbvr.density == PbvrDensity::Budget);
    // Camera, image and background are the scene's.
    CHECK(plain.pbvr.width == 40);
    CHECK(plain.pbvr.height == 30);
    CHECK(plain.pbvr.background.a == 1.0);
    CHECK(plain.pbvr.camera.eye == plain.raycast.camera.eye);

    const Scene file = parseScene(R"({"mesh": {"file": "/data/fire.vtk", "scalar": "T"}, "transfer_function": "tf.json"})",
                                  sceneFile);
    CHECK(file.mesh->file == fs::path("/data/fire.vtk"));
    CHECK(file.mesh->scalar == "T");

    // A bare list of pieces: each resolved against the scene's folder, in order; the file empty.
    const Scene listed = parseScene(R"({"mesh": {"pieces": ["p0.vtu", "/data/p1.vtk", "sub/p2.vtu"], "scalar": "T"},
                                        "transfer_function": "tf.json"})",
                                    sceneFile);
    CHECK(listed.mesh->pieces == std::vector<fs::path>{"/scenes/demo/p0.vtu", "/data/p1.vtk", "/scenes/demo/sub/p2.vtu"});
    CHECK(listed.mesh->file.empty());
    CHECK(listed.mesh->scalar == "T");

    const Scene full = parseScene(R"({"mesh": {"procedural": "graded", "cells": 5, "volume_ratio": 50},
        "transfer_function": "tf.json", "camera": {"eye": [0, 0, 5]},
        "pbvr": {"p_max": 2.5e6, "subpixel_level": 2, "repetitions": 3, "generation": "transformed",
                 "regrouping": "flat", "chunk_size": 64, "depth_weighting": true, "seed": 9007199254740992,
                 "density": "calibrated"}})",
                                  sceneFile);
    CHECK(full.mesh->procedural == "graded");
    CHECK(full.mesh->proceduralCells == 5);
    CHECK(full.mesh->volumeRatio == 50.0);
    CHECK(full.pbvr.particleBudget == 2.5e6);
    CHECK(full.pbvr.subpixelLevel == 2);
    CHECK(full.pbvr.repetitions == 3);
    CHECK(full.pbvr.generation == PbvrGeneration::Transformed);
    CHECK(full.pbvr.regrouping == PbvrRegrouping::Flat);
    CHECK(full.pbvr.chunkParticles == 64);
    CHECK(full.pbvr.depthWeighting);
    CHECK(full.pbvr.seed == 9007199254740992ull);
    CHECK(full.pbvr.density == PbvrDensity::Calibrated);
    CHECK(full.pbvr.camera.eye.z == 5.0);

    for (const char *mode : {"off", "chunks", "flat"}) {
        CAPTURE(mode);
        const Scene scene = parseScene(meshSceneWith("pbvr", std::string(R"({"regrouping": ")") + mode + "\"}"),
                                       sceneFile);
        CHECK(to_string(scene.pbvr.regrouping) == mode);
    }
    CHECK(plain.pbvr.classification == PbvrClassification::Post);
    for (const char *mode : {"pre", "post", "late"}) {
        CAPTURE(mode);
        const Scene scene =
            parseScene(meshSceneWith("pbvr", std::string(R"({"classification": ")") + mode + "\"}"), sceneFile);
        CHECK(to_string(scene.pbvr.classification) == mode);
    }
    CHECK(plain.pbvr.preparation == PbvrPreparation::Host);
    CHECK(parseScene(meshSceneWith("pbvr", R"({"preparation": "device"})"), sceneFile).pbvr.preparation ==
          PbvrPreparation::Device);

    // Overrides reach the pbvr keys, and a new mesh source replaces the old one.
    const Scene overridden = parseScene(meshSceneWith("pbvr", R"({"seed": 3})"), sceneFile,
                                        {"pbvr.seed=7", "pbvr.regrouping=off", "mesh.file=/m/a.vtu"});
    CHECK(overridden.pbvr.seed == 7);
    CHECK(overridden.pbvr.regrouping == PbvrRegrouping::Off);
    CHECK(overridden.mesh->file == fs::path("/m/a.vtu"));
    CHECK(overridden.mesh->procedural.empty());
    const Scene regenerated = parseScene(R"({"mesh": "a.vtu", "transfer_function": "tf.json"})", sceneFile,
                                         {"mesh.procedural=graded", "mesh.cells=3"});
    CHECK(regenerated.mesh->procedural == "graded");
    CHECK(regenerated.mesh->file.empty());
}

TEST_CASE("mesh scenes reject bad keys, naming the dotted key" * doctest::timeout(30)) {
    // Exactly one of volume and mesh.
    requireRejected(R"({"volume": "head.vti", "mesh": "grid.vtu", "transfer_function": "tf.json"})",
                    {"'volume' and 'mesh'"});
    requireRejected(R"({"transfer_function": "tf.json"})", {"'volume'", "'mesh'"});
    requireRejected(withKey("pbvr", R"({"seed": 1})"), {"'pbvr'", "'mesh'"});
    requireRejected(minimalScene, {"'volume' and 'mesh'", "mesh.procedural=box"}, {"mesh.procedural=box"});

    requireRejected(meshSceneWith("pbvr", R"({"regrouping": "sideways"})"), {"pbvr.regrouping", "sideways"});
    requireRejected(meshSceneWith("pbvr", R"({"generation": "magic"})"), {"pbvr.generation"});
    requireRejected(meshSceneWith("pbvr", R"({"density": "dense"})"), {"pbvr.density"});
    requireRejected(meshSceneWith("pbvr", R"({"classification": "early"})"), {"pbvr.classification", "early"});
    requireRejected(meshSceneWith("pbvr", R"({"classification": 1})"), {"pbvr.classification"});
    requireRejected(meshSceneWith("pbvr", R"({"preparation": "gpu"})"), {"pbvr.preparation", "gpu"});
    requireRejected(meshSceneWith("pbvr", R"({"p_max": -1})"), {"pbvr.p_max"});
    requireRejected(meshSceneWith("pbvr", R"({"subpixel_level": 0})"), {"pbvr.subpixel_level"});
    requireRejected(meshSceneWith("pbvr", R"({"subpixel_level": 2.5})"), {"pbvr.subpixel_level"});
    requireRejected(meshSceneWith("pbvr", R"({"repetitions": 0})"), {"pbvr.repetitions"});
    requireRejected(meshSceneWith("pbvr", R"({"chunk_size": 0})"), {"pbvr.chunk_size"});
    requireRejected(meshSceneWith("pbvr", R"({"depth_weighting": 1})"), {"pbvr.depth_weighting"});
    requireRejected(meshSceneWith("pbvr", R"({"seed": -1})"), {"pbvr.seed"});
    requireRejected(meshSceneWith("pbvr", R"({"seed": 1.5})"), {"pbvr.seed"});
    requireRejected(meshSceneWith("pbvr", R"([1])"), {"'pbvr'"});
    requireRejected(meshSceneWith("pbvr", R"({"seed": 1})"), {"pbvr.regrouping"}, {"pbvr.regrouping=sideways"});

    const std::string tf = R"(, "transfer_function": "tf.json"})";
    requireRejected(R"({"mesh": {"procedural": "sphere"})" + tf, {"mesh.procedural"});
    requireRejected(R"({"mesh": {"procedural": "box", "cells": 0})" + tf, {"mesh.cells"});
    requireRejected(R"({"mesh": {"procedural": "box", "cells": 129})" + tf, {"mesh.cells"});
    requireRejected(R"({"mesh": {"procedural": "box", "volume_ratio": 10})" + tf, {"mesh.volume_ratio"});
    requireRejected(R"({"mesh": {"procedural": "graded", "volume_ratio": 0.5})" + tf, {"mesh.volume_ratio"});
    requireRejected(R"({"mesh": {"procedural": "box", "scalar": "T"})" + tf, {"mesh.scalar"});
    requireRejected(R"({"mesh": {"file": "a.vtu", "cells": 4})" + tf, {"mesh.cells"});
    requireRejected(R"({"mesh": {"file": "a.vtu", "procedural": "box"})" + tf, {"mesh.file", "mesh.procedural"});
    requireRejected(R"({"mesh": {"fil": "a.vtu"})" + tf, {"mesh.fil"});
    requireRejected(R"({"mesh": {"pieces": []})" + tf, {"mesh.pieces", "non-empty array"});
    requireRejected(R"({"mesh": {"pieces": "a.vtu"})" + tf, {"mesh.pieces"});
    requireRejected(R"({"mesh": {"pieces": ["a.vtu", 3]})" + tf, {"mesh.pieces.1"});
    requireRejected(R"({"mesh": {"pieces": ["a.vtu", ""]})" + tf, {"mesh.pieces.1"});
    requireRejected(R"({"mesh": {"pieces": ["a.vtu", "b.pvtu"]})" + tf, {"mesh.pieces.1", "b.pvtu"});
    requireRejected(R"({"mesh": {"pieces": ["a.vtu"], "file": "b.vtu"})" + tf, {"mesh.file", "mesh.pieces"});
    requireRejected(R"({"mesh": {"pieces": ["a.vtu"], "cells": 4})" + tf, {"mesh.cells", "mesh.pieces"});
    requireRejected(R"({"mesh": {"pieces": ["a.vtu"], "scalar": ""})" + tf, {"mesh.scalar"});
    requireRejected(R"({"mesh": "head.vti")" + tf, {"'mesh'", ".vtu"});
    requireRejected(R"({"mesh": 3)" + tf, {"'mesh'"});
}

TEST_CASE("loadSceneMesh generates procedural meshes in [-1, 1]^3" * doctest::timeout(60)) {
    for (const char *generator : {"box", "graded"}) {
        CAPTURE(generator);
        const Scene scene = parseScene(meshSceneWith("pbvr", "{}"), sceneFile,
                                       {std::string("mesh.procedural=") + generator, "mesh.cells=3"});
        const TetraMesh mesh = loadSceneMesh(scene);
        CHECK(mesh.cellCount() == 6 * 27);
        CHECK(mesh.bounds()[0].x == doctest::Approx(-1.0));
        CHECK(mesh.bounds()[1].z == doctest::Approx(1.0));
        const auto [lo, hi] = std::minmax_element(mesh.scalars.begin(), mesh.scalars.end());
        CHECK(*lo == doctest::Approx(0.0));
        CHECK(*hi == doctest::Approx(1.0));
    }
    CHECK_THROWS_AS(loadSceneMesh(parseScene(minimalScene, sceneFile)), InputError);
    const Scene missing = parseScene(R"({"mesh": "/nonexistent/none.vtu", "transfer_function": "tf.json"})", sceneFile);
    CHECK_THROWS_WITH_AS(loadSceneMesh(missing), doctest::Contains("none.vtu"), InputError);

    const Scene shipped = loadScene(dataDir() / "scenes" / "pbvr-graded.json");
    REQUIRE(shipped.mesh.has_value());
    CHECK(shipped.mesh->procedural == "graded");
    const TransferFunction function = loadSceneTransferFunction(shipped);
    CHECK(function.range()[0] == 0.0);
    CHECK(function.range()[1] == 1.0);
}

// Issue 14, finding 11: a scene may cost only so much by default; each refusal names the key and
// the limit, and CostLimits::Lifted (tierflow render --no-cost-limit) lets it through.
TEST_CASE("scenes beyond the cost limits are refused unless lifted" * doctest::timeout(30)) {
    const std::string mesh = R"({"mesh": {"procedural": "graded", "cells": 4}, "transfer_function": "tf.json", )";
    std::string manyLights = "[";
    for (int i = 0; i < 100000; ++i) manyLights += std::string(i ? "," : "") + R"({"direction": [0, 0, 1]})";
    manyLights += "]";
    const std::vector<std::pair<std::string, std::vector<std::string>>> costly = {
        {withKey("lights", manyLights), {"'lights'", "100000 lights", "limit of 16", "--no-cost-limit"}},
        {mesh + R"("pbvr": {"p_max": 1e12}})", {"'pbvr.p_max'", "limit of 200000000"}},
        {mesh + R"("pbvr": {"repetitions": 100000}})", {"'pbvr.repetitions'", "limit of 1000"}},
        {mesh + R"("pbvr": {"p_max": 1e8, "repetitions": 20}})", {"'pbvr.p_max' x 'pbvr.repetitions'", "limit of 1000000000"}},
        {withKey("image", R"({"width": 16384, "height": 16384})"), {"'image'", "/ 'step'", "limit of 33554432"}},
        {withKey("step", "0.001"), {"'image'", "/ 'step'"}},
    };
    for (const auto &[json, fragments] : costly) {
        CAPTURE(json.substr(0, 120));
        try {
            parseScene(json, sceneFile);
            FAIL("a costly scene was accepted");
        } catch (const InputError &error) {
            const std::string message = error.what();
            CAPTURE(message);
            CHECK(message.find('\n') == std::string::npos);
            for (const std::string &fragment : fragments) CHECK(message.find(fragment) != std::string::npos);
        }
        CHECK_NOTHROW(parseScene(json, sceneFile, {}, CostLimits::Lifted));
    }
    // An override names itself.
    requireRejected(mesh + R"("pbvr": {}})", {"'pbvr.repetitions'", "set by override 'pbvr.repetitions=5000'"},
                    {"pbvr.repetitions=5000"});
    // At the limits themselves, and every committed scene, within them.
    std::string sixteen = "[";
    for (int i = 0; i < 16; ++i) sixteen += std::string(i ? "," : "") + R"({"direction": [0, 0, 1]})";
    CHECK_NOTHROW(parseScene(withKey("lights", sixteen + "]"), sceneFile));
    CHECK_NOTHROW(parseScene(mesh + R"("pbvr": {"p_max": 2e8, "repetitions": 5}})", sceneFile));
    CHECK_NOTHROW(parseScene(withKey("image", R"({"width": 4096, "height": 4096})"), sceneFile));
    for (const auto &entry : fs::directory_iterator(dataDir() / "scenes")) {
        if (entry.path().extension() != ".json") continue;
        CAPTURE(entry.path());
        CHECK_NOTHROW(loadScene(entry.path()));
    }
}
