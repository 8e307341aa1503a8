// The typed scene reader: defaults from the call site, range errors naming the file and the dotted
// key, keys nobody read reported once by reportUnused, and overrides checked the same way.

#include <doctest/doctest.h>

#include "host/core/input_error.h"
#include "host/core/parameters.h"

using namespace tierflow;

namespace {

const std::filesystem::path sceneFile = "/scenes/params.json";

}  // namespace

TEST_CASE("parameters: absent keys take the call site's default" * doctest::timeout(10)) {
    const Parameters params = Parameters::parse(R"({"step": 0.25, "camera": {"fov_y": 40}})", sceneFile);
    CHECK(params.number("step", 0.5, {1e-3, 100.0}) == 0.25);
    CHECK(params.number("early_termination", 0.99, {0.0, 1.0}) == 0.99);
    CHECK(params.integer("tile_size", 8, 1, 32) == 8);
    CHECK(params.boolean("flag", true));
    CHECK(params.string("name", "x") == "x");
    CHECK(params.choice("packages", 1, {{"tiles", 1}, {"rays", 2}}) == 1);
    const Parameters camera = params.object("camera");
    CHECK(camera.number("fov_y", 30.0, {0.0, 180.0, true, true}) == 40.0);
    CHECK(camera.vector3("eye", glm::dvec3(0, 0, 3)) == glm::dvec3(0, 0, 3));
    // An absent object reads as empty: every key takes its default.
    CHECK(params.object("image").integer("width", 512, 1, 16384) == 512);
    CHECK_NOTHROW(params.reportUnused());
}

TEST_CASE("parameters: a value out of range names the file, the dotted key and the range" * doctest::timeout(10)) {
    const Parameters params = Parameters::parse(R"({"camera": {"fov_y": 180}, "step": 0})", sceneFile);
    CHECK_THROWS_WITH_AS(params.number("step", 0.5, {1e-3, 100.0}),
                         "/scenes/params.json: 'step' must be a number in [0.001, 100], got 0", InputError);
    CHECK_THROWS_WITH_AS(params.object("camera").number("fov_y", 30.0, {0.0, 180.0, true, true}),
                         "/scenes/params.json: 'camera.fov_y' must be a number in (0, 180), got 180", InputError);
    CHECK_THROWS_WITH_AS(params.choice("step", 1, {{"tiles", 1}, {"rays", 2}}),
                         "/scenes/params.json: 'step' must be a string, got 0", InputError);
    // An override's value is reported with the override.
    const Parameters overridden = Parameters::parse("{}", sceneFile, {"tile_size=64"});
    CHECK_THROWS_WITH_AS(overridden.integer("tile_size", 8, 1, 32),
                         "/scenes/params.json: 'tile_size' must be an integer in [1, 32], got 64 "
                         "(set by override 'tile_size=64')",
                         InputError);
}

TEST_CASE("parameters: keys no reader asked for are reported once, after reading" * doctest::timeout(10)) {
    SUBCASE("in the file") {
        const Parameters params = Parameters::parse(R"({"camera": {"eye": [0, 0, 4], "eyes": 1}})", sceneFile);
        const Parameters camera = params.object("camera");
        (void)camera.vector3("eye", glm::dvec3(0.0));
        (void)camera.number("fov_y", 30.0);
        CHECK_THROWS_WITH_AS(params.reportUnused(),
                             "/scenes/params.json: unknown key 'camera.eyes' (known: eye, fov_y)", InputError);
    }
    SUBCASE("set by an override") {
        const Parameters params = Parameters::parse("{}", sceneFile, {"colour=red"});
        (void)params.number("step", 0.5);
        CHECK_THROWS_WITH_AS(params.reportUnused(), "/scenes/params.json: override 'colour=red': unknown key 'colour'",
                             InputError);
    }
    SUBCASE("asking for a key, present or not, makes it known") {
        const Parameters params = Parameters::parse(R"({"$comment": "why", "step": 1})", sceneFile);
        CHECK(params.has("$comment"));
        (void)params.number("step", 0.5);
        CHECK_NOTHROW(params.reportUnused());
    }
}

// fuzz_scene: a bare-string override with bytes that are not UTF-8 ended the process with an
// uncaught json::type_error while its error message was formatted.
TEST_CASE("parameters: an override value that is not UTF-8 is an InputError, not a crash" * doctest::timeout(10)) {
    const Parameters overridden = Parameters::parse("{}", sceneFile, {std::string("background=[1,\x80,1")});
    CHECK_THROWS_AS(overridden.numbers("background", 4, Range::any(), "a list of 4 numbers"), InputError);
}

