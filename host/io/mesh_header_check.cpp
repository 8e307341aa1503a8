// Written by hand: VTK offers no way to read a legacy header's counts without allocating what
// they claim, which is the very thing to prevent. See mesh_header_check.h.

#include "host/io/mesh_header_check.h"

#include "host/core/input_error.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace tierflow::mesh_detail {

namespace fs = std::filesystem;

namespace {

/// Bytes per value of a legacy data type name; nullopt for names VTK would not read either.
std::optional<size_t> typeBytes(const std::string &type) {
    static const std::map<std::string, size_t> sizes = {
        {"bit", 1},       {"unsigned_char", 1}, {"char", 1},         {"unsigned_short", 2}, {"short", 2},
        {"unsigned_int", 4}, {"int", 4},        {"unsigned_long", 8}, {"long", 8},           {"float", 4},
        {"double", 8},    {"vtkIdType", 4},     {"vtktypeint8", 1},  {"vtktypeuint8", 1},   {"vtktypeint16", 2},
        {"vtktypeuint16", 2}, {"vtktypeint32", 4}, {"vtktypeuint32", 4}, {"vtktypeint64", 8}, {"vtktypeuint64", 8},
        {"vtktypefloat32", 4}, {"vtktypefloat64", 8}};
    const auto found = sizes.find(type);
    return found == sizes.end() ? std::nullopt : std::optional<size_t>(found->second);
}

class LegacyReader {
  public:
    explicit LegacyReader(const fs::path &file) : file_(file), in_(file, std::ios::binary) {
        std::error_code error;
        size_ = fs::file_size(file, error);
        if (!in_ || error) fail("cannot open for reading");
    }

    [[noreturn]] void fail(const std::string &what) const { throw InputError(file_.string() + ": " + what); }

    /// The next line, without its end; an error past the end of the file or over 1024 bytes.
    std::string line(const char *expected) {
        std::string text;
        char c;
        while (in_.get(c) && c != '\n') {
            if (text.size() == 1024) fail(std::string("a line longer than 1024 bytes where ") + expected + " was expected");
            text += c;
        }
        if (text.empty() && !in_) fail(std::string("the file ends where ") + expected + " was expected");
        while (!text.empty() && (text.back() == '\r' || text.back() == ' ' || text.back() == '\t')) text.pop_back();
        return text;
    }

    /// The next non-blank line split into words; empty at the end of the file.
    std::vector<std::string> keywordLine() {
        for (;;) {
            char c;
            if (!in_.get(c)) return {};
            if (std::isspace(static_cast<unsigned char>(c))) continue;
            in_.unget();
            std::istringstream words(line("a keyword"));
            std::vector<std::string> result;
            for (std::string word; words >> word;) result.push_back(word);
            return result;
        }
    }

    std::streampos position() { return in_.tellg(); }
    void seek(std::streampos at) {
        in_.clear();
        in_.seekg(at);
    }

    uintmax_t remaining() {
        const std::streamoff at = in_.tellg();
        return at < 0 || uintmax_t(at) > size_ ? 0 : size_ - uintmax_t(at);
    }

    /// A count of a header line, checked to be a non-negative integer.
    int64_t count(const std::vector<std::string> &words, size_t index, const std::string &section) {
        if (index >= words.size()) fail(section + ": missing count");
        const std::string &word = words[index];
        if (word.empty() || word.size() > 18 || !std::all_of(word.begin(), word.end(), ::isdigit))
            fail(section + ": count '" + printable(word) + "' is not an integer >= 0");
        return std::stoll(word);
    }

    /// `values` values of `bytes` each must fit in what is left: binary exactly, ASCII at two
    /// characters a value at least (a digit and a separator).
    void requireRoom(int64_t values, size_t bytes, const std::string &section) {
        const double needed = double(values) * double(binary_ ? bytes : 2);
        if (needed > double(remaining()))
            fail("truncated: " + section + " needs at least " + std::to_string(uint64_t(needed)) + " bytes but " +
                 std::to_string(remaining()) + " remain");
    }

    /// Reads `count` integers of `bytes` each (big-endian in binary files, as VTK writes them).
    std::vector<int64_t> integers(int64_t count, size_t bytes, const std::string &section) {
        requireRoom(count, bytes, section);
        std::vector<int64_t> values(static_cast<size_t>(count));
        if (binary_) {
            std::vector<unsigned char> raw(static_cast<size_t>(count) * bytes);
            if (!in_.read(reinterpret_cast<char *>(raw.data()), std::streamsize(raw.size())))
                fail("truncated: " + section + " ends early");
            for (size_t i = 0; i < values.size(); ++i) {
                uint64_t word = 0;
                for (size_t b = 0; b < bytes; ++b) word = (word << 8) | raw[i * bytes + b];
                // Sign-extend the signed types narrower than 64 bits.
                if (bytes < 8 && (word >> (8 * bytes - 1)) & 1) word |= ~uint64_t(0) << (8 * bytes);
                values[i] = int64_t(word);
            }
        } else {
            for (int64_t &value : values)
                if (!(in_ >> value)) fail(section + ": expected " + std::to_string(count) + " integers");
        }
        return values;
    }

    /// Skips `count` values of `bytes` each (points, cell types, field arrays).
    void skip(int64_t count, size_t bytes, const std::string &section) {
        requireRoom(count, bytes, section);
        if (binary_) {
            in_.seekg(std::streamoff(count) * std::streamoff(bytes), std::ios::cur);
            if (!in_) fail("truncated: " + section + " ends early");
            return;
        }
        // Each value must be a number: a short list would otherwise swallow the next keyword
        // ("FIELD"), the check would stop at the words after it, and VTK's reader, failing to
        // parse the list, goes on with a null cell array (a SEGV in ReadMeshSimple; fuzz_mesh_vtk).
        std::string token;
        for (int64_t i = 0; i < count; ++i) {
            if (!(in_ >> token)) fail("truncated: " + section + " holds fewer than " + std::to_string(count) + " values");
            char *end = nullptr;
            (void)std::strtod(token.c_str(), &end);
            if (end == token.c_str() || *end != '\0')
                fail(section + ": '" + printable(token.substr(0, 40)) + "' where value " + std::to_string(i + 1) + " of " +
                     std::to_string(count) + " was expected");
        }
    }

    /// VTK 8+ writes "METADATA" blocks after arrays, ended by a blank line.
    /// A METADATA block as vtkDataWriter writes it, to its blank line: COMPONENT_NAMES and its
    /// names, then INFORMATION n and exactly n keys, each a NAME line and a DATA line. Anything else
    /// is refused: vtkDataReader::ReadInformation reads on without end past what it does not expect
    /// (the 10-minute fuzz runs found two such hangs).
    void skipMetadata() {
        enum class Part { Start, Names, Keys } part = Part::Start;
        long long expectedKeys = -1, keys = 0;
        bool afterName = false;
        for (int lines = 0; lines < 100000; ++lines) {
            std::string text = line("the end of a METADATA block");
            if (text.find_first_not_of(" \t") == std::string::npos) {
                if (afterName || (expectedKeys >= 0 && keys != expectedKeys))
                    fail("METADATA: INFORMATION " + std::to_string(expectedKeys) + " is followed by " +
                         std::to_string(keys) + " complete keys");
                return;
            }
            if (afterName) {
                if (text.rfind("DATA ", 0) != 0)
                    fail("METADATA: an INFORMATION key's NAME line is not followed by its DATA line");
                afterName = false;
            } else if (part == Part::Start && text == "COMPONENT_NAMES") {
                part = Part::Names;
            } else if (part != Part::Keys && text.rfind("INFORMATION ", 0) == 0) {
                const std::string count = text.substr(12);
                if (count.empty() || count.size() > 6 || !std::all_of(count.begin(), count.end(), ::isdigit))
                    fail("METADATA: 'INFORMATION " + printable(count) + "' is no key count");
                expectedKeys = std::stoll(count);
                part = Part::Keys;
            } else if (part == Part::Names) {
                // a component name
            } else if (part == Part::Keys && text.rfind("NAME ", 0) == 0 && keys < expectedKeys) {
                ++keys;
                afterName = true;
            } else {
                fail("METADATA: unexpected line '" + printable(text.substr(0, 40)) + "'");
            }
        }
        fail("a METADATA block without end");
    }

    bool binary_ = false;

  private:
    fs::path file_;
    std::ifstream in_;
    uintmax_t size_ = 0;
};

size_t integerBytes(LegacyReader &reader, const std::string &type, const std::string &section) {
    const auto bytes = typeBytes(type);
    if (!bytes || type == "float" || type == "double" || type.find("float") != std::string::npos)
        reader.fail(section + ": '" + printable(type) + "' is not an integer type");
    return *bytes;
}

}  // namespace

void checkLegacyUnstructuredGrid(const fs::path &file) {
    LegacyReader reader(file);
    const std::string versionLine = reader.line("the version line");
    if (versionLine.rfind("# vtk DataFile Version", 0) != 0)
        reader.fail("not a legacy VTK file (no '# vtk DataFile Version' line)");
    // vtkDataReader takes the cells' layout from the major version, not from the keywords that
    // follow: from 5 on OFFSETS and CONNECTIVITY, before 5 the list of counts and ids.
    // It reads "%d.%d" and takes 0.0 when that fails.
    int majorVersion = 0, minorVersion = 0;
    if (std::sscanf(versionLine.c_str(), "# vtk DataFile Version %d.%d", &majorVersion, &minorVersion) != 2)
        majorVersion = 0;
    reader.line("the title line");
    const std::string format = reader.line("ASCII or BINARY");
    if (format.rfind("BINARY", 0) == 0) reader.binary_ = true;
    else if (format.rfind("ASCII", 0) != 0) reader.fail("the third line must be ASCII or BINARY");

    int64_t points = -1, cells = -1;
    for (std::vector<std::string> words = reader.keywordLine(); !words.empty(); words = reader.keywordLine()) {
        // vtkUnstructuredGridReader lower-cases a keyword and compares only its first letters, so
        // to it "FIELDCELLS" is a FIELD and "points" a POINTS (and a FIELD read from such a line
        // crashed it). Keywords are taken in any case, as it takes them, but the longer words
        // it would mistake for one are refused.
        std::string keyword = words[0];
        for (char &c : keyword) c = char(std::toupper(static_cast<unsigned char>(c)));
        for (const char *known : {"DATASET", "METADATA", "FIELD", "POINTS", "CELLS", "CELL_TYPES", "POINT_DATA",
                                  "CELL_DATA"})
            if (keyword != known && keyword.rfind(known, 0) == 0)
                reader.fail("'" + printable(words[0]) + "' is no keyword (VTK's reader would take it for " +
                            known + ")");
        // VTK reads words, not lines: a keyword line with more words than its own (a vertical tab
        // is white space to both) would put the check and VTK at different places in the file.
        static const std::map<std::string, size_t> wordsOf = {
            {"DATASET", 2}, {"METADATA", 1}, {"FIELD", 3},      {"POINTS", 3},
            {"CELLS", 3},   {"CELL_TYPES", 2}, {"POINT_DATA", 2}, {"CELL_DATA", 2}};
        if (const auto known = wordsOf.find(keyword); known != wordsOf.end() && words.size() > known->second)
            reader.fail("the " + known->first + " line has " + std::to_string(words.size()) + " words, " +
                        std::to_string(known->second) + " expected");
        if (keyword == "DATASET") {
            std::string type = words.size() < 2 ? std::string() : words[1];
            for (char &c : type) c = char(std::toupper(static_cast<unsigned char>(c)));
            if (type != "UNSTRUCTURED_GRID" && type.rfind("UNSTRUCTURED_GRID", 0) == 0)
                reader.fail("'" + printable(words[1]) + "' is no dataset type (VTK's reader would take it for "
                            "UNSTRUCTURED_GRID)");
            if (type != "UNSTRUCTURED_GRID") return;  // VTK reports other types itself
        } else if (keyword == "METADATA") {
            reader.skipMetadata();
        } else if (keyword == "FIELD") {
            const int64_t arrays = reader.count(words, 2, "FIELD");
            for (int64_t a = 0; a < arrays; ++a) {
                const std::vector<std::string> array = reader.keywordLine();
                if (array.size() < 4) reader.fail("FIELD: array " + std::to_string(a) + " has no 'name components tuples type' line");
                const auto bytes = typeBytes(array[3]);
                if (!bytes) reader.fail("FIELD: array type '" + printable(array[3]) + "' is unknown");
                const double values = double(reader.count(array, 1, "FIELD")) * double(reader.count(array, 2, "FIELD"));
                if (values > 9e18) reader.fail("FIELD: array " + std::to_string(a) + " is absurdly large");
                reader.skip(int64_t(values), *bytes, "FIELD array " + printable(array[0]));
            }
        } else if (keyword == "POINTS") {
            points = reader.count(words, 1, "POINTS");
            const auto bytes = words.size() > 2 ? typeBytes(words[2]) : std::nullopt;
            if (!bytes) reader.fail("POINTS: unknown data type");
            reader.skip(3 * points, *bytes, "POINTS " + std::to_string(points));
        } else if (keyword == "CELLS") {
            if (points < 0) reader.fail("CELLS comes before POINTS");
            const int64_t first = reader.count(words, 1, "CELLS"), second = reader.count(words, 2, "CELLS");
            const std::streampos listStart = reader.position();
            const std::vector<std::string> next = reader.keywordLine();
            const bool offsetsFollow = !next.empty() && next[0] == "OFFSETS";
            if (offsetsFollow != (majorVersion >= 5))
                reader.fail(std::string("CELLS of a version ") + std::to_string(majorVersion) + " file " +
                            (offsetsFollow ? "come as OFFSETS, which VTK reads only from version 5 on"
                                           : "lack the OFFSETS that VTK expects from version 5 on"));
            if (offsetsFollow) {
                // 5.x: first = offsets (cells + 1), second = connectivity entries.
                if (first < 1) reader.fail("CELLS: " + std::to_string(first) + " offsets, at least 1 expected");
                const std::vector<int64_t> offsets =
                    reader.integers(first, integerBytes(reader, next.size() > 1 ? next[1] : "", "OFFSETS"), "OFFSETS");
                const std::vector<std::string> connectivity = reader.keywordLine();
                if (connectivity.empty() || connectivity[0] != "CONNECTIVITY") reader.fail("OFFSETS is not followed by CONNECTIVITY");
                if (offsets.front() != 0 || offsets.back() != second)
                    reader.fail("OFFSETS must run from 0 to the " + std::to_string(second) + " CONNECTIVITY entries");
                for (size_t i = 1; i < offsets.size(); ++i)
                    if (offsets[i] < offsets[i - 1]) reader.fail("OFFSETS decrease at cell " + std::to_string(i - 1));
                const std::vector<int64_t> ids = reader.integers(
                    second, integerBytes(reader, connectivity.size() > 1 ? connectivity[1] : "", "CONNECTIVITY"), "CONNECTIVITY");
                for (size_t i = 0; i < ids.size(); ++i)
                    if (ids[i] < 0 || ids[i] >= points)
                        reader.fail("CONNECTIVITY entry " + std::to_string(i) + " is point " + std::to_string(ids[i]) +
                                    ", outside the " + std::to_string(points) + " POINTS");
                cells = first - 1;
                continue;
            }
            // Legacy: first = cells, second = numbers in the list (a count and the ids per cell),
            // 32-bit integers in binary files.
            reader.seek(listStart);
            const std::vector<int64_t> list = reader.integers(second, 4, "CELLS");
            size_t at = 0;
            for (int64_t cell = 0; cell < first; ++cell) {
                const int64_t corners = at < list.size() ? list[at] : -1;
                if (corners < 1 || corners > int64_t(list.size() - at - 1))
                    reader.fail("CELLS " + std::to_string(first) + " " + std::to_string(second) + ": cell " +
                                std::to_string(cell) + " does not fit in the list of " + std::to_string(second) +
                                " numbers");
                for (int64_t k = 1; k <= corners; ++k)
                    if (list[at + size_t(k)] < 0 || list[at + size_t(k)] >= points)
                        reader.fail("CELLS: cell " + std::to_string(cell) + " names point " +
                                    std::to_string(list[at + size_t(k)]) + ", outside the " + std::to_string(points) +
                                    " POINTS");
                at += size_t(corners) + 1;
            }
            if (at != list.size())
                reader.fail("CELLS " + std::to_string(first) + " " + std::to_string(second) + ": the cells fill " +
                            std::to_string(at) + " of the " + std::to_string(second) + " numbers");
            cells = first;
        } else if (keyword == "CELL_TYPES") {
            const int64_t types = reader.count(words, 1, "CELL_TYPES");
            if (types != cells)
                reader.fail("CELL_TYPES " + std::to_string(types) + " does not match the " + std::to_string(cells) + " CELLS");
            reader.skip(types, 4, "CELL_TYPES");
        } else if (keyword == "POINT_DATA") {
            if (reader.count(words, 1, "POINT_DATA") != points)
                reader.fail("POINT_DATA " + words[1] + " does not match the " + std::to_string(points) + " POINTS");
            return;
        } else if (keyword == "CELL_DATA") {
            if (reader.count(words, 1, "CELL_DATA") != cells)
                reader.fail("CELL_DATA " + words[1] + " does not match the " + std::to_string(cells) + " CELLS");
            return;
        } else {
            return;  // a section this check does not know: VTK's reader decides
        }
    }
}

}  // namespace tierflow::mesh_detail
