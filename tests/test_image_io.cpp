// Image writers: PNG (8-bit, straight alpha) and EXR (half, premultiplied) round trips, and
// the all-or-nothing write through a temporary file.

#include "host/io/image_io.h"
#include "host/core/input_error.h"
#include "host/io/atomic_file.h"

#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace tierflow;

namespace {

/// A fresh folder per test case, removed afterwards.
struct ScratchFolder {
    std::filesystem::path path;
    explicit ScratchFolder(const std::string &name)
        : path(std::filesystem::temp_directory_path() /
               ("tierflow-test-image-io-" + name + "-" + std::to_string(::getpid()))) {
        std::filesystem::remove_all(path);
        std::filesystem::create_directories(path);
    }
    ~ScratchFolder() {
        std::error_code ignored;
        std::filesystem::remove_all(path, ignored);
    }
    /// Names in the folder, to show that no temporary was left behind.
    std::vector<std::string> entries() const {
        std::vector<std::string> names;
        for (const auto &entry : std::filesystem::directory_iterator(path))
            names.push_back(entry.path().filename().string());
        return names;
    }
};

/// An image whose pixels differ everywhere, so a flipped or transposed image cannot pass.
RgbaImage randomImage(int width, int height, bool opaque, unsigned seed) {
    std::mt19937 generator(seed);
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    RgbaImage image(width, height);
    for (glm::vec4 &pixel : image.pixels) {
        const float alpha = opaque ? 1.0f : unit(generator);
        pixel = glm::vec4(unit(generator) * alpha, unit(generator) * alpha, unit(generator) * alpha, alpha);
    }
    return image;
}

}  // namespace

TEST_CASE("PNG round trip of opaque pixels is within 1/255" * doctest::timeout(30)) {
    ScratchFolder folder("png-opaque");
    const RgbaImage image = randomImage(37, 23, true, 1234u);
    const std::filesystem::path file = folder.path / "opaque.png";
    writePng(image, file);
    const RgbaImage back = readPng(file);
    REQUIRE(back.width == image.width);
    REQUIRE(back.height == image.height);
    float worst = 0.0f;
    for (size_t i = 0; i < image.pixels.size(); ++i)
        for (int c = 0; c < 4; ++c)
            worst = std::max(worst, std::abs(back.pixels[i][c] - image.pixels[i][c]));
    CHECK(worst <= 1.0f / 255.0f);
    // Rounding, not truncation: half a step at most (plus float noise).
    CHECK(worst <= 0.5f / 255.0f + 1e-6f);
    CHECK(back.at(0, 0).a == 1.0f);
}

TEST_CASE("PNG stores straight alpha: translucent pixels come back premultiplied" * doctest::timeout(30)) {
    ScratchFolder folder("png-alpha");
    RgbaImage image(4, 2);
    image.at(0, 0) = glm::vec4(0.25f, 0.1f, 0.0f, 0.5f);    // straight (0.5, 0.2, 0)
    image.at(1, 0) = glm::vec4(0.02f, 0.01f, 0.03f, 0.04f);  // faint: straight (0.5, 0.25, 0.75)
    image.at(2, 0) = glm::vec4(0.7f, 0.3f, 0.2f, 0.0f);     // alpha 0: no colour survives
    image.at(3, 0) = glm::vec4(0.0f);
    image.at(0, 1) = glm::vec4(2.0f, -1.0f, 0.5f, 1.0f);    // out of range: clamped
    image.at(1, 1) = glm::vec4(0.9f, 0.9f, 0.9f, 0.6f);     // emission beyond alpha: straight > 1, clamped
    image.at(2, 1) = glm::vec4(0.1f, 0.2f, 0.3f, 1.5f);     // alpha > 1 clamps to opaque
    image.at(3, 1) = glm::vec4(std::nanf(""), 0.5f, 0.5f, 1.0f);
    const std::filesystem::path file = folder.path / "alpha.png";
    writePng(image, file);
    const RgbaImage back = readPng(file);

    // Each 8-bit channel is within half a step; premultiplying adds at most the alpha's error.
    const float tolerance = 1.0f / 255.0f + 1e-6f;
    auto checkPixel = [&](int x, int y, glm::vec4 expected) {
        CAPTURE(x);
        CAPTURE(y);
        for (int c = 0; c < 4; ++c) {
            CAPTURE(c);
            CHECK(std::abs(back.at(x, y)[c] - expected[c]) <= tolerance);
        }
    };
    checkPixel(0, 0, {0.25f, 0.1f, 0.0f, 0.5f});
    checkPixel(1, 0, {0.02f, 0.01f, 0.03f, 0.04f});
    CHECK(back.at(2, 0) == glm::vec4(0.0f));
    CHECK(back.at(3, 0) == glm::vec4(0.0f));
    checkPixel(0, 1, {1.0f, 0.0f, 0.5f, 1.0f});
    checkPixel(1, 1, {0.6f, 0.6f, 0.6f, 0.6f});
    checkPixel(2, 1, {0.1f, 0.2f, 0.3f, 1.0f});
    checkPixel(3, 1, {0.0f, 0.5f, 0.5f, 1.0f});
}

TEST_CASE("EXR round trip keeps premultiplied values within half precision" * doctest::timeout(30)) {
    ScratchFolder folder("exr");
    RgbaImage image = randomImage(19, 11, false, 99u);
    image.at(0, 0) = glm::vec4(3.5f, 1000.0f, 0.001f, 1.0f);  // HDR values pass through unclamped
    image.at(1, 0) = glm::vec4(0.2f, 0.1f, 0.05f, 0.0f);      // premultiplied emission with alpha 0 survives
    image.at(2, 0) = glm::vec4(0.0f);
    const std::filesystem::path file = folder.path / "image.exr";
    writeExr(image, file);
    const RgbaImage back = readExr(file);
    REQUIRE(back.width == image.width);
    REQUIRE(back.height == image.height);
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x)
            for (int c = 0; c < 4; ++c) {
                const float expected = image.at(x, y)[c];
                const float actual = back.at(x, y)[c];
                // Half has an 11-bit significand: relative error 2^-11 ~ 4.9e-4 for normal values;
                // below 2^-14 it is subnormal, so an absolute floor covers tiny values.
                CAPTURE(x);
                CAPTURE(y);
                CAPTURE(c);
                CHECK(std::abs(actual - expected) <= std::max(1e-3f * std::abs(expected), 1e-7f));
            }
    CHECK(back.at(2, 0) == glm::vec4(0.0f));
    CHECK(back.at(1, 0).r > 0.19f);
}

TEST_CASE("writeImage chooses the format by extension" * doctest::timeout(30)) {
    ScratchFolder folder("by-extension");
    const RgbaImage image = randomImage(5, 3, true, 7u);
    writeImage(image, folder.path / "a.png");
    writeImage(image, folder.path / "b.PNG");
    writeImage(image, folder.path / "c.exr");
    CHECK(readPng(folder.path / "a.png").width == 5);
    CHECK(readPng(folder.path / "b.PNG").height == 3);
    CHECK(readExr(folder.path / "c.exr").width == 5);
    // Each reader rejects the other format, naming the file.
    const std::filesystem::path exr = folder.path / "c.exr";
    CHECK_THROWS_WITH_AS(readPng(exr), doctest::Contains(exr.string().c_str()), InputError);
    const std::filesystem::path png = folder.path / "a.png";
    CHECK_THROWS_WITH_AS(readExr(png), doctest::Contains(png.string().c_str()), InputError);

    const std::filesystem::path unknown = folder.path / "d.jpg";
    CHECK_THROWS_WITH_AS(writeImage(image, unknown), doctest::Contains(unknown.string().c_str()), InputError);
    CHECK_THROWS_AS(writeImage(image, folder.path / "no-extension"), InputError);
    CHECK_FALSE(std::filesystem::exists(unknown));
    CHECK(folder.entries().size() == 3);
}

TEST_CASE("writes are all or nothing" * doctest::timeout(30)) {
    ScratchFolder folder("atomic");
    const RgbaImage image = randomImage(8, 8, true, 3u);

    SUBCASE("into a folder that does not exist: an InputError naming the file, and no file") {
        for (const char *name : {"missing/out.png", "missing/out.exr"}) {
            const std::filesystem::path file = folder.path / name;
            CHECK_THROWS_WITH_AS(writeImage(image, file), doctest::Contains(file.string().c_str()), InputError);
            CHECK_FALSE(std::filesystem::exists(file));
            CHECK_FALSE(std::filesystem::exists(file.parent_path()));
        }
        CHECK(folder.entries().empty());
    }
    SUBCASE("onto a folder: the rename fails and the temporary is removed") {
        for (const char *name : {"taken.png", "taken.exr"}) {
            const std::filesystem::path file = folder.path / name;
            std::filesystem::create_directory(file);
            std::ofstream(file / "keep") << "x";
            CHECK_THROWS_WITH_AS(writeImage(image, file), doctest::Contains(file.string().c_str()), InputError);
            CHECK(std::filesystem::is_directory(file));
        }
        CHECK(folder.entries().size() == 2);  // the two folders, no "*.tmp-*" beside them
    }
    SUBCASE("a successful write replaces the old file and leaves no temporary") {
        const std::filesystem::path file = folder.path / "image.png";
        std::ofstream(file) << "not yet an image";
        writePng(image, file);
        CHECK(readPng(file).width == 8);
        writeExr(image, folder.path / "image.exr");
        const std::vector<std::string> names = folder.entries();
        CHECK(names.size() == 2);
        for (const std::string &name : names)
            CHECK(name.find(".tmp-") == std::string::npos);
    }
    SUBCASE("the image is written beside the target and renamed over it") {
        // Observable through a symlink: rename replaces the link itself, while writing in
        // place would go through it and clobber the file it points to.
        const std::filesystem::path original = folder.path / "original.png";
        std::ofstream(original) << "keep me";
        const std::filesystem::path link = folder.path / "link.png";
        std::filesystem::create_symlink(original, link);
        writePng(image, link);
        CHECK_FALSE(std::filesystem::is_symlink(link));
        CHECK(readPng(link).width == 8);
        CHECK(std::filesystem::file_size(original) == 7);
    }
    SUBCASE("an empty image is refused before anything is written") {
        const std::filesystem::path file = folder.path / "empty.png";
        CHECK_THROWS_WITH_AS(writePng(RgbaImage(), file), doctest::Contains(file.string().c_str()), InputError);
        CHECK_THROWS_AS(writeExr(RgbaImage(0, 4), folder.path / "empty.exr"), InputError);
        CHECK(folder.entries().empty());
    }
}

TEST_CASE("an output batch renames all its files or leaves none" * doctest::timeout(30)) {
    ScratchFolder folder("batch");
    const RgbaImage image = randomImage(8, 8, true, 5u);
    SUBCASE("committed: every file in place, no temporary") {
        OutputBatch batch;
        writeTextAtomically(folder.path / "stats.json", "{}\n", "statistics", &batch);
        writeImage(image, folder.path / "image.png", &batch);
        CHECK_FALSE(std::filesystem::exists(folder.path / "image.png"));  // not before commit()
        batch.commit();
        CHECK(readPng(folder.path / "image.png").width == 8);
        CHECK(std::filesystem::file_size(folder.path / "stats.json") == 3);
        CHECK(folder.entries().size() == 2);
        CHECK(registeredTemporaries().empty());
    }
    SUBCASE("a rename that fails removes the files renamed before it") {
        std::filesystem::create_directory(folder.path / "taken.png");
        {
            OutputBatch batch;
            writeTextAtomically(folder.path / "stats.json", "{}\n", "statistics", &batch);
            writeImage(image, folder.path / "taken.png", &batch);
            const std::string taken = (folder.path / "taken.png").string();
            CHECK_THROWS_WITH_AS(batch.commit(), doctest::Contains(taken.c_str()), InputError);
        }
        CHECK(folder.entries() == std::vector<std::string>{"taken.png"});
        CHECK(registeredTemporaries().empty());
    }
    SUBCASE("never committed: the temporaries go with the batch") {
        {
            OutputBatch batch;
            writeImage(image, folder.path / "image.exr", &batch);
            CHECK(registeredTemporaries().size() == 1);
        }
        CHECK(folder.entries().empty());
        CHECK(registeredTemporaries().empty());
    }
}

TEST_CASE("SIGTERM and SIGINT during a write unlink the temporaries" * doctest::timeout(30)) {
    ScratchFolder folder("signal");
    for (int signal : {SIGTERM, SIGINT}) {
        const std::filesystem::path target = folder.path / "out.png";
        const pid_t child = ::fork();
        REQUIRE(child >= 0);
        if (child == 0) {
            // As tierflow's main does, from the default dispositions doctest replaced with its own
            // crash reporter; the signal arrives while the temporary is half written.
            ::signal(SIGTERM, SIG_DFL);
            ::signal(SIGINT, SIG_DFL);
            removeTemporariesOnSignals();
            try {
                writeAtomically(target, "cannot write", [signal](const std::filesystem::path &temporary) {
                    std::ofstream(temporary) << "half an image";
                    ::raise(signal);
                });
            } catch (...) {
            }
            ::_exit(0);  // not reached: the signal's default action ends the child
        }
        int status = 0;
        REQUIRE(::waitpid(child, &status, 0) == child);
        CHECK(WIFSIGNALED(status));
        CHECK(WTERMSIG(status) == signal);
        CHECK(folder.entries().empty());
    }
}

TEST_CASE("readers name a missing file" * doctest::timeout(30)) {
    ScratchFolder folder("missing");
    const std::filesystem::path file = folder.path / "absent.png";
    CHECK_THROWS_WITH_AS(readPng(file), doctest::Contains(file.string().c_str()), InputError);
    const std::filesystem::path exr = folder.path / "absent.exr";
    CHECK_THROWS_WITH_AS(readExr(exr), doctest::Contains(exr.string().c_str()), InputError);
}
