// Written by hand: VTK's XML readers allocate what an array's header says (appended or inline
// base64) before they inflate or read it, and offer no way to read those headers without doing so. See vtk_xml_check.h.

#include "host/io/vtk_xml_check.h"

#include "host/core/input_error.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <fstream>
#include <string>

namespace tierflow {

namespace fs = std::filesystem;

namespace {

/// The value of attribute `name` in one XML start tag, or empty.
std::string attribute(const std::string &tag, const std::string &name) {
    const std::string key = " " + name + "=\"";
    const size_t at = tag.find(key);
    if (at == std::string::npos) return "";
    const size_t begin = at + key.size(), end = tag.find('"', begin);
    return end == std::string::npos ? "" : tag.substr(begin, end - begin);
}

/// The bytes of base64 text, white space skipped; several encodings one after another (each
/// padded with '=') decode as VTK reads them. Stops at the first character that is not base64.
std::string decodeBase64(const std::string &text, size_t begin, size_t end) {
    static const std::string alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string bytes;
    uint32_t bits = 0;
    int held = 0, quantum = 0;
    for (size_t i = begin; i < end; ++i) {
        const char c = text[i];
        if (std::isspace(static_cast<unsigned char>(c))) continue;
        const size_t value = c == '=' ? 0 : alphabet.find(c);
        if (value == std::string::npos) break;
        if (c != '=') {
            bits = bits << 6 | uint32_t(value);
            held += 6;
            if (held >= 8) {
                held -= 8;
                bytes.push_back(char((bits >> held) & 0xffu));
            }
        }
        if (++quantum == 4) bits = 0, held = 0, quantum = 0;  // padding ends a quantum
    }
    return bytes;
}

}  // namespace

void checkXmlAppendedData(const fs::path &file) {
    std::ifstream in(file, std::ios::binary);
    std::error_code error;
    const uintmax_t fileSize = fs::file_size(file, error);
    if (!in || error) throw InputError(file.string() + ": cannot open for reading");
    const auto failAt = [&](const std::string &what) { throw InputError(file.string() + ": " + what); };

    // The XML part ends where the raw appended data begins: "<AppendedData encoding="raw">" then
    // whitespace and "_". Only that part is read as text (at most 16 MiB of it).
    std::string text;
    text.resize(size_t(std::min<uintmax_t>(fileSize, uintmax_t(16) << 20)));
    in.read(text.data(), std::streamsize(text.size()));
    text.resize(size_t(in.gcount()));
    const size_t fileTagEnd = text.find('>');
    const std::string fileTag = text.substr(0, fileTagEnd == std::string::npos ? 0 : fileTagEnd);
    const size_t headerBytes = attribute(fileTag, "header_type") == "UInt64" ? 8 : 4;
    const bool bigEndian = attribute(fileTag, "byte_order") == "BigEndian";
    const bool compressed = !attribute(fileTag, "compressor").empty();
    const auto wordOf = [&](const unsigned char *bytes) {
        uint64_t word = 0;
        for (size_t b = 0; b < headerBytes; ++b)
            word |= uint64_t(bytes[bigEndian ? headerBytes - 1 - b : b]) << (8 * b);
        return word;
    };
    // A zlib block table ([blocks][block size][last block size][compressed sizes]) against the
    // `available` bytes that follow it.
    const auto checkBlocks = [&](const std::string &name, uint64_t blocks, uint64_t blockSize, uint64_t lastSize,
                                 uint64_t largestBlock, uint64_t compressedTotal, uintmax_t available) {
        // VTK allocates a block buffer of the stated size even for an empty array: a block can be
        // no larger than its compressed form inflates to (VTK writes 32 KiB blocks; 1 MiB allowed).
        if (lastSize > blockSize ||
            double(blockSize) > std::max(double(1 << 20), 1032.0 * double(largestBlock) + 1024.0))
            failAt("DataArray '" + printable(name) + "': block size " + std::to_string(blockSize) +
                   " (last " + std::to_string(lastSize) + ") cannot inflate from its compressed blocks");
        if (compressedTotal > available)
            failAt("truncated: DataArray '" + printable(name) + "' claims " + std::to_string(compressedTotal) +
                   " compressed bytes but " + std::to_string(available) + " follow");
        const double inflated = blocks == 0 ? 0.0 : double(blocks - 1) * double(blockSize) + double(lastSize ? lastSize : blockSize);
        // zlib's deflate expands at most 1032:1 (RFC 1950/1951: a 258-byte match in 2 bits).
        if (inflated > 1032.0 * double(compressedTotal) + 1024.0 * double(blocks))
            failAt("DataArray '" + printable(name) + "': " + std::to_string(uint64_t(inflated)) +
                   " bytes cannot inflate from " + std::to_string(compressedTotal) + " compressed bytes");
    };

    // Inline base64 data ("binary"): VTK allocates what its header says before it decodes the
    // rest, so the header must fit in what the text decodes to.
    for (size_t at = text.find("<DataArray"); at != std::string::npos; at = text.find("<DataArray", at + 1)) {
        const size_t open = text.find('>', at);
        if (open == std::string::npos) break;
        const std::string tag = text.substr(at, open - at);
        if (attribute(tag, "format") != "binary" || tag.back() == '/') continue;
        const size_t close = text.find('<', open);
        const std::string name = attribute(tag, "Name");
        const std::string data = decodeBase64(text, open + 1, close == std::string::npos ? text.size() : close);
        const auto *bytes = reinterpret_cast<const unsigned char *>(data.data());
        const size_t words = data.size() / headerBytes;
        if (!compressed) {
            if (words == 0) continue;  // VTK reports an empty array itself
            const uint64_t declared = wordOf(bytes);
            if (declared > data.size() - headerBytes)
                failAt("truncated: inline DataArray '" + printable(name) + "' claims " + std::to_string(declared) +
                       " bytes but its text holds " + std::to_string(data.size() - headerBytes));
            continue;
        }
        if (words < 3) continue;
        const uint64_t blocks = wordOf(bytes);
        if (blocks > words - 3)
            failAt("inline DataArray '" + printable(name) + "': " + std::to_string(blocks) +
                   " compressed blocks, more than its text can describe");
        uint64_t total = 0, largest = 0;
        for (uint64_t b = 0; b < blocks; ++b) {
            const uint64_t size = wordOf(bytes + (3 + b) * headerBytes);
            total += size;
            largest = std::max(largest, size);
        }
        checkBlocks(name, blocks, wordOf(bytes + headerBytes), wordOf(bytes + 2 * headerBytes), largest, total,
                    data.size() - (3 + blocks) * headerBytes);
    }

    const size_t appendedTag = text.find("<AppendedData");
    if (appendedTag == std::string::npos) return;
    const size_t tagEnd = text.find('>', appendedTag);
    if (tagEnd == std::string::npos) return;
    if (attribute(text.substr(appendedTag, tagEnd - appendedTag), "encoding") != "raw") return;
    // VTK takes the first byte after the tag that is not white space as the '_' marker.
    const size_t underscore = text.find_first_not_of(" \t\r\n", tagEnd + 1);
    if (underscore == std::string::npos || text[underscore] != '_')
        failAt("AppendedData does not start with its '_' marker");
    const uintmax_t dataStart = underscore + 1;

    const auto readWord = [&](uintmax_t at, const std::string &array) -> uint64_t {
        if (at + headerBytes > fileSize)
            failAt("DataArray '" + printable(array) + "': its header at byte " + std::to_string(at) +
                   " lies past the end of the file");
        unsigned char bytes[8] = {};
        in.clear();
        in.seekg(std::streamoff(at));
        if (!in.read(reinterpret_cast<char *>(bytes), std::streamsize(headerBytes))) failAt("cannot read the appended data");
        return wordOf(bytes);
    };

    for (size_t at = text.find("<DataArray"); at != std::string::npos && at < appendedTag;
         at = text.find("<DataArray", at + 1)) {
        const std::string tag = text.substr(at, text.find('>', at) - at);
        if (attribute(tag, "format") != "appended") continue;
        const std::string name = attribute(tag, "Name"), offsetText = attribute(tag, "offset");
        if (offsetText.empty() || offsetText.size() > 18 ||
            !std::all_of(offsetText.begin(), offsetText.end(), ::isdigit))
            failAt("DataArray '" + printable(name) + "': offset '" + printable(offsetText) + "' is not a byte count");
        const uintmax_t start = dataStart + std::stoull(offsetText);
        if (!compressed) {
            const uint64_t bytes = readWord(start, name);
            if (bytes > fileSize - std::min(fileSize, start + headerBytes))
                failAt("truncated: DataArray '" + printable(name) + "' claims " + std::to_string(bytes) + " bytes but " +
                       std::to_string(fileSize - std::min(fileSize, start + headerBytes)) + " follow");
            continue;
        }
        // zlib: [blocks][block size][last block size][compressed size of each block]
        const uint64_t blocks = readWord(start, name), blockSize = readWord(start + headerBytes, name),
                       lastSize = readWord(start + 2 * headerBytes, name);
        const uintmax_t sizesEnd = start + 3 * headerBytes;
        if (blocks > (fileSize - std::min(fileSize, sizesEnd)) / headerBytes)
            failAt("DataArray '" + printable(name) + "': " + std::to_string(blocks) +
                   " compressed blocks, more than the file can describe");
        uint64_t compressedTotal = 0, largestBlock = 0;
        for (uint64_t b = 0; b < blocks; ++b) {
            const uint64_t size = readWord(sizesEnd + b * headerBytes, name);
            compressedTotal += size;
            largestBlock = std::max(largestBlock, size);
        }
        const uintmax_t payloadStart = sizesEnd + blocks * headerBytes;
        checkBlocks(name, blocks, blockSize, lastSize, largestBlock, compressedTotal,
                    fileSize - std::min(fileSize, payloadStart));
    }
}

}  // namespace tierflow
