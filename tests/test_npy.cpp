// NumPy .npy reading and writing (host/io/npy.h): round trips in both dtypes, numpy's own header
// spelling, and the bad files project-k must refuse with a message naming the file.

#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "host/core/input_error.h"
#include "host/io/npy.h"
#include "support.h"

using namespace tierflow;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string &name) { return scratchFile("tierflow_test_npy", name); }

/// A file with a hand-written header (format 1.0) and `payload` bytes after it.
fs::path rawNpy(const std::string &name, const std::string &header, const std::string &payload,
                const std::string &magic = std::string("\x93NUMPY\x01\x00", 8)) {
    fs::path file = scratch(name);
    std::ofstream out(file, std::ios::binary);
    out.write(magic.data(), std::streamsize(magic.size()));
    const unsigned char length[2] = {static_cast<unsigned char>(header.size() & 0xff),
                                     static_cast<unsigned char>(header.size() >> 8)};
    out.write(reinterpret_cast<const char *>(length), 2);
    out << header << payload;
    return file;
}

std::string floats(std::vector<float> values) {
    return std::string(reinterpret_cast<const char *>(values.data()), values.size() * sizeof(float));
}

void checkRefused(const fs::path &file, const std::string &needle) {
    INFO(file.string() << " should fail with '" << needle << "'");
    try {
        readNpy(file);
        FAIL("no error");
    } catch (const InputError &error) {
        const std::string message = error.what();
        CHECK(message.find(file.string()) != std::string::npos);
        CHECK_MESSAGE(message.find(needle) != std::string::npos, message);
    }
}

}  // namespace

TEST_CASE("npy: round trips float32 and float64 in shapes (P L 3) and (P)" * doctest::timeout(10)) {
    std::vector<double> values;
    for (int i = 0; i < 2 * 5 * 3; ++i) values.push_back(std::sin(i) * 1e3 + 0.1 * i);
    for (NpyType type : {NpyType::Float32, NpyType::Float64}) {
        const fs::path file = scratch(type == NpyType::Float32 ? "cube32.npy" : "cube64.npy");
        writeNpy(file, {2, 5, 3}, values, type);
        // numpy's readers want the data 64-byte aligned.
        CHECK((fs::file_size(file) - values.size() * (type == NpyType::Float32 ? 4 : 8)) % 64 == 0);
        NpyArray back = readNpy(file);
        CHECK(back.shape == std::vector<size_t>{2, 5, 3});
        CHECK(back.type == type);
        for (size_t i = 0; i < values.size(); ++i)
            CHECK(back.values[i] == (type == NpyType::Float32 ? double(float(values[i])) : values[i]));
    }
    const fs::path flat = scratch("flat.npy");
    writeNpy(flat, {4}, {0.0, 0.25, 0.5, 1.0}, NpyType::Float64);
    NpyArray back = readNpy(flat);
    CHECK(back.shape == std::vector<size_t>{4});
    CHECK(back.values == std::vector<double>{0.0, 0.25, 0.5, 1.0});
}

TEST_CASE("npy: reads numpy's header spellings and big-endian data" * doctest::timeout(10)) {
    const fs::path spaced = rawNpy("spaced.npy", "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }          \n",
                                   floats({1.5f, -2.0f}));
    CHECK(readNpy(spaced).values == std::vector<double>{1.5, -2.0});
    std::string big = floats({1.5f});
    std::swap(big[0], big[3]);
    std::swap(big[1], big[2]);
    const fs::path swapped = rawNpy("big.npy", "{'descr': '>f4', 'fortran_order': False, 'shape': (1, 1), }\n", big);
    CHECK(readNpy(swapped).values == std::vector<double>{1.5});
}

TEST_CASE("npy: refuses bad files with a message naming the file" * doctest::timeout(10)) {
    const std::string good = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n";
    checkRefused(rawNpy("magic.npy", good, floats({1, 2}), std::string("\x93NUMPX\x01\x00", 8)), "bad magic");
    checkRefused(rawNpy("version.npy", good, floats({1, 2}), std::string("\x93NUMPY\x07\x00", 8)), "version");
    checkRefused(rawNpy("int.npy", "{'descr': '<i4', 'fortran_order': False, 'shape': (2,), }\n", floats({1, 2})),
                 "dtype");
    checkRefused(rawNpy("fortran.npy", "{'descr': '<f4', 'fortran_order': True, 'shape': (2,), }\n", floats({1, 2})),
                 "Fortran");
    checkRefused(rawNpy("short.npy", good, floats({1})), "truncated");
    checkRefused(rawNpy("long.npy", good, floats({1, 2, 3})), "trailing");
    checkRefused(rawNpy("nan.npy", good, floats({1, std::nanf("")})), "NaN");
    checkRefused(rawNpy("shape.npy", "{'descr': '<f4', 'fortran_order': False, 'shape': (2,x), }\n", floats({1, 2})),
                 "shape");
    checkRefused(rawNpy("noshape.npy", "{'descr': '<f4', 'fortran_order': False, }\n", floats({1, 2})), "shape");
    checkRefused(scratch("missing.npy"), "cannot open");
    const fs::path tiny = scratch("tiny.npy");
    std::ofstream(tiny) << "\x93NU";
    checkRefused(tiny, "magic");
}

// Issue 14, findings 7 and 10: a small file whose header declares a huge shape is refused before
// anything is allocated (32 GB here: allocating first would fail or exhaust memory), a shape
// whose product overflows size_t does not wrap, and header text is never echoed raw.
TEST_CASE("npy: declared sizes are checked against the file before allocating" * doctest::timeout(10)) {
    checkRefused(rawNpy("huge.npy", "{'descr': '<f4', 'fortran_order': False, 'shape': (8000000000,), }\n",
                        floats({1, 2})),
                 "truncated: the header promises 8000000000 values, the file holds 2");
    NpyArray wrapping;
    wrapping.shape = {size_t(1) << 40, size_t(1) << 40, size_t(1) << 40};
    CHECK(wrapping.size() == std::numeric_limits<size_t>::max());
    checkRefused(rawNpy("wrap.npy",
                        "{'descr': '<f4', 'fortran_order': False, 'shape': (1099511627776, 1099511627776, 16), }\n",
                        floats({1, 2})),
                 "too large");

    const fs::path forged =
        rawNpy("forged.npy", "{'descr': '<i4\ntierflow: error: forged', 'fortran_order': False, 'shape': (2,), }\n",
               floats({1, 2}));
    try {
        readNpy(forged);
        FAIL("no error");
    } catch (const InputError &error) {
        const std::string message = error.what();
        CHECK(message.find('\n') == std::string::npos);
        CHECK(message.find("dtype") != std::string::npos);
    }
}
