#pragma once
// A typed reader over one JSON object of a scene file, in the manner of pbrt-v4's
// ParameterDictionary: each wing reads its own keys with the default and the range at the call
// site (`params.number("step", settings.stepVoxels, {1e-3, 100.0})`), and the reader, not the
// wings, finds the keys nobody asked for (reportUnused). The keys asked for are the only list of
// known keys: `--set` overrides are checked by the same mechanism after reading.
//
// Every error is an InputError naming the file, the dotted key ("camera.eye", "lights.1.color")
// and the override that set it, if one did.

#include <glm/glm.hpp>
#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace tierflow {

/// A closed or open interval of numbers; its text() is the phrase the error messages use.
struct Range {
    double lo = -std::numeric_limits<double>::infinity();
    double hi = std::numeric_limits<double>::infinity();
    bool loOpen = false;
    bool hiOpen = false;

    static Range any() { return {}; }
    static Range above(double lo) { return {lo, std::numeric_limits<double>::infinity(), true, false}; }
    bool contains(double value) const {
        return (loOpen ? value > lo : value >= lo) && (hiOpen ? value < hi : value <= hi);
    }
    std::string text() const;
};

class Parameters {
  public:
    /// Parses `text` and applies the "key=value" overrides (the value is JSON, or a bare string).
    /// InputError on invalid JSON or a malformed override.
    static Parameters parse(const std::string &text, const std::filesystem::path &origin,
                            const std::vector<std::string> &overrides = {});

    const std::filesystem::path &file() const;
    /// The dotted path of `key` in this object ("camera.eye"); of the object itself for "".
    std::string dotted(const std::string &key) const;

    /// Whether the key is present; asking makes it a known key of this object.
    bool has(const std::string &key) const;
    bool isString(const std::string &key) const;
    bool isBoolean(const std::string &key) const;
    bool isObject(const std::string &key) const;

    double number(const std::string &key, double fallback, Range range = Range::any()) const;
    int integer(const std::string &key, int fallback, int lo, int hi) const;
    /// An integer in [0, 2^53] (the largest a JSON number, a double, holds exactly).
    uint64_t count(const std::string &key, uint64_t fallback, const std::string &expected) const;
    bool boolean(const std::string &key, bool fallback) const;
    std::string string(const std::string &key, const std::string &fallback) const;
    /// One of `names`; the error lists them quoted, in the order given ("\"tiles\" or \"rays\"").
    template <class T>
    T choice(const std::string &key, T fallback, std::initializer_list<std::pair<const char *, T>> names) const {
        if (!has(key)) return fallback;
        std::vector<std::string> spelled;
        for (const auto &name : names) spelled.push_back(name.first);
        const size_t index = choiceIndex(key, spelled);
        return (names.begin() + index)->second;
    }
    glm::dvec3 vector3(const std::string &key, glm::dvec3 fallback, Range range = Range::any()) const;
    /// `size` numbers in `range`; any fault reports the whole value as not `expected`.
    std::vector<double> numbers(const std::string &key, size_t size, Range range, const std::string &expected) const;
    /// `size` integers in [lo, hi]; a wrong shape is reported as not `shape`.
    std::vector<int> integers(const std::string &key, size_t size, int lo, int hi, const std::string &shape) const;
    /// A non-empty path, resolved against the scene file's folder, or the current
    /// directory when an override gave it. Required: absent, it is reported by reportUnused and
    /// the path is empty.
    std::filesystem::path path(const std::string &key) const;
    /// A non-empty array of non-empty paths, each resolved as path() resolves one; `expected`
    /// describes the array. Required like path().
    std::vector<std::filesystem::path> paths(const std::string &key, const std::string &expected) const;

    /// The nested object at `key` (an error when it is not an object); an empty reader when absent.
    Parameters object(const std::string &key) const;
    /// The array of objects at `key`, one reader per entry; `expected` describes the array.
    std::vector<Parameters> objects(const std::string &key, const std::string &expected) const;

    [[noreturn]] void fail(const std::string &what) const;
    /// A fault that a misspelt key may explain ("missing required key 'x'"): reportUnused raises
    /// it after the unknown keys, so a typo is reported as the typo. The first one counts.
    void failAfterUnknownKeys(const std::string &what) const;
    [[noreturn]] void failValue(const std::string &key, const std::string &expected) const;
    /// " (set by override '...')" when an override set `key` or an object above it, else "".
    std::string overrideNote(const std::string &key) const;
    /// The same for an override that set `key`, an object above it or a key inside it.
    std::string overrideNoteWithin(const std::string &key) const;
    bool overriddenWithin(const std::string &key) const;

    /// Every key the file or an override gave, as dotted paths into objects ("pbvr.chunk_size").
    std::set<std::string> givenKeys() const;
    /// The document with its overrides applied, as compact JSON with sorted keys, without the
    /// top-level keys in `leftOut`: equal texts describe the same document.
    std::string canonicalText(const std::set<std::string> &leftOut) const;

    /// Every key of the document that no reader asked for is an InputError "unknown key 'a.b'
    /// (known: ...)"; call once, after every wing has read its keys.
    void reportUnused() const;

  private:
    struct Document;
    Parameters(std::shared_ptr<Document> document, const nlohmann::json *node, std::string path);
    const nlohmann::json *find(const std::string &key) const;
    /// `text` against the scene file's folder, or the current directory when an override gave `dottedKey`.
    std::filesystem::path resolvePath(const std::string &text, const std::string &dottedKey) const;
    size_t choiceIndex(const std::string &key, const std::vector<std::string> &names) const;

    std::shared_ptr<Document> document_;
    const nlohmann::json *node_ = nullptr;  ///< null: the object is absent, every key takes its default
    std::string path_;                      ///< dotted path of this object, "" for the top level
};

}  // namespace tierflow
