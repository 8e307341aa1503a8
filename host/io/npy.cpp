#include "host/io/npy.h"

#include <bit>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <system_error>

#include "host/core/input_error.h"

namespace tierflow {

namespace fs = std::filesystem;

size_t NpyArray::size() const {
    // Saturates instead of wrapping: a shape that overflows size_t can hold no array anyway.
    size_t count = 1;
    for (size_t extent : shape) {
        if (extent != 0 && count > std::numeric_limits<size_t>::max() / extent)
            return std::numeric_limits<size_t>::max();
        count *= extent;
    }
    return count;
}

namespace {

[[noreturn]] void fail(const fs::path &file, const std::string &why) { throw InputError(file.string() + ": " + why); }


/// The value of `key` in the header's Python dict literal, as raw text up to the next top-level
/// comma or closing brace.
std::string dictValue(const fs::path &file, const std::string &header, const std::string &key) {
    size_t at = header.find("'" + key + "'");
    if (at == std::string::npos) at = header.find("\"" + key + "\"");
    if (at == std::string::npos) fail(file, "npy header has no '" + key + "' entry");
    size_t colon = header.find(':', at + key.size() + 2);
    if (colon == std::string::npos) fail(file, "npy header is malformed near '" + key + "'");
    size_t begin = colon + 1;
    while (begin < header.size() && header[begin] == ' ') ++begin;
    int depth = 0;
    size_t end = begin;
    for (; end < header.size(); ++end) {
        const char ch = header[end];
        if (ch == '(') ++depth;
        else if (ch == ')') --depth;
        else if ((ch == ',' || ch == '}') && depth == 0) break;
    }
    if (depth != 0 || end == header.size()) fail(file, "npy header is malformed near '" + key + "'");
    std::string value = header.substr(begin, end - begin);
    while (!value.empty() && value.back() == ' ') value.pop_back();
    return value;
}

std::vector<size_t> parseShape(const fs::path &file, const std::string &text) {
    if (text.size() < 2 || text.front() != '(' || text.back() != ')') fail(file, "npy shape '" + printable(text) + "' is not a tuple");
    std::vector<size_t> shape;
    std::string inner = text.substr(1, text.size() - 2);
    std::stringstream stream(inner);
    std::string item;
    while (std::getline(stream, item, ',')) {
        size_t b = item.find_first_not_of(' '), e = item.find_last_not_of(' ');
        if (b == std::string::npos) continue;  // the trailing comma of (n,)
        item = item.substr(b, e - b + 1);
        if (item.back() == 'L') item.pop_back();  // Python 2 long
        if (item.empty() || item.find_first_not_of("0123456789") != std::string::npos)
            fail(file, "npy shape '" + printable(text) + "' has a non-integer extent");
        errno = 0;
        const unsigned long long extent = std::strtoull(item.c_str(), nullptr, 10);
        if (errno || extent > (1ull << 40)) fail(file, "npy shape '" + printable(text) + "' has an absurd extent");
        shape.push_back(size_t(extent));
    }
    return shape;
}

}  // namespace

NpyArray readNpy(const fs::path &file, bool allowNonFinite) {
    std::ifstream in(file, std::ios::binary);
    if (!in) fail(file, "cannot open for reading");
    char magic[8];
    if (!in.read(magic, 8)) fail(file, "not a .npy file (shorter than its magic)");
    if (std::memcmp(magic, "\x93NUMPY", 6) != 0) fail(file, "not a .npy file (bad magic)");
    const int major = static_cast<unsigned char>(magic[6]);
    if (major < 1 || major > 3) fail(file, "unsupported .npy version " + std::to_string(major));
    uint32_t headerBytes = 0;
    unsigned char length[4] = {0, 0, 0, 0};
    const int lengthBytes = major == 1 ? 2 : 4;
    if (!in.read(reinterpret_cast<char *>(length), lengthBytes)) fail(file, "truncated .npy header");
    for (int i = lengthBytes - 1; i >= 0; --i) headerBytes = (headerBytes << 8) | length[i];
    if (headerBytes > (1u << 20)) fail(file, "npy header length " + std::to_string(headerBytes) + " is absurd");
    std::string header(headerBytes, '\0');
    if (!in.read(header.data(), headerBytes)) fail(file, "truncated .npy header");

    std::string descr = dictValue(file, header, "descr");
    if (descr.size() >= 2 && (descr.front() == '\'' || descr.front() == '"')) descr = descr.substr(1, descr.size() - 2);
    NpyArray array;
    bool bigEndian = false;
    if (descr == "<f4" || descr == "|f4" || descr == "=f4" || descr == ">f4") {
        array.type = NpyType::Float32;
        bigEndian = descr[0] == '>';
    } else if (descr == "<f8" || descr == "|f8" || descr == "=f8" || descr == ">f8") {
        array.type = NpyType::Float64;
        bigEndian = descr[0] == '>';
    } else {
        fail(file, "npy dtype '" + printable(descr) + "' is not supported (use float32 or float64)");
    }
    if (descr[0] == '=' && std::endian::native == std::endian::big) bigEndian = true;
    const std::string order = dictValue(file, header, "fortran_order");
    if (order == "True") fail(file, "npy array is in Fortran order (save it with np.ascontiguousarray)");
    if (order != "False") fail(file, "npy header has fortran_order '" + printable(order) + "'");
    array.shape = parseShape(file, dictValue(file, header, "shape"));

    const size_t count = array.size();
    const size_t width = array.type == NpyType::Float32 ? 4 : 8;
    if (count > (size_t(1) << 36) / width) fail(file, "npy array is too large");
    // The declared size is checked against the file before anything is allocated: a 128-byte
    // file must not make us reserve gigabytes only to report it truncated.
    const std::streamoff dataStart = in.tellg();
    in.seekg(0, std::ios::end);
    const std::streamoff dataBytes = in.tellg() - dataStart;
    in.seekg(dataStart);
    if (!in || dataBytes < 0) fail(file, "cannot read the array data");
    if (size_t(dataBytes) < count * width)
        fail(file, "truncated: the header promises " + std::to_string(count) + " values, the file holds " +
                       std::to_string(size_t(dataBytes) / width));
    if (size_t(dataBytes) > count * width) fail(file, "trailing bytes after the array data");
    std::vector<unsigned char> bytes(count * width);
    if (!in.read(reinterpret_cast<char *>(bytes.data()), std::streamsize(bytes.size())))
        fail(file, "truncated: the header promises " + std::to_string(count) + " values, the file holds " +
                       std::to_string(size_t(in.gcount()) / width));
    const bool swap = bigEndian != (std::endian::native == std::endian::big);
    array.values.resize(count);
    for (size_t i = 0; i < count; ++i) {
        unsigned char *v = &bytes[i * width];
        if (swap)
            for (size_t b = 0; b < width / 2; ++b) std::swap(v[b], v[width - 1 - b]);
        if (width == 4) {
            float value;
            std::memcpy(&value, v, 4);
            array.values[i] = value;
        } else {
            std::memcpy(&array.values[i], v, 8);
        }
        if (!allowNonFinite && !std::isfinite(array.values[i]))
            fail(file, "value " + std::to_string(i) + " is " + (std::isnan(array.values[i]) ? "NaN" : "infinite"));
    }
    return array;
}

void writeNpy(const fs::path &file, const std::vector<size_t> &shape, const std::vector<double> &values,
              NpyType type, OutputBatch *batch) {
    size_t count = 1;
    for (size_t extent : shape) count *= extent;
    if (count != values.size())
        throw std::invalid_argument("writeNpy: shape holds " + std::to_string(count) + " values, given " +
                                    std::to_string(values.size()));
    // numpy's spelling: "()", "(3,)", "(2, 3, 4)".
    std::string shapeText = "(";
    for (size_t i = 0; i < shape.size(); ++i) shapeText += (i ? ", " : "") + std::to_string(shape[i]);
    shapeText += shape.size() == 1 ? ",)" : ")";
    std::string header = std::string("{'descr': '") + (type == NpyType::Float32 ? "<f4" : "<f8") +
                         "', 'fortran_order': False, 'shape': " + shapeText + ", }";
    // Magic (6) + version (2) + length (2) + header + '\n' padded to a multiple of 64.
    const size_t unpadded = 10 + header.size() + 1;
    header.append((64 - unpadded % 64) % 64, ' ');
    header.push_back('\n');
    if (header.size() > 65535) throw std::invalid_argument("writeNpy: header too long");

    writeAtomically(file, "cannot write .npy file", [&](const fs::path &temporary) {
        std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
        if (!out) throw std::runtime_error(errno != 0 ? std::strerror(errno) : "cannot open for writing");
        out.write("\x93NUMPY\x01\x00", 8);
        const unsigned char length[2] = {static_cast<unsigned char>(header.size() & 0xff),
                                         static_cast<unsigned char>(header.size() >> 8)};
        out.write(reinterpret_cast<const char *>(length), 2);
        out.write(header.data(), std::streamsize(header.size()));
        static_assert(std::endian::native == std::endian::little, "the writer assumes a little-endian host");
        if (type == NpyType::Float32) {
            std::vector<float> converted(values.begin(), values.end());
            out.write(reinterpret_cast<const char *>(converted.data()), std::streamsize(converted.size() * 4));
        } else {
            out.write(reinterpret_cast<const char *>(values.data()), std::streamsize(values.size() * 8));
        }
        out.close();
        if (!out) throw std::runtime_error("write failed");
    }, batch);
}

}  // namespace tierflow
