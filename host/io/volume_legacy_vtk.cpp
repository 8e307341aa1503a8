// Legacy VTK structured points (.vtk)
//
// "# vtk DataFile Version", a title, ASCII|BINARY, "DATASET STRUCTURED_POINTS", DIMENSIONS,
// SPACING (or ASPECT_RATIO) and ORIGIN in any order, "POINT_DATA n", then the first attribute
// must be "SCALARS name type [1]" with "LOOKUP_TABLE name". Binary samples are big-endian and
// start after the end of the LOOKUP_TABLE line; keywords are case-insensitive, as in VTK.

#include "host/io/volume_format_support.h"

#include <vtkNew.h>
#include <vtkStructuredPoints.h>
#include <vtkStructuredPointsReader.h>

#include <cctype>
#include <cmath>

namespace tierflow::volume_format {

namespace {

std::optional<ScalarType> legacyType(const std::string &name) {
    if (name == "unsigned_char") return ScalarType::UInt8;
    if (name == "char" || name == "signed_char") return ScalarType::Int8;
    if (name == "unsigned_short") return ScalarType::UInt16;
    if (name == "short") return ScalarType::Int16;
    if (name == "unsigned_int") return ScalarType::UInt32;
    if (name == "int") return ScalarType::Int32;
    if (name == "float") return ScalarType::Float32;
    if (name == "double") return ScalarType::Float64;
    return std::nullopt;
}

/// Whitespace-separated words of the header with the byte offset after each.
class LegacyTokens {
  public:
    LegacyTokens(const fs::path &file, std::string_view text, size_t start) : file_(file), text_(text), position_(start) {}
    std::string next(const char *what) {
        while (position_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[position_]))) ++position_;
        const size_t begin = position_;
        while (position_ < text_.size() && !std::isspace(static_cast<unsigned char>(text_[position_]))) ++position_;
        if (begin == position_) fail(file_, std::string("truncated header: expected ") + what);
        return std::string(text_.substr(begin, position_ - begin));
    }
    double number(const char *what) {
        const std::string word = next(what);
        const auto value = parseNumber(word);
        if (!value) fail(file_, std::string(what) + " " + excerpt(word) + " is not a number");
        return *value;
    }
    int64_t integer(const char *what) {
        const std::string word = next(what);
        const auto value = parseInteger(word);
        if (!value) fail(file_, std::string(what) + " " + excerpt(word) + " is not an integer");
        return *value;
    }
    size_t position() const { return position_; }

  private:
    const fs::path &file_;
    std::string_view text_;
    size_t position_;
};

}  // namespace

Volume readLegacyVtk(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    // The header is a few short lines; VTK reads lines of at most 256 characters.
    constexpr uintmax_t maxHeaderBytes = 1 << 16;
    const std::vector<unsigned char> bytes = readBytes(file, 0, size_t(std::min(fileSize, maxHeaderBytes)));
    const std::string_view text(reinterpret_cast<const char *>(bytes.data()), bytes.size());

    const auto lineAt = [&](size_t &position) {
        const size_t newline = text.find('\n', position);
        if (newline == text.npos) fail(file, "truncated header: fewer than 3 lines");
        const std::string_view line = text.substr(position, newline - position);
        position = newline + 1;
        return line;
    };
    size_t position = 0;
    if (lowercase(std::string(trim(lineAt(position)))).rfind("# vtk datafile version", 0) != 0)
        fail(file, "not a legacy VTK file: the first line is not '# vtk DataFile Version ...'");
    lineAt(position);  // title
    const std::string format = lowercase(std::string(trim(lineAt(position))));
    const bool binary = format.rfind("binary", 0) == 0;
    if (!binary && format.rfind("ascii", 0) != 0) fail(file, "third line is " + excerpt(format) + ", expected ASCII or BINARY");

    LegacyTokens tokens(file, text, position);
    if (lowercase(tokens.next("DATASET")) != "dataset") fail(file, "expected DATASET after the file type");
    const std::string dataset = tokens.next("a dataset type");
    if (lowercase(dataset) != "structured_points")
        fail(file, "dataset is " + excerpt(dataset) + "; only STRUCTURED_POINTS is supported");

    Grid grid;
    std::optional<std::vector<int64_t>> sizes;
    while (true) {
        const std::string keyword = lowercase(tokens.next("POINT_DATA"));
        if (keyword == "dimensions") {
            sizes = std::vector<int64_t>{};
            for (int axis = 0; axis < 3; ++axis) sizes->push_back(tokens.integer("dimension"));
        } else if (keyword == "spacing" || keyword == "aspect_ratio") {
            for (int axis = 0; axis < 3; ++axis) grid.spacing[axis] = tokens.number("spacing");
        } else if (keyword == "origin") {
            for (int axis = 0; axis < 3; ++axis) grid.origin[axis] = tokens.number("origin");
        } else if (keyword == "point_data") {
            break;
        } else {
            fail(file, "unexpected " + excerpt(keyword) + " before POINT_DATA (field and cell data are not supported)");
        }
    }
    if (!sizes) fail(file, "no DIMENSIONS before POINT_DATA");
    grid.dims = checkDims(file, *sizes);
    checkSpacingAndOrigin(file, grid);
    const int64_t points = tokens.integer("point count");
    if (points < 0 || uint64_t(points) != grid.voxels())
        fail(file, "POINT_DATA " + std::to_string(points) + " does not match DIMENSIONS " + grid.shape() + " (" +
                       std::to_string(grid.voxels()) + " points)");
    const std::string attribute = lowercase(tokens.next("SCALARS"));
    if (attribute != "scalars") fail(file, "first point attribute is " + excerpt(attribute) + "; expected SCALARS");
    tokens.next("a scalar name");
    const std::string typeName = lowercase(tokens.next("a scalar type"));
    const auto type = legacyType(typeName);
    if (!type) fail(file, "unsupported scalar type " + excerpt(typeName));
    grid.type = *type;
    std::string word = lowercase(tokens.next("LOOKUP_TABLE"));
    if (word != "lookup_table") {
        if (parseInteger(word) != int64_t(1))
            fail(file, "SCALARS with " + excerpt(word) + " components; only single-component volumes are supported");
        word = lowercase(tokens.next("LOOKUP_TABLE"));
    }
    if (word != "lookup_table") fail(file, "expected LOOKUP_TABLE after SCALARS, got " + excerpt(word));
    tokens.next("a lookup table name");

    // VTK reads the rest of the LOOKUP_TABLE line, then the samples.
    size_t dataStart = tokens.position();
    const size_t lineEnd = text.find('\n', dataStart);
    if (lineEnd == text.npos) fail(file, "truncated: no data after LOOKUP_TABLE");
    if (!trim(text.substr(dataStart, lineEnd - dataStart)).empty())
        fail(file, "unexpected text after the LOOKUP_TABLE name");
    dataStart = lineEnd + 1;
    const uintmax_t available = fileSize - dataStart;
    if (binary) {
        if (available < grid.dataBytes()) failTruncated(file, grid, available, "data");
    } else {
        // Count the values that follow before VTK allocates for them.
        std::ifstream input(file, std::ios::binary);
        input.seekg(std::streamoff(dataStart));
        uint64_t count = 0;
        for (std::string value; count < grid.voxels() && input >> value;) ++count;
        if (count < grid.voxels())
            fail(file, "truncated: header says " + grid.shape() + " (" + std::to_string(grid.voxels()) +
                           " samples) but only " + std::to_string(count) + " ascii values follow");
    }

    return readThroughVtk<vtkStructuredPointsReader>(file, grid, ShapeCheck::Exact);
}

}  // namespace tierflow::volume_format
