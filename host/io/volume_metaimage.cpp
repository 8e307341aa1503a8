// MetaImage (.mhd with a separate data file, .mha with the data after the header)
//
// "Key = Value" lines up to ElementDataFile, which must come last. Lines are split the way
// MetaIO splits them (at the first '=' or ':', keys case-sensitive, values read into 500-byte
// buffers), so that MetaIO never reads a different size from the one checked here: where the
// two disagree, MetaIO fails on paths that leak memory. Repeated keys, lists of data files,
// file patterns and text data are refused (rare, and each needs its own checks).

#include "host/io/volume_format_support.h"

#include <vtkImageData.h>
#include <vtkMetaImageReader.h>
#include <vtkNew.h>

#include <cmath>
#include <fstream>

namespace tierflow::volume_format {

namespace {

std::optional<ScalarType> metaType(const std::string &name) {
    if (name == "MET_UCHAR") return ScalarType::UInt8;
    if (name == "MET_CHAR") return ScalarType::Int8;
    if (name == "MET_USHORT") return ScalarType::UInt16;
    if (name == "MET_SHORT") return ScalarType::Int16;
    if (name == "MET_UINT") return ScalarType::UInt32;
    if (name == "MET_INT") return ScalarType::Int32;
    if (name == "MET_FLOAT") return ScalarType::Float32;
    if (name == "MET_DOUBLE") return ScalarType::Float64;
    return std::nullopt;
}

std::optional<bool> metaBool(std::string_view text) {
    const std::string value(trim(text));
    if (value == "True" || value == "true" || value == "TRUE" || value == "T" || value == "1") return true;
    if (value == "False" || value == "false" || value == "FALSE" || value == "F" || value == "0") return false;
    return std::nullopt;
}

}  // namespace

// Over 150 lines, kept whole on purpose: the checks follow MetaIO's own order of reading the header
// (lines, then NDims before the per-axis fields, then the data file and its size), and each check
// depends on what the ones before it established.
Volume readMetaImage(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    constexpr uintmax_t maxHeaderBytes = 1 << 20;
    const std::vector<unsigned char> bytes = readBytes(file, 0, size_t(std::min(fileSize, maxHeaderBytes)));
    const std::string_view text(reinterpret_cast<const char *>(bytes.data()), bytes.size());

    std::vector<std::pair<std::string, std::string>> entries;  // key, value
    std::optional<uintmax_t> dataOffset;
    size_t position = 0;
    for (int lineNumber = 1; position < text.size() && !dataOffset; ++lineNumber) {
        const size_t newline = text.find('\n', position);
        const std::string_view line = trim(text.substr(position, newline == text.npos ? text.npos : newline - position));
        position = newline == text.npos ? text.size() : newline + 1;
        if (line.find('\0') != std::string_view::npos)
            fail(file, "header line " + std::to_string(lineNumber) + " contains a NUL byte");
        if (line.empty()) continue;
        const std::string where = "header line " + std::to_string(lineNumber) + ": ";
        if (line.size() > 400) fail(file, where + "longer than MetaIO's 500-byte line buffer allows");
        const size_t separator = line.find_first_of("=:");
        if (separator == std::string_view::npos) fail(file, where + "expected 'Key = Value', got " + excerpt(line));
        const std::string key(trim(line.substr(0, separator)));
        // MetaIO copies string fields (Comment, Name, ObjectSubType, AnatomicalOrientation, ...)
        // into 255-byte buffers without a bound: a longer value overflows them (issue 14).
        if (trim(line.substr(separator + 1)).size() > 254)
            fail(file, where + "value of " + excerpt(key) + " is longer than MetaIO's 255-byte field buffers allow");
        for (const auto &entry : entries)
            if (entry.first == key) fail(file, where + "key " + excerpt(key) + " repeats");
        entries.emplace_back(key, std::string(trim(line.substr(separator + 1))));
        if (key == "ElementDataFile") dataOffset = position;
    }
    if (!dataOffset) fail(file, "not a MetaImage header: no ElementDataFile line in the first " + std::to_string(text.size()) + " bytes");
    const auto find = [&](const std::string &key) -> std::optional<std::string> {
        for (const auto &entry : entries)
            if (entry.first == key) return entry.second;
        return std::nullopt;
    };
    const auto numbers = [&](const std::string &key, size_t count) -> std::optional<std::vector<double>> {
        const auto value = find(key);
        if (!value) return std::nullopt;
        const auto words = splitWords(*value);
        if (words.size() != count)
            fail(file, key + " has " + std::to_string(words.size()) + " values but NDims is " + std::to_string(count));
        std::vector<double> result;
        for (const auto &word : words) {
            const auto number = parseNumber(word);
            if (!number) fail(file, key + " value " + excerpt(word) + " is not a number");
            result.push_back(*number);
        }
        return result;
    };

    if (const auto objectType = find("ObjectType"); objectType && *objectType != "Image")
        fail(file, "ObjectType is " + excerpt(*objectType) + ", expected Image");
    const auto ndimsText = find("NDims");
    if (!ndimsText) fail(file, "header has no NDims");
    const auto ndims = parseInteger(*ndimsText);
    if (!ndims || *ndims < 1 || *ndims > 3) fail(file, "NDims " + excerpt(*ndimsText) + ": only 1 to 3 dimensions are supported");
    const size_t axes = size_t(*ndims);
    // MetaIO sizes the per-axis fields by NDims when it meets them, so NDims must come first.
    const auto indexOf = [&](const std::string &key) {
        for (size_t i = 0; i < entries.size(); ++i)
            if (entries[i].first == key) return i;
        return entries.size();
    };
    for (const char *key : {"DimSize", "ElementSpacing", "ElementSize", "Offset", "Origin", "Position"})
        if (indexOf(key) < indexOf("NDims")) fail(file, std::string(key) + " comes before NDims");

    const auto dimSizeText = find("DimSize");
    if (!dimSizeText) fail(file, "header has no DimSize");
    std::vector<int64_t> sizes;
    for (const auto &word : splitWords(*dimSizeText)) {
        const auto size = parseInteger(word);
        if (!size) fail(file, "DimSize value " + excerpt(word) + " is not an integer");
        sizes.push_back(*size);
    }
    if (sizes.size() != axes)
        fail(file, "DimSize has " + std::to_string(sizes.size()) + " values but NDims is " + std::to_string(axes));

    const auto typeText = find("ElementType");
    if (!typeText) fail(file, "header has no ElementType");
    const auto type = metaType(*typeText);
    if (!type) fail(file, "unsupported ElementType " + excerpt(*typeText));
    if (const auto channels = find("ElementNumberOfChannels"); channels && parseInteger(*channels) != int64_t(1))
        fail(file, "ElementNumberOfChannels is " + excerpt(*channels) + "; only single-component volumes are supported");
    if (const auto binary = find("BinaryData"); binary && metaBool(*binary) != true)
        fail(file, "BinaryData is " + excerpt(*binary) + "; only binary data is supported");

    Grid grid;
    grid.type = *type;
    grid.dims = checkDims(file, sizes);
    auto spacing = numbers("ElementSpacing", axes);
    if (!spacing) spacing = numbers("ElementSize", axes);
    auto origin = numbers("Offset", axes);
    if (!origin) origin = numbers("Origin", axes);
    if (!origin) origin = numbers("Position", axes);
    for (size_t axis = 0; axis < axes; ++axis) {
        if (spacing) grid.spacing[int(axis)] = (*spacing)[axis];
        if (origin) grid.origin[int(axis)] = (*origin)[axis];
    }
    checkSpacingAndOrigin(file, grid);

    // MetaIO swaps bytes itself; the flags are checked only so that malformed values are refused.
    for (const char *key : {"BinaryDataByteOrderMSB", "ElementByteOrderMSB"})
        if (const auto value = find(key); value && !metaBool(*value))
            fail(file, std::string(key) + " is " + excerpt(*value) + ", expected True or False");
    bool compressed = false;
    if (const auto value = find("CompressedData")) {
        const auto flag = metaBool(*value);
        if (!flag) fail(file, "CompressedData is " + excerpt(*value) + ", expected True or False");
        compressed = *flag;
    }
    std::optional<int64_t> headerSize;
    if (const auto value = find("HeaderSize")) {
        headerSize = parseInteger(*value);
        if (!headerSize || *headerSize < -1) fail(file, "HeaderSize " + excerpt(*value) + " is not an integer >= -1");
    }

    // Where the samples are: after the header (LOCAL) or in the named file.
    const std::string dataName = *find("ElementDataFile");
    fs::path dataFile = file;
    uintmax_t offset = *dataOffset;
    uintmax_t dataSize = fileSize;
    if (dataName == "LOCAL" || dataName == "Local" || dataName == "local") {
        if (headerSize && *headerSize != 0) fail(file, "HeaderSize with ElementDataFile = LOCAL is not supported");
    } else {
        if (dataName.empty() || dataName.rfind("LIST", 0) == 0 || dataName.find('%') != std::string::npos ||
            splitWords(dataName).size() != 1)
            fail(file, "ElementDataFile " + excerpt(dataName) + ": only LOCAL or a single file name is supported");
        const fs::path named{dataName};
        dataFile = named.is_absolute() ? named : file.parent_path() / named;
        dataSize = requireDataFile(file, dataFile);
        offset = 0;
        if (headerSize && *headerSize == -1) {
            if (compressed) fail(file, "HeaderSize = -1 with compressed data is not supported");
            // MetaIO's convention for "skip whatever header precedes the data": it ends the file.
            if (dataSize < grid.dataBytes()) failTruncated(file, grid, dataSize, "data");
            offset = dataSize - grid.dataBytes();
        } else if (headerSize) {
            offset = uintmax_t(*headerSize);
        }
    }
    const uintmax_t available = dataSize - std::min(dataSize, offset);
    if (!compressed) {
        if (available < grid.dataBytes()) failTruncated(file, grid, available, "data");
    } else {
        // Without CompressedDataSize MetaIO inflates a wrong length, says so on stderr only, and
        // hands back unfilled samples (issue 14): the size is required.
        const auto value = find("CompressedDataSize");
        if (!value) fail(file, "CompressedData = True needs a CompressedDataSize line (MetaIO cannot read it without)");
        const auto stated = parseInteger(*value);
        if (!stated || *stated < 0) fail(file, "CompressedDataSize " + excerpt(*value) + " is not a size");
        if (uint64_t(*stated) > available)
            fail(file, "truncated: CompressedDataSize is " + std::to_string(*stated) + " but only " +
                           std::to_string(available) + " bytes follow");
        const uint64_t compressedBytes = uint64_t(*stated);
        const uint64_t inflated = inflatedLength(dataFile, offset, compressedBytes, grid.dataBytes());
        if (inflated < grid.dataBytes()) failTruncated(file, grid, inflated, "decompressed data");
    }

    return readThroughVtk<vtkMetaImageReader>(file, grid, ShapeCheck::Exact);
}

}  // namespace tierflow::volume_format
