// NRRD (.nrrd attached, .nhdr detached)
//
// The header is parsed the way vtkNrrdReader parses it (fields "name: value", exact lowercase
// names, a blank line ending the header), but stricter, because vtkNrrdReader
//   - indexes an empty "data file" list (undefined behaviour) and passes a "data file" pattern
//     from the file to snprintf as the format string: only single data files are accepted;
//   - takes a fastest axis of size <= 9 to be vector components (a 4x4x4 volume comes back as a
//     4-component 4x4 image): the samples are still in file order, so only their count is
//     checked and the shape is taken from the header;
//   - flips y for "space: left-anterior-superior" / "3D-left-handed" without moving the
//     origin: rows are put back in file order so that origin + index * spacing holds;
//   - reads "encoding: ascii" from the start of the file, header included, and parses 8-bit
//     samples as characters, silently producing garbage: ascii data is decoded here instead;
//   - crashes (raw) or fails (gzip) when fewer than 2 axes remain after that component guess
//     (1D volumes, 2D ones with a narrow fastest axis): those are decoded here as well.

#include "host/io/volume_format_support.h"

#include <vtkDataArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkNrrdReader.h>

#include <cctype>
#include <cmath>
#include <sstream>

namespace tierflow::volume_format {

namespace {

enum class NrrdEncoding { Raw, Ascii, Gzip };

struct NrrdHeader {
    Grid grid;
    NrrdEncoding encoding = NrrdEncoding::Raw;
    bool bigEndian = false;
    bool rowsFlippedByVtk = false;
    bool detached = false;     ///< samples in a "data file" rather than after the header
    int vtkAxes = 3;           ///< axes vtkNrrdReader keeps after taking a narrow one as components
    fs::path dataFile;         ///< the file holding the samples: the header itself when attached
    uintmax_t dataOffset = 0;  ///< where the samples start in dataFile
};

std::optional<ScalarType> nrrdType(const std::string &name) {
    if (name == "signed char" || name == "int8" || name == "int8_t") return ScalarType::Int8;
    if (name == "uchar" || name == "unsigned char" || name == "uint8" || name == "uint8_t") return ScalarType::UInt8;
    if (name == "short" || name == "short int" || name == "signed short" || name == "signed short int" ||
        name == "int16" || name == "int16_t")
        return ScalarType::Int16;
    if (name == "ushort" || name == "unsigned short" || name == "unsigned short int" || name == "uint16" ||
        name == "uint16_t")
        return ScalarType::UInt16;
    if (name == "int" || name == "signed int" || name == "int32" || name == "int32_t") return ScalarType::Int32;
    if (name == "uint" || name == "unsigned int" || name == "uint32" || name == "uint32_t") return ScalarType::UInt32;
    if (name == "float") return ScalarType::Float32;
    if (name == "double") return ScalarType::Float64;
    return std::nullopt;
}

/// "(1.5,0,0)" -> {1.5, 0, 0}; nullopt unless it is a parenthesised list of `count` numbers.
std::optional<std::vector<double>> nrrdVector(std::string_view text, size_t count) {
    text = trim(text);
    if (text.size() < 2 || text.front() != '(' || text.back() != ')') return std::nullopt;
    text = text.substr(1, text.size() - 2);
    std::vector<double> values;
    while (true) {
        const size_t comma = text.find(',');
        const auto value = parseNumber(text.substr(0, comma));
        if (!value || !std::isfinite(*value)) return std::nullopt;
        values.push_back(*value);
        if (comma == std::string_view::npos) break;
        text.remove_prefix(comma + 1);
    }
    if (values.size() != count) return std::nullopt;
    return values;
}

// Over 150 lines, kept whole on purpose: one pass over the header's fields in file order, mirroring
// vtkNrrdReader's parse (which fields it reads, in which spelling), then the checks that need all
// of them; the field table would otherwise be split from the rules that read it.
NrrdHeader parseNrrdHeader(const fs::path &file, uintmax_t fileSize) {
    // vtkNrrdReader looks for the end of the header in the first 4 MiB only.
    constexpr uintmax_t maxHeaderBytes = 0x400000 - 1;
    const size_t scanned = size_t(std::min(fileSize, maxHeaderBytes));
    const std::vector<unsigned char> bytes = readBytes(file, 0, scanned);
    const std::string_view text(reinterpret_cast<const char *>(bytes.data()), bytes.size());

    NrrdHeader header;
    header.dataFile = file;
    std::optional<int> dimension;
    std::optional<ScalarType> type;
    std::vector<int64_t> sizes;
    std::vector<double> spacings;
    std::optional<int> spaceDimension;  // set by "space" (always 3 here) or "space dimension"
    std::vector<std::string> seenFields;
    bool headerEnded = false;
    size_t position = 0;
    for (int lineNumber = 1; position < text.size(); ++lineNumber) {
        const size_t newline = text.find('\n', position);
        std::string_view line = text.substr(position, newline == std::string_view::npos ? text.npos : newline - position);
        position = newline == std::string_view::npos ? text.size() : newline + 1;
        if (line.find('\0') != std::string_view::npos)
            fail(file, "line " + std::to_string(lineNumber) + " of the header contains a NUL byte");
        if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        const std::string where = "header line " + std::to_string(lineNumber) + ": ";
        if (lineNumber == 1) {
            if (line.size() != 8 || line.substr(0, 7) != "NRRD000" || line[7] < '1' || line[7] > '5')
                fail(file, "not a NRRD file: first line is " + excerpt(line) + ", expected NRRD0001 to NRRD0005");
            continue;
        }
        if (line.empty()) {
            headerEnded = true;
            header.dataOffset = position;
            break;
        }
        if (line.front() == '#') continue;
        // vtkNrrdReader splits at the first ": " and compares the field name untrimmed.
        const size_t separator = line.find(": ");
        if (separator == std::string_view::npos) {
            if (line.find(":=") != std::string_view::npos) continue;  // key/value pair: not geometry
            fail(file, where + "expected 'field: description', got " + excerpt(line));
        }
        const std::string field(line.substr(0, separator));
        const std::string_view value = trim(line.substr(separator + 2));
        // The format allows each field once; vtkNrrdReader appends every "data file" it sees and
        // then crashes reading the second. Spellings without the space are the same field.
        std::string canonical = field;
        canonical.erase(std::remove(canonical.begin(), canonical.end(), ' '), canonical.end());
        if (std::find(seenFields.begin(), seenFields.end(), canonical) != seenFields.end())
            fail(file, where + "field '" + field + "' repeats");
        seenFields.push_back(canonical);
        const auto requireDimension = [&]() {
            if (!dimension) fail(file, where + "'" + field + "' before 'dimension'");
            return size_t(*dimension);
        };
        // A per-axis field's words, one per axis of 'dimension'.
        const auto perAxisWords = [&](const char *name) {
            const auto words = splitWords(value);
            if (words.size() != requireDimension())
                fail(file, where + name + " has " + std::to_string(words.size()) + " entries but dimension is " +
                               std::to_string(*dimension));
            return words;
        };
        const auto requireSpace = [&]() {
            if (!spaceDimension) fail(file, where + "'" + field + "' before 'space' or 'space dimension'");
            return size_t(*spaceDimension);
        };
        if (field == "dimension") {
            const auto parsed = parseInteger(value);
            if (!parsed || *parsed < 1) fail(file, where + "dimension " + excerpt(value) + " is not a positive integer");
            if (*parsed > 3) fail(file, where + "dimension " + std::to_string(*parsed) + ": only 1D to 3D scalar volumes are supported");
            dimension = int(*parsed);
        } else if (field == "type") {
            const std::string name(value);
            type = nrrdType(name);
            if (!type) {
                const bool known64 = name.find("long") != std::string::npos || name.find("64") != std::string::npos;
                fail(file, where + (known64 ? "unsupported type " : "unknown type ") + excerpt(value));
            }
        } else if (field == "sizes") {
            const auto words = perAxisWords("sizes");
            sizes.clear();
            for (const std::string &word : words) {
                const auto size = parseInteger(word);
                if (!size) fail(file, where + "size " + excerpt(word) + " is not an integer");
                sizes.push_back(*size);
            }
        } else if (field == "spacings") {
            const auto words = perAxisWords("spacings");
            spacings.clear();
            for (const std::string &word : words) {
                const auto spacing = parseNumber(word);
                if (!spacing) fail(file, where + "spacing " + excerpt(word) + " is not a number");
                // NRRD writes nan for "no spacing known"; the grid then uses unit spacing.
                spacings.push_back(std::isnan(*spacing) ? 1.0 : *spacing);
            }
        } else if (field == "space directions") {
            // "(a,b,c) (d,e,f) ...": VTK splits at whitespace, so a vector holds no spaces.
            const auto vectors = splitWords(value);
            if (vectors.size() != requireDimension())
                fail(file, where + "space directions has " + std::to_string(vectors.size()) +
                               " entries but dimension is " + std::to_string(*dimension));
            spacings.clear();
            const size_t components = requireSpace();
            for (const std::string &entry : vectors) {
                if (entry == "none") fail(file, where + "an axis without a space direction (a vector axis) is not supported");
                const auto direction = nrrdVector(entry, components);
                if (!direction)
                    fail(file, where + "space direction " + excerpt(entry) + " is not a vector of " +
                                   std::to_string(components) + " numbers");
                // Like VTK: the length is the spacing; a rotation cannot be represented and is dropped.
                double lengthSquared = 0.0;
                for (double component : *direction) lengthSquared += component * component;
                spacings.push_back(std::sqrt(lengthSquared));
            }
        } else if (field == "space origin") {
            const size_t components = requireSpace();
            const auto origin = nrrdVector(value, components);
            if (!origin)
                fail(file, where + "space origin " + excerpt(value) + " is not a vector of " + std::to_string(components) +
                               " numbers");
            for (size_t axis = 0; axis < components; ++axis) header.grid.origin[int(axis)] = (*origin)[axis];
        } else if (field == "space") {
            // vtkNrrdReader forces 3 dimensions on seeing "space" and rejects time.
            if (value.find("time") != std::string_view::npos) fail(file, where + "a time axis is not supported");
            if (spaceDimension) fail(file, where + "a second 'space' or 'space dimension'");
            spaceDimension = 3;
            header.rowsFlippedByVtk = value == "left-anterior-superior" || value == "LAS" || value == "3D-left-handed";
        } else if (field == "space dimension") {
            // vtkNrrdReader takes this as the number of axes, so it must equal "dimension".
            const auto parsed = parseInteger(value);
            if (!parsed || !dimension || *parsed != *dimension)
                fail(file, where + "space dimension " + excerpt(value) + " must follow and equal 'dimension'");
            if (spaceDimension) fail(file, where + "a second 'space' or 'space dimension'");
            spaceDimension = int(*parsed);
        } else if (field == "encoding") {
            const std::string encoding = lowercase(std::string(value));
            if (encoding == "raw")
                header.encoding = NrrdEncoding::Raw;
            else if (encoding == "ascii" || encoding == "txt" || encoding == "text")
                header.encoding = NrrdEncoding::Ascii;
            else if (encoding == "gzip" || encoding == "gz")
                header.encoding = NrrdEncoding::Gzip;
            else
                fail(file, where + "unsupported encoding " + excerpt(value) + " (raw, ascii and gzip are)");
        } else if (field == "endian") {
            if (value == "little")
                header.bigEndian = false;
            else if (value == "big")
                header.bigEndian = true;
            else
                fail(file, where + "unknown endian " + excerpt(value));
        } else if (field == "data file" || field == "datafile") {
            const auto words = splitWords(value);
            if (words.empty()) fail(file, where + "empty data file");
            if (words.front() == "LIST" || words.size() >= 4)
                fail(file, where + "data split over several files is not supported");
            const fs::path named{std::string(value)};
            header.dataFile = named.is_absolute() ? named : file.parent_path() / named;
            header.detached = true;
        } else if (field == "byte skip" || field == "byteskip" || field == "line skip" || field == "lineskip") {
            // vtkNrrdReader refuses any skip, including the common "byte skip: -1".
            if (parseInteger(value) != int64_t(0)) fail(file, where + "'" + field + "' other than 0 is not supported");
        } else if (field == "kinds") {
            for (const std::string &kind : splitWords(value))
                if (kind != "domain" && kind != "space" && kind != "none" && kind != "???" && kind != "scalar")
                    fail(file, where + "axis kind " + excerpt(kind) + ": only scalar volumes are supported");
        }
        // Other fields (content, units, centerings, ...) do not change the samples.
    }
    if (!dimension) fail(file, "header has no 'dimension'");
    if (!type) fail(file, "header has no 'type'");
    if (sizes.empty()) fail(file, "header has no 'sizes'");
    if (spaceDimension && *spaceDimension != *dimension)
        fail(file, "a 3D 'space' with dimension " + std::to_string(*dimension) + " is not supported");
    if (!header.detached && !headerEnded)
        fail(file, "no blank line ends the header within the first " + std::to_string(scanned) +
                       " bytes, and no 'data file' is named");
    if (header.detached) header.dataOffset = 0;

    header.vtkAxes = *dimension - (sizes.front() <= 9 ? 1 : 0);
    header.grid.type = *type;
    header.grid.dims = checkDims(file, sizes);
    for (size_t axis = 0; axis < spacings.size(); ++axis) header.grid.spacing[int(axis)] = spacings[axis];
    checkSpacingAndOrigin(file, header.grid);
    return header;
}

/// Reads whitespace-separated numbers; allocation grows only with what the file holds.
Volume decodeNrrdAscii(const fs::path &file, const NrrdHeader &header) {
    const Grid &grid = header.grid;
    const uintmax_t dataSize = header.detached ? requireDataFile(file, header.dataFile) : requireRegularFile(file);
    const uintmax_t available = dataSize - std::min(dataSize, header.dataOffset);
    // Each ascii value takes at least a digit and a separator.
    if (available + 1 < 2 * grid.voxels()) failTruncated(file, grid, available, "ascii data");
    std::ifstream input(header.dataFile, std::ios::binary);
    input.seekg(std::streamoff(header.dataOffset));
    Volume volume = emptyVolume(file, grid);
    volume.values.reserve(size_t(std::min<uint64_t>(grid.voxels(), available / 2 + 1)));
    std::string token;
    while (volume.values.size() < grid.voxels() && input >> token) {
        const auto value = parseNumber(token);
        if (!value)
            fail(file, "ascii sample " + std::to_string(volume.values.size()) + " is " + excerpt(token) + ", not a number");
        volume.values.push_back(float(*value));
    }
    if (volume.values.size() < grid.voxels())
        fail(file, "truncated: header says " + grid.shape() + " (" + std::to_string(grid.voxels()) +
                       " samples) but only " + std::to_string(volume.values.size()) + " ascii samples follow");
    return volume;
}

}  // namespace

Volume readNrrd(const fs::path &file) {
    const uintmax_t fileSize = requireRegularFile(file);
    const NrrdHeader header = parseNrrdHeader(file, fileSize);
    if (header.encoding == NrrdEncoding::Ascii) return decodeNrrdAscii(file, header);

    const Grid &grid = header.grid;
    const uintmax_t dataSize = header.detached ? requireDataFile(file, header.dataFile) : fileSize;
    if (header.encoding == NrrdEncoding::Raw) {
        const uintmax_t available = dataSize - std::min(dataSize, header.dataOffset);
        if (available < grid.dataBytes()) failTruncated(file, grid, available, "data");
    } else {
        // vtkNrrdReader hands gzread an unsigned int byte count and checks its int result.
        if (grid.dataBytes() > uint64_t(std::numeric_limits<int>::max()))
            fail(file, grid.describe() + " is too large for VTK's gzip NRRD decoder (2 GiB at most)");
        const uint64_t inflated = gzipRead(header.dataFile, header.dataOffset, grid.dataBytes());
        if (inflated < grid.dataBytes()) failTruncated(file, grid, inflated, "decompressed gzip data");
    }

    if (header.vtkAxes < 2) {
        // Sizes were checked above, so these reads are bounded by what the file holds.
        std::vector<unsigned char> bytes;
        if (header.encoding == NrrdEncoding::Raw)
            bytes = readBytes(header.dataFile, header.dataOffset, size_t(grid.dataBytes()));
        else
            gzipRead(header.dataFile, header.dataOffset, grid.dataBytes(), &bytes);
        Volume volume = emptyVolume(file, grid);
        volume.values.resize(grid.voxels());
        decodeSamples(bytes.data(), volume.values.size(), grid.type, header.bigEndian, volume.values.data());
        return volume;
    }

    return readThroughVtk<vtkNrrdReader>(file, grid, ShapeCheck::ValueCountOnly,
                                         [&](vtkNrrdReader &, vtkImageData *image, Volume &volume) {
        // Only the raw path (vtkImageReader2) honours FileLowerLeft; VTK's gzip path copies the
        // stream as it is. VTK's rows may be our slices (see the component guess above), so the
        // flip is undone in VTK's own layout.
        if (header.rowsFlippedByVtk && header.encoding == NrrdEncoding::Raw) {
            int vtkDims[3];
            image->GetDimensions(vtkDims);
            const size_t components = size_t(pointScalars(image)->GetNumberOfComponents());
            reverseRows(volume.values, size_t(vtkDims[0]) * components, size_t(vtkDims[1]));
        }
    });
}

}  // namespace tierflow::volume_format
