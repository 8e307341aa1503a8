// Transfer functions: ParaView preset parsing, piecewise-linear evaluation, baking, and the
// opacity correction for step length.

#include "host/core/input_error.h"
#include "host/core/transfer_function.h"
#include "support.h"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

using namespace tierflow;

namespace {

// ParaView's own "Cool to Warm" preset as it exports it: colour only, with keys tierflow ignores.
const char *coolToWarm = R"([
    {
        "ColorSpace" : "Diverging",
        "Creator" : "Kenneth Moreland",
        "DefaultMap" : true,
        "License" : "BSD",
        "Name" : "Cool to Warm",
        "NanColor" : [ 1, 1, 0 ],
        "RGBPoints" : [ 0, 0.23137254902, 0.298039215686, 0.752941176471,
                        0.5, 0.865, 0.865, 0.865,
                        1, 0.705882352941, 0.0156862745098, 0.149019607843 ]
    },
    { "Name" : "second preset, never read", "RGBPoints" : [ 0, 1, 1, 1 ] }
])";

/// Expects parsing `json` to fail with an InputError whose one-line message names the origin
/// and contains `fragment`.
void requireRejected(const std::string &json, const std::string &fragment) {
    const std::string origin = "presets/broken-preset.json";
    try {
        parseTransferFunction(json, origin);
        FAIL("accepted a bad preset: " << json);
    } catch (const InputError &error) {
        const std::string message = error.what();
        CHECK_MESSAGE(message.find(origin) != std::string::npos, message);
        CHECK_MESSAGE(message.find(fragment) != std::string::npos, message);
        CHECK(message.find('\n') == std::string::npos);
    }
}

// doctest::Approx adds an absolute floor of epsilon, which hides errors in tiny values.
double relativeError(double actual, double expected) { return std::abs(actual - expected) / std::abs(expected); }

void checkNear(glm::dvec4 actual, glm::dvec4 expected) {
    for (int c = 0; c < 4; ++c) {
        CAPTURE(c);
        CHECK(actual[c] == doctest::Approx(expected[c]).epsilon(1e-12));
    }
}

}  // namespace

TEST_CASE("a ParaView preset without opacity points gets an opacity ramp over its colour range" *
          doctest::timeout(30)) {
    const TransferFunction function = parseTransferFunction(coolToWarm, "cool-to-warm.json");
    CHECK(function.name == "Cool to Warm");
    REQUIRE(function.color.size() == 3);
    CHECK(function.color[1].x == 0.5);
    CHECK(function.color[2].rgb.g == doctest::Approx(0.0156862745098));
    REQUIRE(function.opacity.size() == 2);
    CHECK(function.unitDistance == 1.0);

    const glm::dvec4 middle = function.evaluate(0.5);
    CHECK(middle.r == doctest::Approx(0.865));
    CHECK(middle.a == doctest::Approx(0.5));
    CHECK(function.evaluate(0.0).a == 0.0);
    CHECK(function.evaluate(1.0).a == 1.0);
    CHECK(function.evaluate(0.25).a == doctest::Approx(0.25));
}

TEST_CASE("a single preset object, not in a list, is read too" * doctest::timeout(30)) {
    const TransferFunction function =
        parseTransferFunction(R"({"RGBPoints": [0, 0, 0, 0, 10, 1, 1, 1], "OpacityUnitDistance": 2.5})", "one");
    CHECK(function.color.size() == 2);
    CHECK(function.unitDistance == 2.5);
    CHECK(function.evaluate(5.0).g == doctest::Approx(0.5));
}

TEST_CASE("the shipped presets parse and cover their volumes' ranges" * doctest::timeout(30)) {
    const TransferFunction head = readTransferFunction(dataFolder() / "transfer-functions" / "mri-head.json");
    CHECK(head.range()[0] == 0.0);
    CHECK(head.range()[1] == 255.0);
    CHECK(head.evaluate(0.0).a == 0.0);      // air stays clear
    CHECK(head.evaluate(255.0).a > 0.5);

    const TransferFunction lobb = readTransferFunction(dataFolder() / "transfer-functions" / "marschner-lobb.json");
    CHECK(lobb.range()[0] == 0.0);
    CHECK(lobb.range()[1] == 1.0);
    CHECK(lobb.unitDistance == doctest::Approx(0.03));
    CHECK(lobb.evaluate(0.5).a > lobb.evaluate(0.3).a);

    const TransferFunction grey = readTransferFunction(dataFolder() / "transfer-functions" / "grey-ramp.json");
    checkNear(grey.evaluate(0.25), glm::dvec4(0.25));
}

TEST_CASE("evaluation is piecewise linear between points and clamped outside them" * doctest::timeout(30)) {
    const TransferFunction function = parseTransferFunction(R"([{
        "RGBPoints": [10, 1, 0, 0,   20, 0, 1, 0,   40, 0, 0, 1],
        "Points":    [0, 0.0, 0.5, 0,   30, 0.6, 0.5, 0,   50, 0.2, 0.5, 0]
    }])",
                                                            "linear.json");
    SUBCASE("at the points") {
        checkNear(function.evaluate(10.0), {1, 0, 0, 0.2});
        checkNear(function.evaluate(20.0), {0, 1, 0, 0.4});
        checkNear(function.evaluate(40.0), {0, 0, 1, 0.4});
        CHECK(function.evaluate(30.0).a == doctest::Approx(0.6));
    }
    SUBCASE("between the points") {
        checkNear(function.evaluate(12.5), {0.75, 0.25, 0, 0.25});
        checkNear(function.evaluate(35.0), {0, 0.25, 0.75, 0.5});
    }
    SUBCASE("clamped outside, separately for colour and opacity") {
        checkNear(function.evaluate(-100.0), {1, 0, 0, 0});
        checkNear(function.evaluate(5.0), {1, 0, 0, 0.1});
        checkNear(function.evaluate(45.0), {0, 0, 1, 0.3});
        checkNear(function.evaluate(1e300), {0, 0, 1, 0.2});
        checkNear(function.evaluate(-1e300), {1, 0, 0, 0});
    }
    SUBCASE("range is the union of the colour and opacity ranges") {
        CHECK(function.range()[0] == 0.0);
        CHECK(function.range()[1] == 50.0);
    }
}

TEST_CASE("a repeated x is a step, taking the later point's value at the step" * doctest::timeout(30)) {
    const TransferFunction function =
        parseTransferFunction(R"({"RGBPoints": [0, 0, 0, 0,  1, 0, 0, 0,  1, 1, 1, 1,  2, 1, 1, 1]})", "step.json");
    CHECK(function.evaluate(0.999).r == 0.0);
    CHECK(function.evaluate(1.0).r == 1.0);
    CHECK(function.evaluate(1.5).r == 1.0);
}

TEST_CASE("bake samples evaluate() evenly with inclusive ends" * doctest::timeout(30)) {
    const TransferFunction function = parseTransferFunction(coolToWarm, "cool-to-warm.json");
    const std::vector<glm::vec4> table = function.bake(5, 0.0, 1.0);
    REQUIRE(table.size() == 5);
    for (int i = 0; i < 5; ++i) {
        const glm::dvec4 expected = function.evaluate(i / 4.0);
        for (int c = 0; c < 4; ++c)
            CHECK(table[size_t(i)][c] == doctest::Approx(expected[c]).epsilon(1e-6));
    }
    CHECK(table.front().a == 0.0f);
    CHECK(table.back().a == 1.0f);
    // A table wider than the points clamps like evaluate().
    const std::vector<glm::vec4> wide = function.bake(3, -1.0, 3.0);
    CHECK(wide[0] == glm::vec4(glm::vec3(function.evaluate(0.0)), 0.0f));
    CHECK(wide[2].a == 1.0f);
    CHECK(function.bake(1, 0.5, 0.5).size() == 1);
}

TEST_CASE("bad presets are InputErrors naming the file" * doctest::timeout(30)) {
    requireRejected(R"({"RGBPoints": [0, 0, 0, 0, 1, 1, 1]})", "multiple of 4");
    requireRejected(R"({"RGBPoints": [0, 0, 0, 0], "Points": [0, 0, 0.5, 0, 1, 1]})", "'Points'");
    requireRejected(R"({"RGBPoints": []})", "'RGBPoints'");
    requireRejected(R"({"Name": "no colours", "Points": [0, 0, 0.5, 0]})", "missing 'RGBPoints'");
    requireRejected(R"({"RGBPoints": [0, NaN, 0, 0]})", "invalid JSON");
    requireRejected(R"({"RGBPoints": [1e999, 0, 0, 0]})", "1e999");  // nlohmann rejects overflow
    requireRejected(R"({"RGBPoints": [0, "red", 0, 0]})", "not a number");
    requireRejected(R"({"RGBPoints": [1, 0, 0, 0,  0, 1, 1, 1]})", "sorted");
    requireRejected(R"({"RGBPoints": [0, 0, 0, 0], "Points": [5, 0, 0.5, 0,  4, 1, 0.5, 0]})", "sorted");
    requireRejected(R"({"RGBPoints": [0, 1.5, 0, 0]})", "outside [0, 1]");
    requireRejected(R"({"RGBPoints": [0, 0, -0.1, 0]})", "outside [0, 1]");
    requireRejected(R"({"RGBPoints": [0, 0, 0, 0], "Points": [0, 1.01, 0.5, 0]})", "outside [0, 1]");
    requireRejected(R"({"RGBPoints": [0, 0, 0, 0], "OpacityUnitDistance": 0})", "OpacityUnitDistance");
    requireRejected(R"({"RGBPoints": [0, 0, 0, 0], "OpacityUnitDistance": "far"})", "OpacityUnitDistance");
    requireRejected(R"([])", "empty");
    requireRejected(R"(42)", "preset");
    requireRejected(R"({"RGBPoints": 3})", "not an array");
}

TEST_CASE("readTransferFunction names the file it could not use" * doctest::timeout(30)) {
    const std::filesystem::path folder =
        std::filesystem::temp_directory_path() / ("tierflow-test-tf-" + std::to_string(::getpid()));
    std::filesystem::create_directories(folder);
    const std::filesystem::path broken = folder / "unsorted.json";
    std::ofstream(broken) << R"([{"RGBPoints": [1, 0, 0, 0, 0, 1, 1, 1]}])";
    CHECK_THROWS_WITH_AS(readTransferFunction(broken), doctest::Contains(broken.string().c_str()), InputError);
    const std::filesystem::path missing = folder / "missing.json";
    CHECK_THROWS_WITH_AS(readTransferFunction(missing), doctest::Contains(missing.string().c_str()), InputError);
    // Without a "Name" the file's stem names the function.
    const std::filesystem::path unnamed = folder / "plain-ramp.json";
    std::ofstream(unnamed) << R"({"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]})";
    CHECK(readTransferFunction(unnamed).name == "plain-ramp");
    std::filesystem::remove_all(folder);
}

TEST_CASE("correctOpacity: a step of k units composites like k unit steps" * doctest::timeout(30)) {
    for (double alpha : {0.01, 0.3, 0.5, 0.9, 0.999}) {
        CAPTURE(alpha);
        // Compositing one unit step over another: a + (1 - a) * a = 1 - (1 - a)^2.
        const double twoUnitSteps = alpha + (1.0 - alpha) * alpha;
        CHECK(correctOpacity(alpha, 2.0, 1.0) == doctest::Approx(twoUnitSteps).epsilon(1e-14));
        CHECK(correctOpacity(alpha, 1.0, 1.0) == doctest::Approx(alpha).epsilon(1e-14));
        // Only the ratio of step to unit distance matters.
        CHECK(correctOpacity(alpha, 0.25, 0.25) == doctest::Approx(alpha).epsilon(1e-14));
        CHECK(correctOpacity(alpha, 3.0, 1.5) == doctest::Approx(twoUnitSteps).epsilon(1e-14));
        // Two half steps make one unit step.
        const double half = correctOpacity(alpha, 0.5, 1.0);
        CHECK(half + (1.0 - half) * half == doctest::Approx(alpha).epsilon(1e-14));
    }
}

TEST_CASE("correctOpacity at the extremes" * doctest::timeout(30)) {
    SUBCASE("empty stays empty, opaque stays opaque, for any step") {
        for (double step : {1e-300, 1e-9, 0.5, 1.0, 7.0, 1e300}) {
            CAPTURE(step);
            CHECK(correctOpacity(0.0, step, 1.0) == 0.0);
            CHECK(correctOpacity(1.0, step, 1.0) == 1.0);
        }
        CHECK(correctOpacity(0.5, 0.0, 1.0) == 0.0);
        CHECK(correctOpacity(1.0, 0.0, 1.0) == 0.0);  // a zero-length step covers nothing, not even 0 * inf
    }
    SUBCASE("tiny steps keep their digits") {
        // 1 - (1 - a)^s ~ -s ln(1 - a) for small s; the direct form loses ~4 digits here.
        const double step = 1e-12;
        const double expected = -step * std::log1p(-0.5);
        CHECK(relativeError(correctOpacity(0.5, step, 1.0), expected) <= 1e-11);
    }
    SUBCASE("tiny opacities keep their digits") {
        CHECK(relativeError(correctOpacity(1e-17, 1.0, 1.0), 1e-17) <= 1e-12);
        CHECK(relativeError(correctOpacity(1e-17, 2.0, 1.0), 2e-17) <= 1e-12);
        CHECK(relativeError(correctOpacity(0.25, 1e-300, 1.0), -1e-300 * std::log1p(-0.25)) <= 1e-12);
    }
    SUBCASE("huge steps saturate to opaque without overflow") {
        CHECK(correctOpacity(0.5, 1e6, 1.0) == 1.0);
        CHECK(correctOpacity(1e-6, 1e300, 1.0) == 1.0);
        const double result = correctOpacity(0.01, 1e3, 1.0);
        CHECK(result == doctest::Approx(1.0 - std::pow(0.99, 1e3)).epsilon(1e-12));
    }
}
