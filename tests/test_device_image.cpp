// The image's conversion on the device (host/core/device_image.h, cl/image_encode.cl) against
// the host's (host/io/image_io.h's encodeImage, what writePng and writeExr apply): the same bytes
// for every value class (NaN, infinities, signed zeros, subnormals, alpha outside [0, 1],
// colour above alpha) and at every rounding boundary of the 8-bit channels, and the renderers'
// renderEncoded giving the bytes of their float image converted on the host; deferred
// conversions (copies left running, collected in order) giving the same bytes. All exact.

#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "dispatcher/device_context.h"
#include "host/core/device_image.h"
#include "host/core/tetra_mesh.h"
#include "host/core/volume.h"
#include "host/illumination/illumination.h"
#include "host/io/image_io.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"
#include "marschner_lobb_scene.h"
#include "support.h"

using namespace tierflow;

namespace {

/// Awkward values: every class of float the conversion treats apart, and both sides of every
/// 8-bit rounding boundary (k + 1/2) / 255 as a straight colour under alphas that make the
/// division inexact.
RgbaImage awkwardImage() {
    const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
    const float tiny = std::numeric_limits<float>::denorm_min(), smallest = std::numeric_limits<float>::min();
    const std::vector<float> specials{0.0f, -0.0f, 1.0f, -1.0f, 0.5f, 2.0f, 1e-3f, 1e30f, -1e30f, inf, -inf, nan,
                                      -nan, tiny, -tiny, 3 * tiny, smallest, smallest / 3, 65504.0f, 65520.0f,
                                      6.1e-5f, 3e-8f, 1.0f - 1e-7f, 1.0f + 1e-7f};
    std::vector<glm::vec4> pixels;
    for (float a : specials)
        for (float c : specials) pixels.emplace_back(c, -c, c * 0.5f, a);
    std::mt19937 random(7);
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    for (int k = 0; k < 255; ++k)
        for (int trial = 0; trial < 8; ++trial) {
            const float alpha = trial == 0 ? 1.0f : unit(random);
            const float edge = alpha * ((float(k) + 0.5f) / 255.0f);
            pixels.emplace_back(std::nextafter(edge, 0.0f), edge, std::nextafter(edge, 2.0f), alpha);
        }
    for (int i = 0; i < 4000; ++i)
        pixels.emplace_back(unit(random) * 1.2f - 0.1f, unit(random), unit(random) * 0.01f, unit(random) * 1.1f - 0.05f);
    RgbaImage image(int(pixels.size()), 1);
    image.pixels = pixels;
    return image;
}

bool sameBits(const EncodedImage &a, const EncodedImage &b) {
    return a.width == b.width && a.height == b.height && a.encoding == b.encoding && a.bytes == b.bytes;
}

}  // namespace

TEST_CASE("the device's 8-bit and half conversions give the host's bytes" * doctest::timeout(30)) {
    DeviceContext &device = testExecutor().device(0);
    const RgbaImage image = awkwardImage();
    const Buffer pixels = device.createBuffer("test image", image.pixels.size() * sizeof(glm::vec4), CL_MEM_READ_ONLY,
                                              image.pixels.data());
    DeviceImageEncoder encoder;
    for (PixelEncoding encoding : {PixelEncoding::Rgba8, PixelEncoding::Half}) {
        CAPTURE(int(encoding));
        const EncodedImage host = encodeImage(image, encoding);
        const EncodedImage onDevice = encoder.encode(device, pixels, image.width, image.height, encoding);
        REQUIRE(onDevice.bytes.size() == image.pixels.size() * bytesPerPixel(encoding));
        size_t differing = 0;
        for (size_t i = 0; i < host.bytes.size(); ++i) differing += host.bytes[i] != onDevice.bytes[i] ? 1 : 0;
        CHECK(differing == 0);
        // Scaled first, as PBVR's mean over its repetitions: the host's pixel * scale.
        RgbaImage scaled = image;
        for (glm::vec4 &pixel : scaled.pixels) pixel = pixel * (1.0f / 3.0f);
        CHECK(sameBits(encoder.encode(device, pixels, image.width, image.height, encoding, 1.0f / 3.0f),
                       encodeImage(scaled, encoding)));
    }
    // A smaller image after a larger one reuses the buffers and reads only its own pixels.
    CHECK(encoder.encode(device, pixels, 5, 2, PixelEncoding::Rgba8).bytes.size() == 40);
    CHECK_THROWS_AS(encoder.encode(device, pixels, image.width + 1, 1, PixelEncoding::Rgba8), std::invalid_argument);
}

TEST_CASE("deferred conversions are collected in order with the bytes of immediate ones" * doctest::timeout(30)) {
    DeviceContext &device = testExecutor().device(0);
    const RgbaImage image = awkwardImage();
    RgbaImage other = image;
    for (glm::vec4 &pixel : other.pixels) pixel = glm::vec4(pixel.a, pixel.b, pixel.g, pixel.r);
    const Buffer first = device.createBuffer("first", image.pixels.size() * sizeof(glm::vec4), CL_MEM_READ_WRITE,
                                             image.pixels.data());
    const Buffer second = device.createBuffer("second", other.pixels.size() * sizeof(glm::vec4), CL_MEM_READ_WRITE,
                                              other.pixels.data());
    DeviceImageEncoder encoder;
    encoder.setDeferred(true);
    EncodedImage a = encoder.encode(device, first, image.width, image.height, PixelEncoding::Rgba8);
    // The pixels change after the conversion was enqueued (the next frame's kernels): the
    // deferred copy holds what was converted, since the device's queue is in order.
    device.write(first, other.pixels.data(), other.pixels.size() * sizeof(glm::vec4));
    EncodedImage b = encoder.encode(device, second, image.width, image.height, PixelEncoding::Half);
    CHECK(a.bytes.empty());
    CHECK(b.bytes.empty());
    CHECK(encoder.outstanding() == 2);
    // A third before the first is collected has no slot.
    CHECK_THROWS_AS(encoder.encode(device, second, image.width, image.height, PixelEncoding::Rgba8), std::logic_error);
    CHECK_THROWS_AS(encoder.collect(b), std::logic_error);  // not the oldest
    encoder.collect(a);
    CHECK(sameBits(a, encodeImage(image, PixelEncoding::Rgba8)));
    EncodedImage c = encoder.encode(device, first, image.width, image.height, PixelEncoding::Rgba8);
    encoder.collect(b);
    encoder.collect(c);
    CHECK(sameBits(b, encodeImage(other, PixelEncoding::Half)));
    CHECK(sameBits(c, encodeImage(other, PixelEncoding::Rgba8)));
    CHECK(encoder.outstanding() == 0);
    EncodedImage never;  // no bytes and nothing outstanding
    never.width = image.width;
    never.height = image.height;
    CHECK_THROWS_AS(encoder.collect(never), std::logic_error);
    // Back to immediate: bytes at once.
    encoder.setDeferred(false);
    CHECK(sameBits(encoder.encode(device, first, image.width, image.height, PixelEncoding::Rgba8),
                   encodeImage(other, PixelEncoding::Rgba8)));
}

TEST_CASE("renderEncoded gives the bytes of the float image converted on the host" * doctest::timeout(120)) {
    const Volume volume = marschnerLobb(24);
    const TransferFunction tf = marschnerLobbTransferFunction();
    RaycastSettings settings;
    settings.camera.eye = glm::dvec3(0.5, 1.0, 3.5);
    settings.width = 24;
    settings.height = 20;
    settings.lights = keyAndFillLights();
    for (PixelEncoding encoding : {PixelEncoding::Rgba8, PixelEncoding::Half}) {
        CAPTURE(int(encoding));
        Raycaster raycaster(testExecutor(), volume, tf);
        const RgbaImage local = raycaster.render(settings);
        CHECK(sameBits(raycaster.renderEncoded(settings, encoding), encodeImage(local, encoding)));

        GlobalIlluminator illuminator(testExecutor(), volume, tf);
        RaycastSettings oneLight = settings;
        oneLight.lights.resize(1);  // one sweep: converted on the device
        for (const RaycastSettings &lit : {oneLight, settings}) {
            const RgbaImage global = illuminator.render(lit, GlobalIlluminationSettings{});
            CHECK(sameBits(illuminator.renderEncoded(lit, GlobalIlluminationSettings{}, encoding),
                           encodeImage(global, encoding)));
        }
    }
    const TetraMesh mesh = makeGradedMesh({4, 4, 4}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 100.0,
                                          [](glm::dvec3 p) { return 0.5 + p.x - 0.4 * p.z; });
    TransferFunction ramp;
    ramp.color = {{0.0, glm::dvec3(0.0, 0.2, 1.0)}, {1.0, glm::dvec3(1.0, 0.5, 0.0)}};
    ramp.opacity = {{0.0, 0.2}, {1.0, 0.7}};
    PbvrRenderer renderer(testExecutor(), mesh, ramp);
    PbvrSettings pbvr;
    pbvr.camera.eye = {0.6, 0.8, 3.0};
    pbvr.width = 24;
    pbvr.height = 20;
    pbvr.subpixelLevel = 3;
    pbvr.particleBudget = 8000;
    pbvr.background = {0.3, 0.2, 0.7, 0.6};
    for (int repetitions : {1, 3}) {
        CAPTURE(repetitions);
        pbvr.repetitions = repetitions;  // 3: the mean divides by 3, on the device
        for (PbvrDepthTest test : {PbvrDepthTest::Auto, PbvrDepthTest::TwoPass32}) {
            pbvr.depthTest = test;  // two-pass: superimposed and converted on the host
            const RgbaImage image = renderer.render(pbvr);
            for (PixelEncoding encoding : {PixelEncoding::Rgba8, PixelEncoding::Half})
                CHECK(sameBits(renderer.renderEncoded(pbvr, encoding), encodeImage(image, encoding)));
        }
    }
}
